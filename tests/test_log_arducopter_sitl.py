"""A real ArduCopter 4.6.2 SITL (`--model +`) flying our dense-vwsgaplus mission, seen by
a pymavlink tlog of the ground station's stream and by our harness's MCAP
(tests/data/logs/README.md): the tlog reader agrees with our recording."""
from pathlib import Path

import pytest

from logs.flightlog import read_flight
from logs.metrics import flight_metrics

LOGS = Path(__file__).parent / "data" / "logs"
TLOG = LOGS / "arducopter-4.6-sitl-dense-vwsgaplus.tlog"
MCAP = LOGS / "arducopter-4.6-sitl-dense-vwsgaplus.mcap"


def test_arducopter_tlog_agrees_with_our_recording():
    tlog, ours = read_flight(TLOG), read_flight(MCAP)
    a, b = flight_metrics(tlog), flight_metrics(ours)
    # ArduCopter's stream here has no EXTENDED_SYS_STATE: the tlog is timed by the height
    # above the point of arming, which leaves out the first and last metre.
    assert a.window_source.startswith("height above the point of arming")
    assert a.mission_time_s == pytest.approx(b.mission_time_s, rel=0.03)
    assert a.distance_m == pytest.approx(b.distance_m, rel=0.01)
    assert a.battery_used_pct == pytest.approx(b.battery_used_pct, abs=2.0)
    assert a.battery_used_wh == pytest.approx(b.battery_used_wh, rel=0.03)    # SITL has current
    assert tlog.flight["autopilot"] == "ardupilot" and tlog.flight["vehicle"] == "copter"
    # GUIDED takeoff then AUTO (flighttest/adapter.py), in MAVSDK's names as our recording has them.
    modes = set(tlog.channel("/vehicle/flight_mode")["mode"])
    assert modes == set(ours.channel("/vehicle/flight_mode")["mode"]) and {"OFFBOARD", "MISSION"} <= modes
    progress = tlog.channel("/mission/progress")
    assert progress is not None and progress["current"].max() >= 30
