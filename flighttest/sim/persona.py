"""How the embedded simulator speaks: its MAVLink persona, apart from how it flies.

The flight model (`flighttest.sim.vehicle`: dynamics, energy, wind, faults) is shared;
a persona says which autopilot the ground station sees — the HEARTBEAT's autopilot and
vehicle type, how custom_mode numbers map to its flight modes, whether telemetry
streams from boot or only once requested, whether mission item 0 is home, how integer
parameters go on the wire, the version it reports — and which autopilot class flies
the modes (`flighttest.sim.autopilot.Autopilot` for PX4, `flighttest.sim.arducopter.
ArduCopter`). `flighttest.sim.mavlink_link` consults it wherever PX4 and ArduPilot differ.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from pymavlink.dialects.v20 import common as mavlink

from . import arducopter
from .autopilot import Autopilot, Mode
from .config import SimConfig

PX4_CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
# What a real ArduCopter 4.7 SITL reports (AUTOPILOT_VERSION.capabilities 64495):
# parameters C-cast (integers sent as their float value), no bytewise encoding.
ARDUPILOT_CAPABILITIES = 64495


@dataclass(frozen=True)
class Persona:
    name: str                          # "px4" | "ardupilot" (SimConfig.autopilot)
    mav_autopilot: int                 # HEARTBEAT.autopilot
    mav_type: int                      # HEARTBEAT.type
    version: tuple[int, int, int]      # AUTOPILOT_VERSION.flight_sw_version major, minor, patch
    version_type: int                  # FIRMWARE_VERSION_TYPE_* (the low byte of flight_sw_version)
    capabilities: int                  # MAV_PROTOCOL_CAPABILITY_* bits
    streams_from_boot: bool            # PX4 streams at once; ArduCopter only once asked
    home_is_item0: bool                # ArduPilot keeps home as mission item 0
    params_bytewise: bool              # integer parameters as their bits (PX4) or their value (C cast)
    base_mode: int                     # HEARTBEAT.base_mode flags besides armed / auto
    make_autopilot: Callable[[SimConfig], Any]
    mode_for_command: Callable[[int, int], Any]   # (custom mode, sub mode) -> a mode or None
    mode_names: Callable[[], dict[int, str]]      # custom_mode -> the autopilot's own name

    def custom_mode_name(self, custom_mode: int) -> str:
        return self.mode_names().get(custom_mode, str(custom_mode))


_PX4_MODES = {(m.value[0], m.value[1]): m for m in Mode}


def _px4_mode(main: int, sub: int) -> Mode | None:
    mode = _PX4_MODES.get((main, sub))
    if mode is None and main == 4:
        mode = Mode.HOLD if sub == 0 else None   # AUTO without a sub mode: hold
    return mode


PX4 = Persona(
    name="px4", mav_autopilot=mavlink.MAV_AUTOPILOT_PX4, mav_type=mavlink.MAV_TYPE_QUADROTOR,
    version=(1, 15, 0), version_type=255, capabilities=PX4_CAPABILITIES, streams_from_boot=True,
    home_is_item0=False, params_bytewise=True,
    base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED,
    make_autopilot=Autopilot, mode_for_command=_px4_mode,
    mode_names=lambda: {m.custom_mode: m.name for m in Mode},
)

ARDUPILOT = Persona(
    name="ardupilot", mav_autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mav_type=mavlink.MAV_TYPE_QUADROTOR,
    version=(4, 7, 0), version_type=0, capabilities=ARDUPILOT_CAPABILITIES, streams_from_boot=False,
    home_is_item0=True, params_bytewise=False,
    # What ArduCopter SITL sends (89): custom mode, guided, stabilize, manual input.
    base_mode=(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
               | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
    make_autopilot=arducopter.ArduCopter,
    mode_for_command=lambda custom, _sub: arducopter.mode_from_custom(custom),
    mode_names=lambda: {m.value: m.name for m in arducopter.CopterMode},
)

PERSONAS = {p.name: p for p in (PX4, ARDUPILOT)}


def persona_for(config: SimConfig) -> Persona:
    return PERSONAS[config.autopilot]
