"""The autopilots' own logs (PX4 ULog, ArduPilot DataFlash, MAVLink tlog) read into the
FlightLog every command reads, on real logs (tests/data/logs/README.md), checked
against what pyulog and pymavlink give directly."""
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader, mavutil
from pyulog import ULog

from flighttest.cli import main
from logs.errors import LogError
from logs.flightlog import read_flight
from logs.metrics import flight_metrics

LOGS = Path(__file__).parent / "data" / "logs"
BIN = LOGS / "arducopter-3.3-log171.bin"
TLOG = LOGS / "arduplane-3.10-quadplane-sitl.tlog"
ULG = LOGS / "px4-sitl-takeoff-rtl.ulg"
HOP = LOGS / "px4-cubeorange-hop.ulg"
NEVER = LOGS / "px4-fmuv4pro-never-armed.ulg"


def _path_length(t_lat_lon: np.ndarray, alt: np.ndarray) -> float:
    """3D length of a geodetic track (local tangent plane at its first point)."""
    lat, lon = t_lat_lon[:, 1], t_lat_lon[:, 2]
    r = 6378137.0
    x = np.radians(lon - lon[0]) * r * np.cos(np.radians(lat[0]))
    y = np.radians(lat - lat[0]) * r
    return float(np.linalg.norm(np.diff(np.column_stack([x, y, alt]), axis=0), axis=1).sum())


@pytest.mark.parametrize("path, source", [(BIN, "dataflash"), (TLOG, "tlog"), (ULG, "ulog"), (HOP, "ulog")])
def test_format_is_told_by_content_not_extension(path, source, tmp_path):
    renamed = tmp_path / "flight.dat"
    renamed.write_bytes(path.read_bytes())
    log = read_flight(renamed)
    assert log.flight["source"] == source and log.flight["backend"] == "log"
    assert log.channel("/vehicle/global_position") is not None and log.channel("/vehicle/attitude") is not None
    assert len(log.parameters) > 100


def test_old_arducopter_dataflash_against_gps_and_barometer():
    """ArduCopter 3.3 (CURR, not BAT; TimeMS clock; GPS week time): time and distance
    within 5 % of the log's own GPS track and barometer, read directly with DFReader."""
    log = read_flight(BIN)
    m = flight_metrics(log)
    reader = DFReader.DFReader_binary(str(BIN), zero_time_base=False)
    gps, baro, events = [], [], []
    while (msg := reader.recv_match(type=["GPS", "BARO", "EV"])) is not None:
        d = msg.to_dict()
        if msg.get_type() == "GPS" and d["Status"] >= 3:
            gps.append((d["T"] / 1e3, d["Lat"], d["Lng"]))
        elif msg.get_type() == "BARO":
            baro.append((d["TimeMS"] / 1e3, d["Alt"]))
        elif msg.get_type() == "EV":
            events.append(d["Id"])
    gps, baro = np.array(gps), np.array(baro)
    # Airborne where the barometer (1 s running median) is 1 m above its level at boot.
    smooth = np.array([np.median(baro[max(0, i - 5):i + 6, 1]) for i in range(len(baro))])
    takeoff = baro[np.flatnonzero(smooth - np.median(smooth[:100]) > 1.0)[0], 0]
    end = max(gps[-1, 0], baro[-1, 0])   # the log ends in the air (no LAND_COMPLETE event)
    assert 18 not in events and not log.channel("/vehicle/state")["in_air"][-1] is False
    inside = (gps[:, 0] >= takeoff) & (gps[:, 0] <= end)
    distance = _path_length(gps[inside], np.interp(gps[inside, 0], baro[:, 0], baro[:, 1]))
    assert m.mission_time_s == pytest.approx(end - takeoff, rel=0.05)
    assert m.distance_m == pytest.approx(distance, rel=0.05)
    assert m.window_source == "vehicle state in_air"      # EV NOT_LANDED, the log's land detector
    bat = log.channel("/vehicle/battery")
    assert 14.0 < np.nanmedian(bat["voltage_v"]) < 17.0    # centivolts scaled: a 4S pack
    assert m.battery_used_wh is not None and m.battery_used_wh > 0
    assert log.flight["firmware"].startswith("APM:Copter V3.3") and log.flight["started_utc"].startswith("2015-11-21")
    assert log.parameters["BATT_CAPACITY"] == 5200


def test_tlog_in_vehicle_time_against_gps_and_barometer():
    """A tlog: vehicle time from time_boot_ms, not the recorder's clock; time and
    distance within 5 % of GPS_RAW_INT and SCALED_PRESSURE read directly."""
    log = read_flight(TLOG)
    m = flight_metrics(log)
    conn = mavutil.mavlink_connection(str(TLOG))
    gps, pressure, boot, wall = [], [], None, []
    while (msg := conn.recv_match(type=["GPS_RAW_INT", "SCALED_PRESSURE", "ATTITUDE"])) is not None:
        if msg.get_srcSystem() != 1:
            continue
        if msg.get_type() == "ATTITUDE":
            boot = msg.time_boot_ms / 1e3
            wall.append(msg._timestamp)
        elif msg.get_type() == "SCALED_PRESSURE":
            pressure.append((msg.time_boot_ms / 1e3, msg.press_abs))
        elif msg.fix_type >= 3 and boot is not None:
            gps.append((boot, msg.lat / 1e7, msg.lon / 1e7))
    gps, pressure = np.array(gps), np.array(pressure)
    height = 44330.0 * (1 - (pressure[:, 1] / np.median(pressure[:20, 1])) ** 0.1903)
    air = np.flatnonzero(height > 1.0)
    takeoff, landing = pressure[air[0], 0], pressure[air[-1] + 1, 0]
    inside = (gps[:, 0] >= takeoff) & (gps[:, 0] <= landing)
    distance = _path_length(gps[inside], np.interp(gps[inside, 0], pressure[:, 0], height))
    assert m.mission_time_s == pytest.approx(landing - takeoff, rel=0.05)
    assert m.distance_m == pytest.approx(distance, rel=0.05)
    att = log.channel("/vehicle/attitude")
    assert att.t[-1] - att.t[0] == pytest.approx(log.end_s - att.t[0], abs=5.0)
    assert abs((att.t[-1] - att.t[0]) - (wall[-1] - wall[0])) < 60   # the same flight...
    assert att.t[0] < 1e6 < wall[0]                                   # ...on the vehicle's clock
    assert m.battery_used_wh is None and any("not in log" in w for w in log.warnings)
    assert log.flight["vehicle"] == "plane" and "QLAND" in set(log.channel("/vehicle/flight_mode")["mode"])
    assert "Land complete" in set(log.channel("/vehicle/status_text")["message"])
    assert b'"command": 22' in log.attachments["mission.plan"]         # the mission download


def test_px4_ulog_window_from_its_land_detector():
    log = read_flight(ULG)
    m = flight_metrics(log)
    u = ULog(str(ULG))
    land = u.get_dataset("vehicle_land_detected").data
    t, landed = land["timestamp"] / 1e6, land["landed"]
    up = t[np.flatnonzero(landed == 0)[0]]
    down = t[np.flatnonzero((landed == 1) & (t > up))[0]]
    assert (m.takeoff_s, m.landing_s) == pytest.approx((up, down))
    assert list(log.events("takeoff")) == pytest.approx([up]) and list(log.events("landed")) == pytest.approx([down])
    assert {"TAKEOFF", "HOLD", "RETURN_TO_LAUNCH"} <= set(log.channel("/vehicle/flight_mode")["mode"])
    assert m.battery_used_pct > 0 and m.battery_used_wh is None    # SITL battery: no current sensor
    assert len(log.parameters) == len(u.initial_parameters)
    assert any("Takeoff detected" in s for s in log.channel("/vehicle/status_text")["message"])
    gp = log.channel("/vehicle/global_position")
    assert 2.0 < np.nanmax(gp["alt_rel_m"]) < 3.5     # "Using default takeoff altitude: 2.5 m"


def test_never_armed_log_says_so_and_gives_no_flight_metrics():
    log = read_flight(NEVER)
    m = flight_metrics(log)
    assert m.mission_time_s is None and m.distance_m is None and m.battery_used_pct is None
    assert any(w.startswith("no flight in this log: never took off") and "never armed" in w for w in m.warnings)


def test_damaged_truncated_and_foreign_files(tmp_path, capsys):
    cut = tmp_path / "cut.bin"
    cut.write_bytes(BIN.read_bytes()[:1_000_000])
    log = read_flight(cut)
    assert not log.complete and "truncated" in log.warnings[0] and "up to vehicle time" in log.warnings[0]
    assert flight_metrics(log).mission_time_s is None or flight_metrics(log).mission_time_s < 171
    head = tmp_path / "head.ulg"
    head.write_bytes(ULG.read_bytes()[:300])
    with pytest.raises(LogError, match="head.ulg"):
        read_flight(head)
    foreign = tmp_path / "notes.bin"
    foreign.write_bytes(b"PK\x03\x04 not a log at all" * 10)
    assert main(["report", str(foreign), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "not a flight log" in err and "notes.bin" in err and "ULog" in err


def test_report_and_extract_take_logs_mixed(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(BIN), str(TLOG), str(ULG), str(NEVER), "--out", str(out)]) == 0
    text = capsys.readouterr()
    assert "arducopter-3.3-log171" in text.out and "px4-fmuv4pro-never-armed" in text.out
    assert "never took off" in text.err
    assert (out / "table.json").is_file()
    assert main(["extract", str(TLOG), "--out", str(tmp_path / "x")]) == 0
    params = (tmp_path / "x" / "autopilot.params").read_text()
    assert params.startswith("#") and "\t" in params.splitlines()[-1]
    assert (tmp_path / "x" / "mission.plan").is_file()


def test_review_and_show_take_logs(tmp_path, capsys):
    rrd = tmp_path / "logs.rrd"
    assert main(["review", str(BIN), str(ULG), "--save", str(rrd)]) == 0
    assert rrd.stat().st_size > 10_000 and "2 flight(s)" in capsys.readouterr().out
    renamed = tmp_path / "flight.data"          # told by content in `show` too
    renamed.write_bytes(TLOG.read_bytes())
    assert main(["show", str(renamed), "--save", str(tmp_path / "s.rrd")]) == 0


@pytest.mark.parametrize("path", [BIN, TLOG, ULG, HOP], ids=lambda p: p.suffix)
def test_mangled_logs_are_read_or_refused_never_a_traceback(path, tmp_path, capsys):
    """Cut and bit-flipped copies (seeded): read up to the damage, or refused (exit 2)."""
    import random
    rng = random.Random(29)
    data = path.read_bytes()
    for k in range(6):
        d = bytearray(data[:rng.randrange(1, len(data))] if k % 2 else data)
        for _ in range(rng.randrange(1, 40) if k % 3 else 0):
            i = rng.randrange(len(d))
            d[i] ^= 1 << rng.randrange(8)
        mangled = tmp_path / f"m{k}{path.suffix}"
        mangled.write_bytes(bytes(d))
        try:
            log = read_flight(mangled)
            flight_metrics(log)
        except LogError as exc:
            assert mangled.name in str(exc)
        if k != 1:
            continue
        code = main(["extract", str(mangled), "--out", str(tmp_path / f"r{k}")])
        assert code in (0, 2)
        err = capsys.readouterr().err
        assert "Traceback" not in err and "internal error" not in err


def test_report_names_each_logs_source_window_and_gps(tmp_path, capsys):
    assert main(["report", str(BIN), str(NEVER), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.strip().startswith("arducopter-3.3-log171:"))
    assert "DataFlash log" in line and "2015-11-21" in line and "land detector" in line and "9 satellites" in line
    assert "never took off" in next(x for x in out.splitlines() if "px4-fmuv4pro-never-armed:" in x)
