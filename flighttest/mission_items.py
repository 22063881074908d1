"""planner.mission.mission.Mission -> MAVLink MISSION_ITEM_INT items for MissionRaw.

Waypoints stay in the global AMSL frame: the planner's altitudes are absolute (the
Mission plugin could only write relative ones). The autopilot-specific parts — home as
item 0, the takeoff frame, the camera commands — come from the adapter: ArduPilot gets
DO_MOUNT_CONTROL (205) for the gimbal manager's DO_GIMBAL_MANAGER_PITCHYAW (1000) and
DO_DIGICAM_CONTROL (203, shoot) for a single IMAGE_START_CAPTURE (2000), the commands
ArduCopter's mission has long run; PX4 takes the planner's items as they are.
Items without a position (FRAME_MISSION) carry params 5 and 6 as plain integers in x, y.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

from mavsdk.plugins.mission_raw import MissionItem

from planner.mission import missionfile
from planner.mission.mission import Mission

from .adapter import FRAME_GLOBAL_AMSL, FRAME_GLOBAL_RELATIVE, FRAME_MISSION, Adapter

NAV_WAYPOINT, NAV_TAKEOFF = missionfile.NAV_WAYPOINT, missionfile.NAV_TAKEOFF
FIRMWARE_ARDUPILOT = missionfile.FIRMWARE_ARDUPILOT
MOUNT_MODE_MAVLINK_TARGETING = 2   # MAV_MOUNT_MODE: angles from DO_MOUNT_CONTROL


@dataclass(frozen=True)
class RawItem:
    """One MISSION_ITEM_INT (x, y: degrees * 1e7)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    def to_mavsdk(self) -> MissionItem:
        return MissionItem(seq=self.seq, frame=self.frame, command=self.command,
                           current=self.current, autocontinue=self.autocontinue,
                           param1=self.param1, param2=self.param2, param3=self.param3,
                           param4=self.param4, x=self.x, y=self.y, z=self.z, mission_type=0)


@dataclass(frozen=True)
class MissionItems:
    """The items to upload and where the mission's waypoints sit among them."""

    items: tuple[RawItem, ...]
    waypoint_seqs: tuple[int, ...]   # seq of waypoint i of the Mission
    takeoff_seq: int                 # seq of the NAV_TAKEOFF item

    @property
    def total(self) -> int:
        return len(self.items)

    def waypoints_before(self, current_seq: int) -> int:
        """How many waypoints lie before item `current_seq` (i.e. were passed)."""
        return sum(1 for seq in self.waypoint_seqs if seq < current_seq)


def _deg_e7(deg: float) -> int:
    return int(round(deg * 1e7))


def mission_items(mission: Mission, adapter: Adapter) -> MissionItems:
    """The planner's items (planner.mission.missionfile: takeoff, cruise speed, waypoints with
    hold / acceptance radius / yaw at absolute altitude, then return or land), adapted:
    home as item 0 and a relative-altitude takeoff where the autopilot wants them.
    Item 0 is marked current, as MAVSDK requires."""
    items: list[RawItem] = []
    if adapter.home_is_item0:
        items.append(RawItem(seq=0, frame=FRAME_GLOBAL_AMSL, command=NAV_WAYPOINT, current=1,
                             x=_deg_e7(mission.launch_lat_deg), y=_deg_e7(mission.launch_lon_deg),
                             z=mission.launch_amsl_m))
    waypoint_seqs = []
    takeoff_seq = len(items)  # the planner's missions start with NAV_TAKEOFF
    for planned in missionfile.mission_items(mission):
        if adapter.autopilot == "ardupilot":
            planned = ardupilot_camera_item(planned)
        p1, p2, p3, p4, lat, lon, alt = planned["params"]
        frame = planned["frame"]
        if planned["command"] == NAV_TAKEOFF and adapter.takeoff_frame == FRAME_GLOBAL_RELATIVE:
            frame, alt = FRAME_GLOBAL_RELATIVE, mission.takeoff_alt_agl
        if planned["command"] == NAV_WAYPOINT:
            waypoint_seqs.append(len(items))
            p1 = max(p1, adapter.min_hold_s)
        x, y = (int(round(lat)), int(round(lon))) if frame == FRAME_MISSION else (_deg_e7(lat), _deg_e7(lon))
        items.append(RawItem(seq=len(items), frame=frame, command=planned["command"],
                             param1=p1, param2=p2, param3=p3, param4=p4,
                             x=x, y=y, z=alt, current=int(not items)))
    return MissionItems(items=tuple(items), waypoint_seqs=tuple(waypoint_seqs), takeoff_seq=takeoff_seq)


def ardupilot_camera_item(planned: dict) -> dict:
    """A planner item as ArduCopter runs it: the gimbal by DO_MOUNT_CONTROL (pitch, roll
    0, yaw, mode MAVLink targeting in p7) and a still by DO_DIGICAM_CONTROL (p5 shoot)."""
    p = planned["params"]
    if planned["command"] == missionfile.DO_GIMBAL_MANAGER_PITCHYAW:
        params = [p[0], 0.0, p[1], 0.0, 0.0, 0.0, float(MOUNT_MODE_MAVLINK_TARGETING)]
        return {**planned, "command": missionfile.DO_MOUNT_CONTROL, "params": params}
    if planned["command"] == missionfile.IMAGE_START_CAPTURE and p[2] == 1.0:
        return {**planned, "command": missionfile.DO_DIGICAM_CONTROL, "params": [0.0] * 4 + [1.0, 0.0, 0.0]}
    return planned


def plan_attachment(mission: Mission, adapter: Adapter) -> bytes:
    """The mission as a QGroundControl .plan (for the recording's mission.plan)."""
    firmware = missionfile.FIRMWARE_PX4 if adapter.autopilot == "px4" else FIRMWARE_ARDUPILOT
    return json.dumps(missionfile.plan_document(mission, firmware_type=firmware), indent=1).encode()
