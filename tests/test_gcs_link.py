"""The embedded simulator's ground-station link (issue 25.1), as PX4 SITL's to UDP 14550:
a ground station that only listens hears the heartbeat and the telemetry; one that asks
gets the mission the harness uploaded and the parameters; a return, land or pause it commands
acts on the vehicle and the recording says who commanded it. pymavlink plays QGroundControl."""
import math
import subprocess
import sys
import threading
import time

import pytest
from pymavlink import mavutil

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.commands import DEFAULT_GCS_URL
from flighttest.sim.config import DEFAULT_GCS, SimConfig, to_argv
from flighttest.sim.gcs_link import format_gcs, parse_gcs
from flighttest.recorder import read_recording
from planner.mission.missionfile import write_plan


def free_udp_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_address_is_parsed_and_the_default_is_px4_sitls():
    assert parse_gcs("udp://127.0.0.1:14550") == ("127.0.0.1", 14550) == DEFAULT_GCS
    assert parse_gcs("10.0.0.5:14560") == ("10.0.0.5", 14560) and parse_gcs("None") is None
    assert format_gcs(DEFAULT_GCS) == DEFAULT_GCS_URL and format_gcs(None) == "none"
    for bad in ("tcp://127.0.0.1:5760", "127.0.0.1", "udp://127.0.0.1:0", "udp://:14550", "udp://h:port"):
        with pytest.raises(ValueError, match="ground-station link"):
            parse_gcs(bad)
    assert "--gcs" in to_argv(SimConfig()) and to_argv(SimConfig(gcs=None))[-1] != "udp://127.0.0.1:14550"
    assert to_argv(SimConfig(gcs=None))[to_argv(SimConfig(gcs=None)).index("--gcs") + 1] == "none"


def test_a_bad_gcs_address_is_refused_by_name(tmp_path):
    sim = subprocess.run([sys.executable, "-m", "flighttest.sim", "--gcs", "tcp://x:1"], capture_output=True,
                         text=True, timeout=60)
    assert sim.returncode == 2 and "--gcs" in sim.stderr and "only udp://" in sim.stderr
    fly = subprocess.run([sys.executable, "-m", "flighttest.cli", "fly", "none.plan", "--gcs", "udp://h"],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert fly.returncode == 2 and "Traceback" not in fly.stderr


def test_a_listening_ground_station_hears_the_vehicle_from_boot():
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    sim = subprocess.Popen([sys.executable, "-m", "flighttest.sim", "--port", "0", "--sysid", "9", "--speedup", "5",
                            "--gcs", f"udp://127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    try:
        assert sim.stdout.readline().startswith("READY")
        seen: dict[str, int] = {}
        until = time.monotonic() + 4.0   # nothing sent to it: PX4 pushes regardless
        while time.monotonic() < until:
            m = gcs.recv_match(blocking=True, timeout=0.5)
            if m is not None and m.get_srcSystem() == 9:
                seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
        for kind in ("HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "BATTERY_STATUS",
                     "MISSION_CURRENT", "EXTENDED_SYS_STATE", "HOME_POSITION"):
            assert seen.get(kind), (kind, seen)
        # PX4's normal-mode rates: ATTITUDE 15 Hz against GLOBAL_POSITION_INT 5 Hz (vehicle time)
        assert 2.0 <= seen["ATTITUDE"] / seen["GLOBAL_POSITION_INT"] <= 4.0, seen
        assert "NAMED_VALUE_FLOAT" not in seen and "CAMERA_IMAGE_CAPTURED" not in seen   # the harness's only
        gcs.mav.param_request_read_send(9, 1, b"NAV_ACC_RAD", -1)
        value = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert value is not None and value.param_id == "NAV_ACC_RAD" and value.param_count >= 300
    finally:
        sim.terminate()
        sim.wait(timeout=10)


class GroundStation(threading.Thread):
    """pymavlink as QGroundControl: heartbeats, reads the vehicle's mission once it flies,
    then sends its command (a return by default)."""

    def __init__(self, port: int, command: tuple = (mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,)):
        super().__init__(daemon=True)
        self.command = command   # (MAV_CMD, param1, ...) sent once the vehicle is in the air
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.kinds: set[str] = set()
        self.positions = 0
        self.sysid = None
        self.mission: list = []
        self.count = None
        self.rtl_ack = None
        self.stop = threading.Event()

    def run(self):
        beat = 0.0
        until = time.monotonic() + 240
        while not self.stop.is_set() and time.monotonic() < until:
            if time.monotonic() - beat > 1.0:
                self.link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, 0)
                beat = time.monotonic()
            m = self.link.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            kind = m.get_type()
            self.kinds.add(kind)
            if kind == "HEARTBEAT" and m.type != mavutil.mavlink.MAV_TYPE_GCS:
                self.sysid = m.get_srcSystem()
            elif kind == "GLOBAL_POSITION_INT":
                self.positions += 1
                if self.count is None and m.relative_alt > 8000:   # in the air, the mission uploaded
                    self._download()
                    params = (list(self.command[1:]) + [0.0] * 7)[:7]
                    self.link.mav.command_long_send(self.sysid, 1, self.command[0], 0, *params)
            elif kind == "COMMAND_ACK" and m.command == self.command[0]:
                self.rtl_ack = m.result

    def _download(self):
        self.link.mav.mission_request_list_send(self.sysid, 1)
        count = self.link.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
        self.count = count.count if count else -1
        for seq in range(max(self.count, 0)):
            self.link.mav.mission_request_int_send(self.sysid, 1, seq)
            item = self.link.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=5)
            if item is None:
                break
            self.mission.append(item)
        self.link.mav.mission_ack_send(self.sysid, 1, 0)


def _fly_with_station(tmp_path, command: tuple = (mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,)):
    """A square rehearsal flown with a GroundStation on its GCS port sending `command`:
    (the station, the finished `fly`, the mission)."""
    port = free_udp_port()
    mission = local_mission(MEADOWBROOK, [(0, 0, 15), (60, 0, 15), (60, 60, 15), (0, 60, 15), (0, 0, 15)],
                            name="gcs", takeoff_alt_agl=15.0)
    plan = tmp_path / "gcs.plan"
    write_plan(mission, plan)
    station = GroundStation(port, command)
    station.start()
    fly = subprocess.run([sys.executable, "-m", "flighttest.cli", "fly", str(plan), "--speedup", "10",
                          "--gcs", f"udp://127.0.0.1:{port}", "--out", str(tmp_path / "gcs.mcap")],
                         capture_output=True, text=True, timeout=300)
    station.stop.set()
    station.join(timeout=5)
    return station, fly, mission


@pytest.mark.slow
def test_a_ground_station_follows_the_rehearsal_downloads_its_mission_and_takes_it_home(tmp_path):
    station, fly, mission = _fly_with_station(tmp_path)
    # it heard the vehicle and its telemetry, and got the uploaded mission item by item
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SYS_STATUS", "BATTERY_STATUS",
            "MISSION_CURRENT", "STATUSTEXT"} <= station.kinds, station.kinds
    assert station.positions > 20 and station.count and station.count >= mission.n + 1   # takeoff, waypoints, RTL
    assert len(station.mission) == station.count
    waypoints = [m for m in station.mission if m.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT]
    assert abs(waypoints[1].x * 1e-7 - mission.waypoints[1].lat_deg) < 1e-6
    assert station.rtl_ack == mavutil.mavlink.MAV_RESULT_ACCEPTED
    # the return it commanded acted on the vehicle, and the flight says who commanded it
    assert fly.returncode == 1, fly.stderr
    recording = read_recording(tmp_path / "gcs.mcap")
    assert "RTL (return to launch from the ground station (system 255))" in recording.metadata["outcome"]["reason"]
    events = [e for e in recording.topic("/flight/event") if e["event"] == "gcs_command"]
    assert events and "return to launch" in events[0]["detail"]
    assert recording.metadata["outcome"]["status"] == "failed"
    assert not [e for e in recording.topic("/flight/event") if e["event"] == "failsafe"
                and "switched" in e.get("detail", "")]


@pytest.mark.slow
@pytest.mark.parametrize("command, words", [
    ((mavutil.mavlink.MAV_CMD_NAV_LAND,), "land"),
    # QGroundControl's Pause on PX4: a reposition to where it is (NaN), switching to Hold
    ((mavutil.mavlink.MAV_CMD_DO_REPOSITION, -1, mavutil.mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
      math.nan, math.nan, math.nan, math.nan), "reposition (pause)"),
])
def test_land_or_pause_from_the_ground_station_act_on_the_vehicle_and_are_recorded(tmp_path, command, words):
    """QGroundControl's Land and Pause buttons (MAV_CMD_NAV_LAND; for PX4 QGroundControl's
    pause is MAV_CMD_DO_REPOSITION to NaN with the change-mode flag) during a rehearsal: accepted, acted on (the mission is not flown to its end),
    and recorded as the ground station's command."""
    station, fly, _ = _fly_with_station(tmp_path, command)
    assert station.rtl_ack == mavutil.mavlink.MAV_RESULT_ACCEPTED, station.rtl_ack
    assert fly.returncode == 1, fly.stderr   # taken from the harness: not the mission it was asked to fly
    recording = read_recording(tmp_path / "gcs.mcap")
    assert f"{words} from the ground station (system 255)" in recording.metadata["outcome"]["reason"], \
        recording.metadata["outcome"]
    events = [e for e in recording.topic("/flight/event") if e["event"] == "gcs_command"]
    assert events and words in events[0]["detail"], events
