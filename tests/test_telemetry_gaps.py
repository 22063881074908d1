"""No silent holes in a recording: the gap detector (flighttest.gaps) on its own, and a
real flight on the embedded simulator whose telemetry is cut for a few vehicle seconds
— too short for the harness to call the link lost — which must end "degraded", with
telemetry_gap events in the MCAP and a DEGRADED flag in the report."""
import math

import numpy as np
import pytest

from flight_fixtures import local_mission
from flighttest.backends import sitl
from flighttest.flight import fly_mission
from flighttest.gaps import MIN_GAP_S, PERIODS, GapDetector
from flighttest.recorder import read_recording
from flighttest.sim import Fault
from logs.report import format_table, summarize
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import Mission

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
HOME = (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.ground_amsl_m)
SPEEDUP = 20.0
POSITION = "/vehicle/global_position"


def test_a_steady_stream_has_no_gap_and_a_hole_is_one():
    detector = GapDetector([POSITION])
    times = np.arange(0.0, 10.0, 0.1)
    assert all(detector.feed(POSITION, t) is None for t in times)
    gap = detector.feed(POSITION, 10.0 + 2.5)   # 2.6 s after the last sample at 9.9
    assert gap is not None and gap.channel == POSITION
    assert gap.from_s == pytest.approx(9.9) and gap.to_s == pytest.approx(12.5)
    assert gap.length_s == pytest.approx(2.6)
    assert gap.threshold_s == pytest.approx(MIN_GAP_S)   # 5 x 0.1 s is under the floor
    assert "2.60 s of vehicle time without /vehicle/global_position" in gap.describe()
    assert detector.feed(POSITION, 12.6) is None          # and the stream goes on


def test_the_threshold_follows_the_channels_own_rate():
    detector = GapDetector(["/vehicle/battery"])
    for t in np.arange(0.0, 60.0, 0.5):                   # 2 Hz: a hole is 5 x 0.5 s
        assert detector.feed("/vehicle/battery", t) is None
    assert detector.threshold_s("/vehicle/battery") == pytest.approx(PERIODS * 0.5)
    assert detector.feed("/vehicle/battery", 59.5 + 2.4) is None   # under 2.5 s: no gap
    assert detector.threshold_s("/vehicle/battery") > PERIODS * 0.5    # slower of late: it learns
    gap = detector.feed("/vehicle/battery", 61.9 + 4.0)
    assert gap is not None and gap.length_s == pytest.approx(4.0)


def test_first_samples_repeats_out_of_order_and_other_channels_are_not_gaps():
    detector = GapDetector([POSITION])
    assert detector.feed(POSITION, 100.0) is None         # the first sample: no "before"
    assert detector.feed(POSITION, 100.0) is None         # stamped alike (a burst)
    assert detector.feed(POSITION, 99.0) is None          # older: dropped by the recorder too
    assert detector.feed("/vehicle/flight_mode", 500.0) is None
    assert all(detector.feed(POSITION, t) is None for t in (100.1, 100.2, 100.3))
    assert detector.feed(POSITION, 101.4) is not None     # 1.1 s > the 1 s floor


def test_a_1_hz_stream_and_a_change_of_rates_are_no_gap():
    """A 1 Hz battery jitters about 1 s: its first intervals teach the rate and are never
    a hole (it made every third clean flight 'degraded'); nor is the switch-over when the
    harness asks for new rates."""
    detector = GapDetector(["/vehicle/battery"])
    for t in (4.92, 5.94, 6.95, 7.97):                              # 1.02 s, 1.01 s, 1.02 s: teaching
        assert detector.feed("/vehicle/battery", t) is None
    assert detector.threshold_s("/vehicle/battery") == pytest.approx(PERIODS * 1.02)
    detector.rates_changed()                                        # rates asked for at 7.97
    assert detector.feed("/vehicle/battery", 10.5) is None          # switching over: 2.53 s, not judged
    assert detector.feed("/vehicle/battery", 10.9) is None
    for t in (11.4, 11.9, 12.4):                                    # settled: 0.5 s teaches the new rate
        assert detector.feed("/vehicle/battery", t) is None
    gap = detector.feed("/vehicle/battery", 12.4 + 3.0)             # 3 s > 5 x 0.5 s: a hole
    assert gap is not None and gap.threshold_s == pytest.approx(PERIODS * 0.5)


def test_a_burst_while_two_messages_feed_one_channel_does_not_set_its_rate():
    """Before the autopilot's BATTERY_STATUS supersedes SYS_STATUS both write the battery
    channel: one 0.1 s interval among 1 s ones must not make a 1.02 s interval a hole
    (a clean reference flight came out 'degraded' so)."""
    detector = GapDetector(["/vehicle/battery"])
    for t in (8.0, 8.1, 9.1, 10.1):                                 # 0.1 s, 1.0 s, 1.0 s
        assert detector.feed("/vehicle/battery", t) is None
    assert detector.feed("/vehicle/battery", 11.12) is None         # 1.02 s: jitter, not a hole


def square_mission() -> Mission:
    enu = [[30.0, 0.0, 25.0], [30.0, 60.0, 25.0], [-20.0, 60.0, 25.0], [-20.0, 10.0, 25.0]]
    return local_mission(ORIGIN, enu, name="gap", takeoff_alt_agl=25.0)


@pytest.mark.slow
async def test_a_silent_hole_mid_flight_is_recorded_and_the_flight_is_not_completed(tmp_path):
    """The radio is cut for 4 s of vehicle time, 0.2 s of wall time at 20x: far under
    the harness's 1 s silence threshold, so no link_lost — a hole nobody noticed, as
    overloaded hosts made them. The flight flies on to the landing, and ends degraded."""
    out = tmp_path / "gap.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("link_loss", at_s=25.0, duration_s=4.0),)) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP,
                                   process_exit=url.process_exit)
    assert result.status == "degraded"
    assert result.reason.startswith("telemetry gaps: ")
    assert result.waypoints_reached == result.waypoints_total    # flown to the end all the same

    recording = read_recording(out)
    assert recording.metadata["outcome"] == {"status": "degraded", "reason": result.reason}
    events = recording.topic("/flight/event")
    names = [e["event"] for e in events]
    assert "link_lost" not in names and "disarmed" in names
    gaps = {e["channel"]: e for e in events if e["event"] == "telemetry_gap"}
    assert POSITION in gaps and "/vehicle/attitude" in gaps
    hole = gaps[POSITION]
    # The cut began 25 s of vehicle time after arming and lasted 4 s.
    armed_t = next(e["t"] for e in events if e["event"] == "armed")
    assert hole["from_s"] == pytest.approx(armed_t + 25.0, abs=1.5)
    assert 3.5 <= hole["length_s"] <= 5.0
    assert hole["to_s"] - hole["from_s"] == pytest.approx(hole["length_s"])
    assert hole["length_s"] > hole["threshold_s"] >= MIN_GAP_S
    # The MCAP itself has the hole the event names, and no other on that channel.
    t = np.array(recording.log_times_ns[POSITION]) / 1e9
    intervals = np.diff(t)
    assert intervals.max() == pytest.approx(hole["length_s"], abs=1e-6)
    assert (intervals > MIN_GAP_S).sum() == 1

    summary = summarize(out)
    assert summary.degraded and len(summary.gaps) == len(gaps)
    table = format_table([summary])
    assert "DEGRADED" in table and "without /vehicle/global_position" in table
    assert any("DEGRADED" in w for w in summary.warnings)


@pytest.mark.slow
async def test_a_clean_flight_has_no_gap_events(tmp_path):
    out = tmp_path / "clean.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP,
                                   process_exit=url.process_exit)
    assert (result.status, result.reason) == ("completed", "")
    recording = read_recording(out)
    assert "telemetry_gap" not in [e["event"] for e in recording.topic("/flight/event")]
    summary = summarize(out)
    assert not summary.degraded and "DEGRADED" not in format_table([summary])
    assert math.isfinite(summary.metrics.distance_m)
