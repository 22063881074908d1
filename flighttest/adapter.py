"""Every PX4 / ArduPilot difference the harness must know, in one place.

- ArduPilot's mission item 0 is home; PX4's mission starts with the first real item.
- ArduCopter needs NAV_TAKEOFF as its first command, and AUTO does not take off from the
  ground (without AUTO_OPTIONS): the harness takes off in GUIDED first, then starts AUTO.
  PX4 takes off in MISSION mode from the mission's own NAV_TAKEOFF item.
- ArduCopter ignores the per-item acceptance radius (param2) and uses a parameter:
  WP_RADIUS_M (m) since the Jan 2026 master (4.8-dev renamed WPNAV_* to WP_*),
  WPNAV_RADIUS (cm) before.
  PX4 honours param2 (NAV_ACC_RAD otherwise), but accepts a waypoint only within
  NAV_MC_ALT_RAD (0.8 m) vertically while its trajectory already bends towards the next
  waypoint's altitude: flying through a waypoint with a tight radius it can pass 3-4 m
  high, and then flies on along the leg for ever (PX4 SIH, main of Aug 2026). A hold
  time makes PX4 stop at the waypoint (no next setpoint), so every waypoint gets one.
- MAVSDK reports ArduPilot's GUIDED as OFFBOARD, AUTO as MISSION, RTL as
  RETURN_TO_LAUNCH, STABILIZE as STABILIZED: `mode_label` gives the autopilot's own name
  for display. ArduCopter's mission-ending RTL item runs inside AUTO (no mode change).
- ArduCopter is armed in GUIDED, switched to by MAV_CMD_DO_SET_MODE: a vehicle that an
  earlier flight left in AUTO is otherwise sent to HOLD by MAVSDK's arm(), which
  ArduCopter takes as BRAKE, and BRAKE refuses to arm.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.plugins.mavlink_direct import MavlinkMessage

# MAVLink frames of MISSION_ITEM_INT.
FRAME_GLOBAL_AMSL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE = 3
MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_RESULT_ACCEPTED = 0
MAV_COMP_ID_AUTOPILOT1 = 1
ARDUCOPTER_GUIDED = 4  # ArduCopter's custom mode number


@dataclass(frozen=True)
class ScaledParam:
    """An autopilot parameter holding a length: metres * `scale`, within [low, high]."""

    name: str
    scale: float
    low: float
    high: float

    def value(self, metres: float) -> float:
        return min(max(metres * self.scale, self.low), self.high)


@dataclass(frozen=True)
class Adapter:
    """How one autopilot family wants a mission and a flight handled."""

    autopilot: str                      # "px4" | "ardupilot"
    home_is_item0: bool                 # mission item 0 is the home position
    takeoff_before_mission: bool        # take off (GUIDED) first, then start the mission
    takeoff_frame: int                  # frame of the NAV_TAKEOFF item
    acceptance_params: tuple[ScaledParam, ...]  # what sets the acceptance radius, newest name first
    arm_mode: tuple[str, int] | None              # (name, custom mode) to arm in; None: as it is
    min_hold_s: float = 0.0             # shortest hold at a waypoint (stop there rather than fly through)
    mode_names: dict[str, str] = field(default_factory=dict)  # MAVSDK name -> autopilot name
    # Parameters that make an uploaded geofence count (ArduPilot ignores one while
    # FENCE_ENABLE is 0, its default; PX4 enforces any uploaded fence with GF_ACTION).
    fence_enable: tuple[tuple[str, float], ...] = ()

    def mode_label(self, mavsdk_mode: str) -> str:
        """The name the autopilot itself uses for a MAVSDK flight mode."""
        return self.mode_names.get(mavsdk_mode, mavsdk_mode)

    def acceptance_settings(self, acceptance_m: float) -> tuple[tuple[str, float], ...]:
        """(name, value) pairs, one per release's name for the same setting: set the first
        the autopilot knows, before upload, so it accepts waypoints within `acceptance_m`
        (the smallest acceptance radius of the mission)."""
        return tuple((p.name, p.value(acceptance_m)) for p in self.acceptance_params)


PX4 = Adapter(
    autopilot="px4", home_is_item0=False, takeoff_before_mission=False,
    takeoff_frame=FRAME_GLOBAL_AMSL, acceptance_params=(), arm_mode=None, min_hold_s=0.1,
    mode_names={"RETURN_TO_LAUNCH": "RTL"},
)

ARDUPILOT = Adapter(
    autopilot="ardupilot", home_is_item0=True, takeoff_before_mission=True,
    takeoff_frame=FRAME_GLOBAL_RELATIVE,
    acceptance_params=(ScaledParam("WP_RADIUS_M", 1.0, 0.05, 10.0),
                       ScaledParam("WPNAV_RADIUS", 100.0, 5.0, 1000.0)),
    arm_mode=("GUIDED", ARDUCOPTER_GUIDED),
    fence_enable=(("FENCE_ENABLE", 1.0),),
    # MAVSDK 4.1 has no names for BRAKE, CIRCLE, SMART_RTL, ...: they come as UNKNOWN.
    mode_names={"OFFBOARD": "GUIDED", "MISSION": "AUTO", "RETURN_TO_LAUNCH": "RTL",
                "HOLD": "LOITER", "POSCTL": "POSHOLD", "ALTCTL": "ALT_HOLD",
                "STABILIZED": "STABILIZE", "FOLLOW_ME": "FOLLOW"},
)

ADAPTERS = {a.autopilot: a for a in (PX4, ARDUPILOT)}


def adapter_for(autopilot: str) -> Adapter:
    """`autopilot` is "px4" or "ardupilot" (MAVSDK's Autopilot enum names, any case);
    a generic MAVLink autopilot is flown the PX4 way."""
    return ARDUPILOT if autopilot.lower() == "ardupilot" else PX4


class ModeRefused(RuntimeError):
    """The autopilot did not accept a mode change."""


async def set_custom_mode(system, name: str, custom_mode: int) -> None:
    """Switch the autopilot to its own mode `custom_mode` (called `name` in messages)."""
    target = await system.get_system_id()
    fields = {"target_system": target, "target_component": MAV_COMP_ID_AUTOPILOT1,
              "command": MAV_CMD_DO_SET_MODE, "confirmation": 0,
              "param1": float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), "param2": float(custom_mode),
              "param3": 0.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}
    ack = await MavlinkDirectAsync(system).send_command(MavlinkMessage(
        message_name="COMMAND_LONG", target_system_id=target,
        target_component_id=MAV_COMP_ID_AUTOPILOT1, fields_json=json.dumps(fields)))
    result = json.loads(ack.fields_json or "{}").get("result")
    if result != MAV_RESULT_ACCEPTED:
        raise ModeRefused(f"switching to {name} failed: "
                          + ("no answer" if result is None else f"MAV_RESULT {result}"))
