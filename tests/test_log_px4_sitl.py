"""One real flight seen three ways: a real PX4 v1.16 SITL (SIH quadrotor) flying our
dense-vwsgaplus mission, logged by PX4 itself (ULog), by a pymavlink tlog of the ground
station's stream, and by our harness (MCAP) — tests/data/logs/README.md. The readers
must agree with our recording and with an independent computation from pyulog."""
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from flighttest.cli import main
from logs.flightlog import read_flight
from logs.metrics import flight_metrics

LOGS = Path(__file__).parent / "data" / "logs"
ULG = LOGS / "px4-1.16-sitl-dense-vwsgaplus.ulg"
TLOG = LOGS / "px4-1.16-sitl-dense-vwsgaplus.tlog"
MCAP = LOGS / "px4-1.16-sitl-dense-vwsgaplus.mcap"


@pytest.fixture(scope="module")
def logs():
    return {p.suffix: read_flight(p) for p in (ULG, TLOG, MCAP)}   # the tlog takes seconds: once


@pytest.fixture(scope="module")
def metrics(logs):
    return {suffix: flight_metrics(log) for suffix, log in logs.items()}


def _running_mean(y: np.ndarray, n: int) -> np.ndarray:
    return np.convolve(np.pad(y, (n // 2, n - 1 - n // 2), mode="edge"), np.ones(n) / n, mode="valid")


@pytest.mark.parametrize("suffix", [".ulg", ".tlog"])
def test_the_autopilots_logs_agree_with_our_recording(metrics, suffix):
    ours, theirs = metrics[".mcap"], metrics[suffix]
    assert theirs.window_source == ours.window_source == "vehicle state in_air"
    assert theirs.mission_time_s == pytest.approx(ours.mission_time_s, rel=0.01)
    assert theirs.distance_m == pytest.approx(ours.distance_m, rel=0.01)
    assert theirs.battery_used_pct == pytest.approx(ours.battery_used_pct, abs=5.0)   # tlog: whole %
    assert theirs.battery_used_wh is None            # PX4 SITL's battery has no current
    assert ours.mission_time_s > 200 and ours.distance_m > 300


def test_ulog_against_its_gps_and_barometer(metrics):
    """Time from PX4's barometer (1 s mean, 0.3 m above its level on the ground) and the
    distance along the GPS receiver's track (1 s mean: SIH's GPS noise) with that height,
    both read with pyulog directly: within 5 % of the reader's."""
    u = ULog(str(ULG), ["vehicle_gps_position", "vehicle_air_data"])
    gps = u.get_dataset("vehicle_gps_position").data
    air = u.get_dataset("vehicle_air_data").data
    ok = gps["fix_type"] >= 3
    tg, lat, lon = gps["timestamp"][ok] / 1e6, gps["latitude_deg"][ok], gps["longitude_deg"][ok]
    tb = air["timestamp"] / 1e6
    baro = _running_mean(air["baro_alt_meter"].astype(float), 5)
    up = np.flatnonzero(baro - np.median(baro[:25]) > 0.3)
    takeoff, landing = tb[up[0]], tb[up[-1] + 1]
    r = 6378137.0
    x = _running_mean(np.radians(lon - lon[0]) * r * np.cos(np.radians(lat[0])), 4)
    y = _running_mean(np.radians(lat - lat[0]) * r, 4)
    inside = (tg >= takeoff) & (tg <= landing)
    xyz = np.column_stack([x[inside], y[inside], np.interp(tg[inside], tb, baro)])
    distance = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
    m = metrics[".ulg"]
    assert m.mission_time_s == pytest.approx(landing - takeoff, rel=0.05)
    assert m.distance_m == pytest.approx(distance, rel=0.05)


def test_ulog_and_tlog_carry_what_px4_logged(logs):
    ulog, tlog = logs[".ulg"], logs[".tlog"]
    assert ulog.flight["firmware"].startswith("v1.16.0") and ulog.flight["vehicle"] == "PX4_SITL"
    assert ulog.parameters["SYS_AUTOSTART"] == 10040 and ulog.parameters["COM_RC_IN_MODE"] == 4
    assert {"HOLD", "MISSION", "RETURN_TO_LAUNCH"} <= set(ulog.channel("/vehicle/flight_mode")["mode"])
    assert {"MISSION", "RETURN_TO_LAUNCH"} <= set(tlog.channel("/vehicle/flight_mode")["mode"])
    progress = ulog.channel("/mission/progress")
    assert progress["current"].max() >= 30          # the 34 waypoints were flown through
    # The tlog was recorded at about 7x: its samples are in vehicle time all the same.
    gp = tlog.channel("/vehicle/global_position")
    assert gp.t[-1] - gp.t[0] > 250


def test_compare_the_recording_with_the_autopilots_own_log(tmp_path, capsys):
    """Our recording as the rehearsal, PX4's ULog of the same flight as the real one:
    every phase agrees (the ULog phased at the recording's mission items)."""
    assert main(["compare", str(MCAP), str(ULG), "--out", str(tmp_path / "c"), "--no-rerun"]) == 0
    import json
    result = json.loads((tmp_path / "c" / "compare.json").read_text())
    ratios = {p["name"]: p["ratio"] for p in result["fidelity"]["phases"]}
    for name in ("takeoff", "waypoint legs", "rtl", "landing", "whole mission"):
        assert ratios[name] == pytest.approx(1.0, abs=0.05), name
    assert result["passed"] and "predicted the real flight" in capsys.readouterr().out


def test_camera_stills_in_px4s_log_are_those_our_recording_has():
    """A photo mission on the real PX4 v1.16 SITL with its camera trigger on (TRIG_MODE 1,
    as the log's parameters say): PX4's camera_capture stills in its ULog are the
    CAMERA_IMAGE_CAPTURED stills our recording holds — same count, index, time, place
    and camera attitude."""
    ulog = read_flight(LOGS / "px4-1.16-sitl-photo-trig.ulg")
    ours = read_flight(LOGS / "px4-1.16-sitl-photo-trig.mcap").channel("/camera/capture")
    theirs = ulog.channel("/camera/capture")
    assert ulog.parameters["TRIG_MODE"] == 1
    stills = ours["source"] == "CAMERA_IMAGE_CAPTURED"
    assert len(theirs) == stills.sum() >= 30 and set(theirs["source"]) == {"CAMERA_IMAGE_CAPTURED"}
    assert list(theirs["image_index"]) == list(ours["image_index"][stills])
    assert np.abs(theirs.t - ours.t[stills]).max() < 0.5
    assert np.abs(theirs["lat_deg"] - ours["lat_deg"][stills]).max() * 111e3 < 1.0
    assert np.abs(theirs["qw"] - ours["qw"][stills]).max() < 1e-3


def test_ulog_parameters_are_the_autopilots_dump(logs):
    """The SITL's parameter dump (QGC .params, fetched over MAVLink from the same build
    and boot settings) read by planner/vehicle/paramfile.py equals every parameter in the ULog,
    and survives the shared contract's text both ways."""
    from planner.vehicle.paramfile import format_qgc_params, read_params

    dump = read_params(LOGS / "px4-1.16-sitl.params")
    ulog = logs[".ulg"].parameters
    assert len(dump) == len(ulog) > 900
    assert all(ulog[k] == pytest.approx(v.value, rel=1e-6, abs=1e-9) for k, v in dump.items())
    assert {k: v.is_int for k, v in read_params(format_qgc_params(dump)).items()} == {k: v.is_int for k, v in dump.items()}
