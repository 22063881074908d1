"""The ground-station link PX4 SITL offers beside the API link (issue 25): PX4's
`mavlink start -u 18570 -o 14550` pushes its "normal" stream set to UDP 14550, where
QGroundControl listens and picks the vehicle up by itself.

The embedded simulator does the same: from boot it sends HEARTBEAT and the normal
mode's streams (src/modules/mavlink/mavlink_main.cpp, MAVLINK_MODE_NORMAL, rates in
vehicle time) to the ground station's address whether or not anyone answers, and
answers it as the harness link does: mission download and upload, the parameter
protocol, commands. A command that changes the flight (return, land, pause, a mode, a
new mission) is announced in a STATUSTEXT starting GCS_TEXT on every link, so the
harness records who took the vehicle over. Several simulators share one ground-station
port as PX4 instances do: each with its own MAVLink system id (flighttest.backends).
With the ArduCopter persona the streams stay off until the ground station asks
(REQUEST_DATA_STREAM), as ArduPilot's do.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from .config import DEFAULT_GCS, GCS_TEXT
from .mavlink_link import MavlinkLink
from .persona import Persona
from .vehicle import SEVERITY_NOTICE

# PX4 MAVLINK_MODE_NORMAL (v1.16), the streams the embedded simulator can build; the
# mission manager adds MISSION_CURRENT at 1 Hz.
GCS_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_WIND_COV: 0.5,
}
# A ground station needs far less than the harness: at a speed-up these are thinned to it.
GCS_STREAM_BUDGET_HZ = 300.0
# Commands by which a ground station takes the flight over.
TAKEOVER_COMMANDS = {
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "return to launch",
    mavlink.MAV_CMD_NAV_LAND: "land",
    mavlink.MAV_CMD_DO_SET_MODE: "mode change",
    mavlink.MAV_CMD_DO_REPOSITION: "reposition (pause)",
    mavlink.MAV_CMD_DO_PAUSE_CONTINUE: "pause/continue",
    mavlink.MAV_CMD_MISSION_START: "mission start",
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "arm/disarm",
    mavlink.MAV_CMD_NAV_TAKEOFF: "takeoff",
    mavlink.MAV_CMD_DO_CHANGE_SPEED: "speed change",
}


def parse_gcs(text: str) -> tuple[str, int] | None:
    """"udp://HOST:PORT" or "HOST:PORT" -> (host, port); "none" -> None (no GCS link)."""
    value = text.strip()
    if value.lower() == "none":
        return None
    if value.startswith("udp://"):
        value = value[len("udp://"):]
    elif "://" in value:
        raise ValueError(f"ground-station link {text!r}: only udp:// is offered (or none)")
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"ground-station link {text!r} is not udp://HOST:PORT (e.g. udp://127.0.0.1:14550) or none")
    return host, int(port)


def format_gcs(peer: tuple[str, int] | None) -> str:
    return "none" if peer is None else f"udp://{peer[0]}:{peer[1]}"


class GroundStationLink(MavlinkLink):
    """A MavlinkLink that pushes to a fixed ground-station address from boot, at PX4's
    normal-mode rates, without the camera component's messages (those go to the harness)."""

    def __init__(self, autopilot, *, peer: tuple[str, int], speedup: float, persona: Persona, system_id: int):
        super().__init__(autopilot, gcs_port=peer[1], gcs_host=peer[0], speedup=speedup, persona=persona,
                         system_id=system_id, stream_budget_hz=GCS_STREAM_BUDGET_HZ, rates_hz=GCS_RATES_HZ)
        self.takeovers = 0

    def listening(self, now_wall: float) -> bool:
        return True   # PX4 pushes to 14550 whether or not a ground station answers

    def _camera_messages(self) -> None:
        pass

    def handle(self, m) -> None:
        if getattr(m, "target_system", 0) in (0, self.system_id):
            what = self._takeover(m)
            if what:
                self.takeovers += 1
                self.ap.say(f"{GCS_TEXT}{what} from the ground station (system {m.get_srcSystem()})",
                            SEVERITY_NOTICE)
        super().handle(m)

    @staticmethod
    def _takeover(m) -> str:
        kind = m.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return TAKEOVER_COMMANDS.get(m.command, "")
        if kind == "SET_MODE":
            return "mode change"
        if kind == "MISSION_COUNT" and getattr(m, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION:
            return "mission upload"
        return ""
