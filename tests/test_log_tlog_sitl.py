"""A tlog recorded with pymavlink (a message hook writing each packet after its 8-byte
big-endian µs timestamp, as MAVProxy writes tlogs) while a ground station flies
the embedded SITL — a real MAVLink autopilot — at a speed-up: the reader gives vehicle
time (time_boot_ms), not the recorder's wall clock, the land detector's window, the
parameters as the autopilot sent them, and convert/report agree."""
import math
import struct
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from flighttest.cli import main
from flighttest.sim import SimConfig
from flighttest.sim.process import SitlProcess
from logs.flightlog import read_flight
from logs.metrics import flight_metrics

SPEEDUP = 20.0
GCS = 6          # MAV_TYPE_GCS
NAN = math.nan


def _until(conn, deadline_s: float, want, beat):
    """Messages until `want(msg)` (returned) or the wall deadline (None); heartbeats meanwhile."""
    end = time.time() + deadline_s
    while time.time() < end:
        beat()
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is not None and want(m):
            return m
    return None


def fly_and_record(tlog: Path) -> float:
    """Arm, take off to 10 m, land; the tlog written by pymavlink. Returns the wall
    seconds from the first heartbeat to the disarm."""
    config = SimConfig(port=0, speedup=SPEEDUP, vehicle="px4-sih-quadx")
    with SitlProcess(config) as sitl:
        conn = mavutil.mavlink_connection(sitl.url.replace("udpout://", "udpout:"), source_system=255,
                                          source_component=190)
        out = tlog.open("wb")
        conn.message_hooks.append(lambda _, m: m.get_type() == "BAD_DATA" or out.write(
            struct.pack(">Q", int(time.time() * 1e6)) + m.get_msgbuf()))
        last = [0.0]

        def beat():
            if time.time() - last[0] > 0.5:
                conn.mav.heartbeat_send(GCS, 8, 0, 0, 0)
                last[0] = time.time()

        assert _until(conn, 20, lambda m: m.get_type() == "HEARTBEAT" and m.autopilot == 12, beat)
        start = time.time()
        for msg_id, hz in ((33, 10), (30, 10), (32, 10), (1, 2), (245, 2), (24, 2), (2, 1)):   # streams
            conn.mav.command_long_send(1, 1, 511, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)
        conn.mav.param_request_list_send(1, 1)
        fix = _until(conn, 30, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0, beat)
        assert fix is not None
        conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)                  # arm
        conn.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, NAN, NAN, NAN, fix.alt / 1e3 + 10)   # takeoff
        assert _until(conn, 60, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 9000, beat)
        conn.mav.command_long_send(1, 1, 21, 0, 0, 0, 0, NAN, NAN, NAN, NAN)           # land
        assert _until(conn, 90, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                      and not m.base_mode & 128, beat)
        wall = time.time() - start
        _until(conn, 1.0, lambda m: False, beat)
        out.close()
    return wall


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tlog = tmp_path_factory.mktemp("tlog") / "flight.tlog"
    return tlog, fly_and_record(tlog)


def test_tlog_of_a_sped_up_sitl_flight_reads_in_vehicle_time(recorded):
    tlog, wall_s = recorded
    log = read_flight(tlog)
    m = flight_metrics(log)
    assert log.flight["source"] == "tlog" and log.flight["autopilot"] == "px4"
    assert m.window_source == "vehicle state in_air"              # EXTENDED_SYS_STATE
    gp = log.channel("/vehicle/global_position")
    span = gp.t[-1] - gp.t[0]
    # The recorder's own timestamps span the wall time; the samples, vehicle time.
    with tlog.open("rb") as f:
        first = struct.unpack(">Q", f.read(8))[0] / 1e6
    data = tlog.read_bytes()
    assert span > 5 * wall_s and span > 20.0, (span, wall_s)
    assert gp.t[0] < 1e6 < first                                    # boot time, not Unix time
    assert 9.0 < max(gp["alt_rel_m"]) < 12.0
    assert m.mission_time_s is not None and m.mission_time_s > 10.0
    assert len(data) > 10_000 and len(log.parameters) > 20
    # PX4 sends integer parameters bytewise in the float's bytes: decoded, SYS_AUTOSTART is
    # the px4-sih-quadx airframe's 10040 (read as a float it would be a denormal near 0).
    assert log.parameters["SYS_AUTOSTART"] == 10040


def test_converted_tlog_reports_the_same(recorded, tmp_path):
    tlog, _ = recorded
    out = tmp_path / "flight.mcap"
    assert main(["convert", str(tlog), "--out", str(out)]) == 0
    a, b = flight_metrics(read_flight(tlog)), flight_metrics(read_flight(out))
    assert b.mission_time_s == pytest.approx(a.mission_time_s, rel=0.01)
    assert b.distance_m == pytest.approx(a.distance_m, rel=0.01)
    assert b.battery_used_pct == pytest.approx(a.battery_used_pct, abs=0.01)
