"""The ArduCopter persona's autopilot: ArduCopter's flight modes on the shared vehicle.

What it models, after the behaviour of ArduCopter (master of Feb 2026, V4.7.0-dev) seen
in its sources and in a real SITL:
- modes by their Copter numbers (STABILIZE 0 at boot, GUIDED 4, AUTO 3, RTL 6, LAND 9,
  BRAKE 17, ...), changed by MAV_CMD_DO_SET_MODE / SET_MODE; arming in a mode that can
  arm (not AUTO without AUTO_OPTIONS, not RTL, LAND or BRAKE), its refusals worded
  "PreArm: ..." / "Arm: ...";
- GUIDED takeoff (MAV_CMD_NAV_TAKEOFF, metres above home): the motors spool up over
  MOT_SPOOL_TIME, the throttle slews up over TKOFF_SLEW_TIME until the vehicle lifts,
  then a jerk-limited climb (WPNAV_SPEED_UP, WPNAV_ACCEL_Z, PSC_JERK_D);
- AUTO from mission item 1 (item 0 is home): NAV_TAKEOFF (in the air: the climb goes
  on), DO_CHANGE_SPEED, NAV_WAYPOINT legs as WPNAV plans them — one rest-to-rest S-curve
  per leg (speed WPNAV_SPEED or the mission's, WPNAV_ACCEL, WPNAV_ACCEL_Z, jerk
  WPNAV_JERK, each scaled onto the leg's direction); through a waypoint without a delay
  ("fast waypoint") the next leg starts while this one brakes, as soon as the middle of
  that overlap lies within WPNAV_RADIUS and is slow enough (corner cutting), and the
  waypoint counts as reached in the middle of the overlap; otherwise it is reached on
  arrival within WPNAV_RADIUS; the progress along the leg slows when the vehicle lags;
- RTL (also the mission's RTL item, flown inside AUTO): return altitude RTL_ALT_M (or
  higher: the current altitude plus RTL_CLIMB_MIN_M), capped by the RTL_CONE_SLOPE cone
  over home, climb then return (joined like a fast waypoint) at RTL_SPEED_MS
  (0: WPNAV_SPEED), loiter RTL_LOIT_TIME over home, then land (RTL_ALT_FINAL_M 0);
- LAND (and the mission's LAND item, after flying to its position): descent at
  LAND_SPD_HIGH_MS (0: WPNAV_SPEED_DN) above LAND_ALT_LOW_M, easing into LAND_SPD_MS
  below it; the land detector, then disarm ("Disarming motors"), DISARM_DELAY on the
  ground otherwise; EKF failsafe (a lost GPS) lands (FS_EKF_ACTION 1).
The position controller is the shared one (`px4_control.control`) with ArduCopter's
PSC_* gains. Not modelled: manual (RC) modes fly like a position hold, no spline
waypoints, terrain following, fences, rally points, GCS/battery failsafe actions (their
defaults are off), yaw-alignment waits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from functools import lru_cache
from pathlib import Path

from planner.vehicle.paramfile import read_params

from .camera import SimCamera
from .config import SimConfig
from .dynamics import Setpoint, State
from .energy import GRAVITY, discharge, hover_power
from .params import Param
from .px4_control import ControllerState, ControlGains, control
from .smoothing import Axis, AxisLimits, MoveProfile, plan_move, step_axis
from .vehicle import (
    CRASH_SPEED_MS, DO_CHANGE_SPEED, LANDED_IN_AIR, LANDED_LANDING, LANDED_ON_GROUND, LANDED_TAKEOFF,
    MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_FAILED,
    MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE, MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED,
    MISSION_STATE_PAUSED, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF,
    NAV_WAYPOINT, SEVERITY_CRITICAL, SEVERITY_WARNING, Event, MissionItem, SimVehicle,
)

Vec3 = tuple[float, float, float]
LAND_DETECT_S = 1.5        # on the ground this long: landed (LAND_DETECTOR_TRIGGER_SEC 1 s once the
                           # throttle has wound down to its lower limit, ~0.5 s; measured 1.5-1.8 s in SITL)
SPOOL_DOWN_S = 0.3         # landed -> "Disarming motors" (measured in SITL)
# ArduPilot judges its battery by voltage and mAh (BATT_LOW_VOLT 10.5 V on a 3S pack is
# nearly empty); reported as low / critical / emergency at these states of charge (a guess).
BATTERY_LEVELS = (0.15, 0.07, 0.05)
RTL_ALT_MIN_M = 2.0        # ArduCopter's floor for the return altitude
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF)
COMMAND_WORDS = {NAV_WAYPOINT: "WP", NAV_TAKEOFF: "Takeoff", NAV_LAND: "Land", NAV_RETURN_TO_LAUNCH: "RTL",
                 NAV_LOITER_TIME: "LoitTime", NAV_LOITER_UNLIM: "LoitUnlim", DO_CHANGE_SPEED: "ChangeSpeed"}


class CopterMode(Enum):
    """ArduCopter flight modes; the value is the HEARTBEAT custom_mode."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    POSHOLD = 16
    BRAKE = 17
    SMART_RTL = 21

    @property
    def custom_mode(self) -> int:
        return self.value


MODES_BY_NUMBER = {m.value: m for m in CopterMode}
# The names ArduCopter's own messages use ("Brake mode not armable").
DISPLAY_NAMES = {CopterMode.STABILIZE: "Stabilize", CopterMode.ACRO: "Acro", CopterMode.ALT_HOLD: "Altitude Hold",
                 CopterMode.AUTO: "Auto", CopterMode.GUIDED: "Guided", CopterMode.LOITER: "Loiter",
                 CopterMode.RTL: "RTL", CopterMode.CIRCLE: "Circle", CopterMode.LAND: "Land",
                 CopterMode.DRIFT: "Drift", CopterMode.SPORT: "Sport", CopterMode.POSHOLD: "Position Hold",
                 CopterMode.BRAKE: "Brake", CopterMode.SMART_RTL: "Smart RTL"}
# Modes a copter can arm in from the ground (AUTO only with AUTO_OPTIONS bit 0).
ARMABLE = (CopterMode.STABILIZE, CopterMode.ACRO, CopterMode.ALT_HOLD, CopterMode.GUIDED,
           CopterMode.LOITER, CopterMode.POSHOLD, CopterMode.DRIFT, CopterMode.SPORT)
NEEDS_POSITION = (CopterMode.AUTO, CopterMode.GUIDED, CopterMode.LOITER, CopterMode.RTL, CopterMode.CIRCLE,
                  CopterMode.POSHOLD, CopterMode.BRAKE, CopterMode.SMART_RTL)


def mode_from_custom(custom_mode: int) -> CopterMode | None:
    """The mode a DO_SET_MODE / SET_MODE custom_mode names (None: not a Copter mode)."""
    return MODES_BY_NUMBER.get(custom_mode)


# The versions whose tables the persona holds (flighttest.sim.config.FIRMWARES) and what
# AUTOPILOT_VERSION says for each: 4.6, the latest release, is the default.
ARDUCOPTER_DEFAULT_VERSION = "4.6"
ARDUCOPTER_VERSIONS = {"4.6": ((4, 6, 2), 255), "4.7-dev": ((4, 7, 0), 0)}
# 4.6's table: a real V4.6.2 SITL's own full list (1397 names), recorded with the
# ardupilot-4.6 references, as it boots with copter.parm (the harness's flighttest-copter.parm,
# which the dump was read with and embedded_boot_params lays over it, taken back out),
# made from that dump by flighttest/sim/data/ardupilot_dump_table.py.
SITL_TABLES = {"4.6": Path(__file__).parent / "data" / "arducopter-4.6-sitl.params"}


def default_params(profile, version: str = "") -> dict[str, Param]:
    """ArduCopter `version`'s parameters (default ARDUCOPTER_DEFAULT_VERSION), names and
    units as that firmware has them. 4.6: the full set of a real V4.6.2 SITL (SITL_TABLES;
    stream rates SR0_* 0: ArduCopter streams nothing until asked), its angle limit the
    profile's (ANGLE_MAX, centidegrees); the 4.7 names the model reads
    (RTL_ALT_M, PSC_NE_POS_P, ...) are answered as aliases of 4.6's (PARAM_ALIASES).
    4.7-dev: the compiled defaults the model reads, as a real SITL (master of Feb 2026)
    lists them after copter.parm: WPNAV_* still in cm (the WP_* rename came later), RTL_* /
    LAND_* / LOIT_* already in m (_M, _MS); stream rates (MAV1_* / SR0_*) 0: ArduCopter
    streams nothing until asked."""
    version = version or ARDUCOPTER_DEFAULT_VERSION
    if version in SITL_TABLES:
        params = dict(sitl_table(version))
        params["ANGLE_MAX"] = params["ANGLE_MAX"].with_value(round(profile.max_tilt_deg * 100.0))
        return params
    floats = {
        "WPNAV_SPEED": 1000.0, "WPNAV_ACCEL": 250.0, "WPNAV_ACCEL_C": 0.0, "WPNAV_ACCEL_Z": 100.0,
        "WPNAV_JERK": 1.0, "WPNAV_RADIUS": 100.0, "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0,
        "PSC_JERK_NE": 5.0, "PSC_JERK_D": 5.0,
        "PSC_NE_POS_P": 1.0, "PSC_NE_VEL_P": 2.0, "PSC_NE_VEL_I": 1.0, "PSC_NE_VEL_D": 0.25,
        "PSC_D_POS_P": 1.0, "PSC_D_VEL_P": 5.0, "PSC_D_ACC_I": 0.1,
        "ATC_ANGLE_MAX": profile.max_tilt_deg, "ATC_SLEW_YAW": 6000.0, "ATC_INPUT_TC": 0.15,
        "RTL_ALT_M": 15.0, "RTL_ALT_FINAL_M": 0.0, "RTL_CLIMB_MIN_M": 0.0, "RTL_SPEED_MS": 0.0,
        "RTL_CONE_SLOPE": 3.0,
        "LAND_SPD_MS": 0.5, "LAND_SPD_HIGH_MS": 0.0, "LAND_ALT_LOW_M": 10.0,
        "LOIT_SPEED_MS": 12.5, "MOT_SPOOL_TIME": 0.5, "MOT_THST_HOVER": 0.39, "TKOFF_SLEW_TIME": 2.0,
        "PILOT_TKOFF_ALT": 0.0, "BATT_LOW_VOLT": 10.5, "BATT_CRT_VOLT": 0.0, "BATT_CAPACITY": 3300.0,
        "FS_EKF_THRESH": 0.8, "SIM_BATT_VOLTAGE": 12.6, "SIM_BATT_CAP_AH": 0.0,
    }
    ints = {
        "RTL_LOIT_TIME": 5000, "DISARM_DELAY": 10, "AUTO_OPTIONS": 0, "WP_YAW_BEHAVIOR": 2,
        "FS_EKF_ACTION": 1, "FS_GCS_ENABLE": 0, "FS_THR_ENABLE": 1, "BATT_FS_LOW_ACT": 0,
        "BATT_FS_CRT_ACT": 0, "FRAME_CLASS": 1, "FRAME_TYPE": 0, "ARMING_SKIPCHK": 0,
        "SYSID_THISMAV": 1,
        "FENCE_ENABLE": 0, "FENCE_ACTION": 1, "FENCE_TYPE": 7,
    }
    for stream in STREAM_GROUPS:
        for prefix in ("MAV1_", "SR0_"):
            ints[prefix + stream] = 0
    params = {name: Param(value) for name, value in floats.items()}
    params.update({name: Param(float(value), is_int=True) for name, value in ints.items()})
    # copter.parm over the compiled defaults, as `arducopter --defaults copter.parm` boots
    # (flighttest/sim/data/ardupilot_param_table.py made the file from that firmware's source).
    for name, param in copter_parm().items():
        params[name] = params[name].with_value(param.value) if name in params else param
    return dict(sorted(params.items()))


COPTER_PARM_FILE = Path(__file__).parent / "data" / "arducopter-4.7-dev-copter.params"

# The range of each integer MAV_PARAM_TYPE ArduPilot declares parameters with (AP_Int8,
# AP_Int16, AP_Int32).
INT_RANGES = {2: (-128, 127), 4: (-32768, 32767), 6: (-2**31, 2**31 - 1)}


def ap_param_value(value: float, mav_type: int) -> float:
    """The value an integer parameter keeps when set to `value`, as ArduPilot's
    AP_Param::set_float stores it (libraries/AP_Param/AP_Param.cpp): 0.01 added away from
    zero, clamped to the type's range, truncated toward zero. PARAM_SET's param_type is not
    looked at (GCS_Param.cpp handle_param_set sets by the parameter's own type), so a
    REAL32 or INT32 PARAM_SET of an INT8 parameter is taken, cast, and echoed as INT8."""
    lo, hi = INT_RANGES.get(mav_type, INT_RANGES[6])
    nudged = value + (0.01 if value >= 0 else -0.01)
    return float(math.trunc(min(max(nudged, lo), hi)))


@lru_cache(maxsize=None)
def sitl_table(version: str) -> tuple[tuple[str, Param], ...]:
    return tuple(read_params(SITL_TABLES[version]).items())


@lru_cache(maxsize=None)
def copter_parm() -> dict[str, Param]:
    return read_params(COPTER_PARM_FILE)


# A later name -> (the name this firmware has, its value per unit of the later one).
PARAM_ALIASES = {"WP_RADIUS_M": ("WPNAV_RADIUS", 100.0), "WP_SPEED_MS": ("WPNAV_SPEED", 100.0),
                 "WP_ACC_MSS": ("WPNAV_ACCEL", 100.0), "WP_SPD_UP_MS": ("WPNAV_SPEED_UP", 100.0),
                 "WP_SPD_DN_MS": ("WPNAV_SPEED_DN", 100.0)}
# On 4.6, the 4.7 names the model reads, as 4.6 has them (its own dump and the source of
# both, ArduPilot 1a132e4b / 2d99a5ea): cm and cm/s where 4.7 has m and m/s, centidegrees,
# the position controller's PSC_POSXY/VELXY/POSZ/VELZ/ACCZ gains (the vertical
# acceleration's I gain 10 x: POSCONTROL_ACC_Z_I 1.0 against POSCONTROL_D_ACC_I 0.1,
# AC_PosControl.cpp), the stream rates of the first port SR0_* (4.7: MAV1_*).
ALIASES_4_6 = {
    "RTL_ALT_M": ("RTL_ALT", 100.0), "RTL_ALT_FINAL_M": ("RTL_ALT_FINAL", 100.0),
    "RTL_CLIMB_MIN_M": ("RTL_CLIMB_MIN", 100.0), "RTL_SPEED_MS": ("RTL_SPEED", 100.0),
    "LAND_SPD_MS": ("LAND_SPEED", 100.0), "LAND_SPD_HIGH_MS": ("LAND_SPEED_HIGH", 100.0),
    "LAND_ALT_LOW_M": ("LAND_ALT_LOW", 100.0), "LOIT_SPEED_MS": ("LOIT_SPEED", 100.0),
    "ATC_ANGLE_MAX": ("ANGLE_MAX", 100.0),
    "PSC_NE_POS_P": ("PSC_POSXY_P", 1.0), "PSC_NE_VEL_P": ("PSC_VELXY_P", 1.0),
    "PSC_NE_VEL_I": ("PSC_VELXY_I", 1.0), "PSC_NE_VEL_D": ("PSC_VELXY_D", 1.0),
    "PSC_D_POS_P": ("PSC_POSZ_P", 1.0), "PSC_D_VEL_P": ("PSC_VELZ_P", 1.0), "PSC_D_ACC_I": ("PSC_ACCZ_I", 10.0),
    "PSC_JERK_NE": ("PSC_JERK_XY", 1.0), "PSC_JERK_D": ("PSC_JERK_Z", 1.0),
}

# ArduPilot's stream groups (SRx_* / MAVn_* parameters, REQUEST_DATA_STREAM ids) and the
# messages of ours each one carries.
STREAM_GROUPS = {
    "RAW_SENS": (1, ()),
    "EXT_STAT": (2, ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT")),
    "RC_CHAN": (3, ()),
    "RAW_CTRL": (4, ()),
    "POSITION": (6, ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")),
    "EXTRA1": (10, ("ATTITUDE",)),
    "EXTRA2": (11, ("VFR_HUD",)),
    "EXTRA3": (12, ("BATTERY_STATUS", "SYSTEM_TIME", "WIND_COV", "NAMED_VALUE_FLOAT")),
    "PARAMS": (0, ()),
    "ADSB": (0, ()),
}
ALIASES_4_6.update({f"MAV1_{group}": (f"SR0_{group}", 1.0) for group in STREAM_GROUPS})
VERSION_ALIASES = {"4.6": {**PARAM_ALIASES, **ALIASES_4_6}, "4.7-dev": PARAM_ALIASES}


@dataclass(frozen=True)
class WpLeg:
    """One straight leg as WPNAV plans it: a rest-to-rest S-curve from origin to
    destination, and how far along its clock is."""

    origin: Vec3
    destination: Vec3
    unit: Vec3
    profile: MoveProfile
    max_speed: float          # the speed limit along the leg
    accel_z: float            # the vertical acceleration limit along the leg
    elapsed: float = 0.0

    @property
    def remaining(self) -> float:
        return max(self.profile.duration - self.elapsed, 0.0)

    @property
    def finished(self) -> bool:
        return self.elapsed >= self.profile.duration

    def offset(self, t: float, *, from_destination: bool = False) -> tuple[Vec3, Vec3, Vec3]:
        """Position (from the origin, or from the destination), velocity and
        acceleration of the leg's target at time t of its clock."""
        s, v, a = self.profile.at(t)
        if from_destination:
            s -= self.profile.length
        u = self.unit
        return (u[0] * s, u[1] * s, u[2] * s), (u[0] * v, u[1] * v, u[2] * v), (u[0] * a, u[1] * a, u[2] * a)


def _add(a: Vec3, b: Vec3) -> Vec3:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _norm(v: Vec3) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def plan_leg(origin: Vec3, destination: Vec3, *, speed_xy: float, speed_up: float, speed_down: float,
             accel_xy: float, accel_z: float, jerk: float, snap: float = math.inf) -> WpLeg:
    """The leg's S-curve: the horizontal and vertical limits scaled onto its direction
    (the leg is flown as one straight line)."""
    delta = (destination[0] - origin[0], destination[1] - origin[1], destination[2] - origin[2])
    length = _norm(delta)
    if length < 1e-6:
        return WpLeg(origin, destination, (0.0, 0.0, 0.0), plan_move(0.0, 0.0, 0.0, 0.0), 0.0, accel_z)
    unit = (delta[0] / length, delta[1] / length, delta[2] / length)
    horizontal, vertical = math.hypot(unit[0], unit[1]), abs(unit[2])
    speed_z = speed_up if unit[2] > 0 else speed_down
    speed = min(speed_xy / horizontal if horizontal > 1e-6 else math.inf,
                speed_z / vertical if vertical > 1e-6 else math.inf)
    accel = min(accel_xy / horizontal if horizontal > 1e-6 else math.inf,
                accel_z / vertical if vertical > 1e-6 else math.inf)
    return WpLeg(origin, destination, unit, plan_move(length, speed, accel, jerk, snap), speed, accel_z)


@dataclass(frozen=True)
class WpNav:
    """The waypoint navigator's legs: the one being flown, the one before it (its tail
    still in the target while a corner is cut) and the next one (fast waypoints)."""

    this: WpLeg
    prev: WpLeg | None = None
    next: WpLeg | None = None
    fast: bool = False             # fly on through this leg's destination into `next`
    reached: bool = False
    track_scale: float = 1.0       # how fast the legs' clocks run (the vehicle lags: slower)
    target: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    acceleration: Vec3 = (0.0, 0.0, 0.0)


def advance(nav: WpNav, dt: float, *, radius: float, accel_corner: float, position: Vec3,
            vehicle_velocity: Vec3, pos_p: float, time_constant: float) -> WpNav:
    """One step of the navigator: the legs' clocks advance (slowed while the vehicle lags
    behind the target), the target is the sum of the legs' motions, and the next leg
    starts once this one brakes and the middle of the overlap is within `radius`."""
    speed = _norm(nav.velocity)
    scale = 1.0
    if speed > 1e-6:
        direction = tuple(c / speed for c in nav.velocity)
        error = sum((t - p) * d for t, p, d in zip(nav.target, position, direction))
        along = sum(v * d for v, d in zip(vehicle_velocity, direction))
        scale = min(max(0.05 + (along - pos_p * error) / speed, 0.0), 1.0)
    track_scale = nav.track_scale + (scale - nav.track_scale) * min(dt / time_constant, 1.0)
    step = track_scale * dt

    target, vel, acc = nav.this.origin, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    prev = nav.prev
    if prev is not None and not prev.finished:
        prev = replace(prev, elapsed=prev.elapsed + step)
        p, v, a = prev.offset(prev.elapsed, from_destination=True)
        target, vel, acc = _add(target, p), _add(vel, v), _add(acc, a)
    this = replace(nav.this, elapsed=nav.this.elapsed + step)
    p, v, a = this.offset(this.elapsed)
    target, vel, acc = _add(target, p), _add(vel, v), _add(acc, a)
    finished = this.finished
    following = nav.next
    if nav.fast and following is not None:
        if following.elapsed == 0.0:
            tau = this.remaining
            if this.elapsed >= this.profile.time_decel_start and tau <= following.profile.time_accel_end:
                p1, v1, a1 = this.offset(this.elapsed + tau / 2.0, from_destination=True)
                p2, v2, a2 = following.offset(tau / 2.0)
                mid_p, mid_v, mid_a = _add(p1, p2), _add(v1, v2), _add(a1, a2)
                if (_norm(mid_p) < radius and _norm(mid_v) < min(this.max_speed, following.max_speed)
                        and math.hypot(mid_a[0], mid_a[1]) < accel_corner
                        and abs(mid_a[2]) < min(this.accel_z, following.accel_z)):
                    following = replace(following, elapsed=step)
        else:
            following = replace(following, elapsed=following.elapsed + step)
        if following.elapsed > 0.0:
            p, v, a = following.offset(following.elapsed)
            target, vel, acc = _add(target, p), _add(vel, v), _add(acc, a)
            if following.elapsed >= this.remaining:
                finished = True    # half-way through the turn: this waypoint is done
    reached = nav.reached
    if not reached and finished:
        gap = _norm(tuple(a - b for a, b in zip(position, this.destination)))
        reached = nav.fast or gap <= radius
    return replace(nav, this=this, prev=prev, next=following, reached=reached, track_scale=track_scale,
                   target=target, velocity=vel, acceleration=acc)


def return_altitude(current_up: float, home_up: float, distance: float, *, rtl_alt: float,
                    climb_min: float, cone_slope: float) -> float:
    """ArduCopter's return altitude (local up): RTL_ALT_M above home, or the current
    height plus RTL_CLIMB_MIN_M if higher; near home only what the cone of slope
    RTL_CONE_SLOPE allows (never below the minimum); never lower than the vehicle is."""
    height = current_up - home_up
    minimum = max(RTL_ALT_MIN_M, height + max(climb_min, 0.0))
    wanted = max(rtl_alt, minimum)
    if cone_slope >= 0.5:
        wanted = min(wanted, max(distance * cone_slope, minimum))
    return home_up + max(wanted, height)


class ArduCopter(SimVehicle):
    """ArduCopter on the shared vehicle. Mutable: it is the simulation's state machine."""

    def __init__(self, config: SimConfig):
        super().__init__(config)
        self.mode = CopterMode.STABILIZE
        self.wp_speed: float | None = None     # DO_CHANGE_SPEED (m/s), None: WPNAV_SPEED
        self._ctrl = ControllerState()
        self._lean_accel = (0.0, 0.0)          # the horizontal acceleration the lean gives
        self._nav: WpNav | None = None         # the waypoint navigator (AUTO, GUIDED, RTL legs)
        self._hold_point: Vec3 | None = None
        self._climb: tuple[WpLeg, float] | None = None   # takeoff climb, its start time
        self._takeoff_up = 0.0
        self._armed_at: float | None = None
        self._throttle = 0.0                   # takeoff: the throttle slewing up before liftoff
        self._taking_off = False
        self._lifted = False
        self._land_point: Vec3 | None = None   # LAND / RTL land / mission land: descend here
        self._descent = Axis(0.0)              # the shaped descent rate (vertical axis)
        self._rtl_phase = ""
        self._rtl_wait_from = 0.0
        self._item_started = -1                # mission item whose start was announced
        self._loiter_until: float | None = None
        self._ground_since: float | None = None
        self._landed_at: float | None = None
        self._last_fall_speed = 0.0
        self._yaw_goal: float | None = None
        self.camera = SimCamera()
        self._apply_faults()

    # ------------------------------------------------------------ persona hooks
    def default_parameters(self) -> dict[str, Param]:
        return default_params(self.profile, self.firmware_name)

    @property
    def firmware_name(self) -> str:
        return self.config.firmware or ARDUCOPTER_DEFAULT_VERSION

    @property
    def firmware_version(self) -> tuple[tuple[int, int, int], int]:
        """AUTOPILOT_VERSION's (major, minor, patch) and FIRMWARE_VERSION_TYPE."""
        return ARDUCOPTER_VERSIONS[self.firmware_name]

    def drain_battery(self, dt: float):
        """The battery ArduPilot SITL reports: its motors draw power in proportion to
        their thrust (SIM_Motor: power_factor x thrust, the factor set so that hover takes
        the frame's reference power, here the profile's hover power), as current at the
        pack's voltage; the remaining percentage counts charge, 1 - consumed mAh /
        BATT_CAPACITY (AP_BattMonitor). The voltage is the energy model's pack's."""
        battery = discharge(self.profile, self.battery, self.power_w, dt)
        capacity_mah = self.param("BATT_CAPACITY")
        if capacity_mah <= 0:
            return battery
        weight_n = self.profile.mass_kg * GRAVITY
        power_w = hover_power(self.profile) * max(self.state.thrust_n, 0.0) / weight_n if self.armed else 0.0
        # SITL's pack of unlimited capacity (SIM_BATT_CAP_AH 0) holds SIM_BATT_VOLTAGE (the
        # references' voltage: 12.60 V all flight); else the energy model's pack voltage.
        volts = self.param("SIM_BATT_VOLTAGE") if self.param("SIM_BATT_CAP_AH") <= 0 else battery.voltage_v
        current_a = power_w / max(volts, 0.1)
        used = (1.0 - self.battery.state_of_charge) * capacity_mah   # a battery_low fault moves it too
        used += current_a * dt / 3.6
        return battery.with_state_of_charge(max(0.0, 1.0 - used / capacity_mah))

    def critical_state_of_charge(self) -> float:
        return BATTERY_LEVELS[1]

    def battery_levels(self) -> tuple[float, float, float]:
        return BATTERY_LEVELS

    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def in_mission_mode(self) -> bool:
        return self.mode is CopterMode.AUTO

    # ------------------------------------------------------------ parameters
    @property
    def aliases(self) -> dict[str, tuple[str, float]]:
        """This version's later names -> (its own name, value per unit of the later one)."""
        return VERSION_ALIASES[self.firmware_name]

    def param(self, name: str) -> float:
        """A parameter by this firmware's name or by a later one the model reads (4.7's)."""
        if name not in self.params and name in self.aliases:
            real, per_unit = self.aliases[name]
            return self.params[real].value / per_unit
        return self.params[name].value

    def set_param(self, name: str, value: float) -> str | None:
        """Set a parameter (or a later release's name for one); returns the name set. An
        integer one takes the value as ArduPilot stores it (ap_param_value)."""
        if name not in self.params and name in self.aliases:
            name, per_unit = self.aliases[name]
            value *= per_unit
        if name in self.params and self.params[name].is_int:
            value = ap_param_value(value, self.params[name].mav_type)
        return super().set_param(name, value)

    def get_param(self, name: str) -> float | None:
        if name not in self.params and name in self.aliases:
            return self.param(name)
        return super().get_param(name)

    @property
    def wp_radius(self) -> float:
        return max(self.param("WPNAV_RADIUS"), 5.0) / 100.0

    def _speed_xy(self) -> float:
        return self.wp_speed if self.wp_speed else self.param("WPNAV_SPEED") / 100.0

    def _leg(self, origin: Vec3, destination: Vec3, speed_xy: float | None = None) -> WpLeg:
        p = self.param
        jerk = p("WPNAV_JERK")
        # WPNAV's snap: the jerk over the attitude input time constant (as a quarter
        # sine), halved for margin: each jerk edge takes 2 * ATC_INPUT_TC.
        snap = 0.5 * jerk * math.pi / (2.0 * max(p("ATC_INPUT_TC"), 0.1))
        return plan_leg(origin, destination, speed_xy=speed_xy or self._speed_xy(),
                        speed_up=p("WPNAV_SPEED_UP") / 100.0, speed_down=p("WPNAV_SPEED_DN") / 100.0,
                        accel_xy=p("WPNAV_ACCEL") / 100.0, accel_z=p("WPNAV_ACCEL_Z") / 100.0,
                        jerk=jerk, snap=snap)

    # ------------------------------------------------------------ commands
    def arming_problem(self) -> str | None:
        """Why ArduCopter would refuse to arm now, worded as a real 4.7 SITL says it at
        the arming command ("Arm: ..."; its periodic pre-arm report says "PreArm: ...")."""
        if not self.gps_ok and self.mode in NEEDS_POSITION:
            return "Arm: GPS 1: Bad fix"
        if self.battery.state_of_charge <= self.critical_state_of_charge():
            return "Arm: Battery 1 low voltage failsafe"
        if self.wrecked:
            return "Arm: Motors: Check motor outputs"      # (wording not seen in SITL)
        if self.mode is CopterMode.AUTO and len(self.mission) <= 1:
            return "Arm: Mode requires mission"
        if (self.mode is CopterMode.AUTO and not (int(self.param("AUTO_OPTIONS")) & 1)) or \
                (self.mode not in ARMABLE and self.mode is not CopterMode.AUTO):
            return f"Arm: {DISPLAY_NAMES[self.mode]} mode not armable"
        return None

    ARM_REFUSED = MAV_RESULT_FAILED
    ARMED_TEXT = "Arming motors"
    DISARM_REFUSED_TEXT = "Arm: Disarm denied: flying"

    def _on_armed(self) -> None:
        self._throttle, self._taking_off, self._lifted = 0.0, False, False
        self._landed_at = self.time_s   # DISARM_DELAY runs while it sits armed on the ground
        self._ctrl = ControllerState()

    def _disarm_by_command(self) -> None:
        self._disarm()

    def command_takeoff(self, altitude_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF in GUIDED: climb to `altitude_m` above home."""
        if self.mode is not CopterMode.GUIDED or not self.armed or self.in_air:
            return MAV_RESULT_FAILED
        height = altitude_m if math.isfinite(altitude_m) and altitude_m > 0 else self.param("PILOT_TKOFF_ALT")
        if height <= 0.0:
            return MAV_RESULT_FAILED
        self._start_takeoff(self.home[2] + height)
        return MAV_RESULT_ACCEPTED

    def command_set_mode(self, mode: CopterMode | None) -> int:
        if mode is None:
            return MAV_RESULT_DENIED
        if mode in NEEDS_POSITION and not self.gps_ok:
            self.say(f"Mode change to {mode.name} failed: requires position", SEVERITY_WARNING)
            return MAV_RESULT_FAILED
        if mode is CopterMode.AUTO and len(self.mission) <= 1 and self.in_air:
            self.say("Mode change to AUTO failed: mission empty", SEVERITY_WARNING)
            return MAV_RESULT_FAILED
        self.set_mode(mode)
        if mode is CopterMode.AUTO and self.mission_seq < len(self.mission) and self.mission_seq >= 1:
            self._announce(self.mission[self.mission_seq])   # "Mission: 1 Takeoff" at once
        return MAV_RESULT_ACCEPTED

    RETURN_MODE, LAND_MODE, HOLD_MODE = CopterMode.RTL, CopterMode.LAND, CopterMode.LOITER

    def command_mission_start(self, first: int) -> int:
        if len(self.mission) <= 1:
            return MAV_RESULT_FAILED
        result = self.command_set_mode(CopterMode.AUTO)
        if result == MAV_RESULT_ACCEPTED and 1 <= first < len(self.mission):
            self._go_to_item(first)
        return result

    def command_change_speed(self, speed_ms: float) -> int:
        if speed_ms > 0.0:
            self.wp_speed = speed_ms
        elif speed_ms == -1.0:
            self.wp_speed = None
        return MAV_RESULT_ACCEPTED

    def command_set_home(self, use_current: bool, lat: float, lon: float, amsl: float) -> int:
        self.home = self.position if use_current else self.frame.to_local(lat, lon, amsl)
        return MAV_RESULT_ACCEPTED

    def command_reposition(self, lat: float, lon: float, amsl: float) -> int:
        """MAV_CMD_DO_REPOSITION: ArduCopter switches to GUIDED and flies there."""
        if not (self.armed and self.in_air and self.gps_ok):
            return MAV_RESULT_FAILED
        east, north, up = self.position
        if math.isfinite(lat) and math.isfinite(lon):
            east, north, _ = self.frame.to_local(lat, lon, self.frame.amsl0_m)
        if math.isfinite(amsl):
            up = amsl - self.frame.amsl0_m
        if self.refuses_outside_fence(east, north):
            return MAV_RESULT_DENIED
        start = self._climb_target() or self._nav_start()
        self.set_mode(CopterMode.GUIDED)
        self._taking_off, self._climb = False, None      # a new target ends a takeoff under way
        self._nav = WpNav(self._leg(start, (east, north, max(up, 1.0))), target=start)
        return MAV_RESULT_ACCEPTED

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        """Item 0 is home, as ArduPilot stores it; flying starts from item 1."""
        self.mission = items
        self.mission_seq = 1 if len(items) > 1 else 0
        self.mission_state = MISSION_STATE_NOT_STARTED if len(items) > 1 else MISSION_STATE_NO_MISSION
        self._item_started = -1
        self.say("Flight plan received")

    def set_mission_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.mission):
            return False
        self._go_to_item(max(seq, 1))
        return True

    def fence_enabled(self) -> bool:
        return self.param("FENCE_ENABLE") >= 1 and int(self.param("FENCE_TYPE")) & 4 != 0   # 4: polygon

    def _fence_breached(self) -> None:
        """FENCE_ACTION: 0 report only, 1 and 3 RTL, 2 and 5 land, 4 brake (held here)."""
        action = int(self.param("FENCE_ACTION"))
        self.say("Fence Breached", SEVERITY_CRITICAL)
        if action in (1, 3):
            self.set_mode(CopterMode.RTL)
        elif action in (2, 5):
            self.set_mode(CopterMode.LAND)
        elif action == 4:
            self.set_mode(CopterMode.BRAKE)

    def set_mode(self, mode: CopterMode, reason: str = "") -> None:
        if mode is self.mode and not reason:
            return
        leaving_auto = self.mode is CopterMode.AUTO
        self.mode = mode
        self._hold_point = None
        self._rtl_phase = ""
        self._land_point = None
        self._loiter_until = None
        if mode is not CopterMode.GUIDED or not self._taking_off:
            self._nav = None
        if mode is CopterMode.AUTO:
            self._item_started = -1
            if self.mission_state in (MISSION_STATE_NOT_STARTED, MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE):
                self.mission_state = MISSION_STATE_ACTIVE
        elif leaving_auto and self.mission_state == MISSION_STATE_ACTIVE:
            self.mission_state = MISSION_STATE_PAUSED
        if reason:
            self.say(reason, SEVERITY_WARNING)

    # ------------------------------------------------------------ failsafes
    def _failsafes(self) -> None:
        if not (self.armed and self.in_air):
            return
        if not self.gps_ok and self.mode is not CopterMode.LAND and int(self.param("FS_EKF_ACTION")) != 0:
            self.say("EKF Failsafe: changed to LAND Mode", SEVERITY_CRITICAL)
            self.set_mode(CopterMode.LAND)

    # ------------------------------------------------------------ guidance
    def _navigate(self) -> Setpoint:
        if not self.armed:
            self._nav = None
            return Setpoint(idle=True)
        if self.motor_failed:
            return Setpoint(controlled=False, thrust_fraction=0.7 / self.profile.max_thrust_to_weight)
        if self.mode not in (CopterMode.GUIDED, CopterMode.AUTO):
            self._climb, self._taking_off = None, False     # another mode ends a takeoff
        if self.mode is CopterMode.GUIDED and self._taking_off:
            return self._takeoff()
        if not self.in_air and not self._taking_off:
            if self.mode is CopterMode.AUTO and int(self.param("AUTO_OPTIONS")) & 1 \
                    and self._current_command() == NAV_TAKEOFF:
                return self._mission()        # AUTO may take off from the ground with AUTO_OPTIONS
            return Setpoint(idle=True)
        if self.mode is CopterMode.AUTO:
            return self._mission()
        if self.mode is CopterMode.RTL:
            return self._rtl()
        if self.mode is CopterMode.LAND:
            return self._land(self._land_point or self.position)
        if self.mode is CopterMode.GUIDED and self._nav is not None:
            return self._fly_nav()
        return self._hold()

    def _gains(self) -> ControlGains:
        p = self.param
        return ControlGains(
            pos_p_xy=p("PSC_NE_POS_P"), pos_p_z=p("PSC_D_POS_P"), vel_p_xy=p("PSC_NE_VEL_P"),
            vel_i_xy=p("PSC_NE_VEL_I"), vel_d_xy=p("PSC_NE_VEL_D"), vel_p_z=p("PSC_D_VEL_P"),
            vel_i_z=p("PSC_D_VEL_P") * p("PSC_D_ACC_I"), vel_d_z=0.0,
            vel_max_xy=max(p("WPNAV_SPEED") / 100.0, self._speed_xy(), p("LOIT_SPEED_MS")),
            vel_max_up=p("WPNAV_SPEED_UP") / 100.0, vel_max_down=p("WPNAV_SPEED_DN") / 100.0)

    def _control(self, pos_sp: Vec3 | None, vel_ff: Vec3, acc_ff: Vec3, *, yaw: float | None = None,
                 hold_z: bool = True) -> Setpoint:
        s = self.state
        here, velocity = self.estimated_position, (s.v_east, s.v_north, s.v_up)
        if pos_sp is not None and not hold_z:
            pos_sp = (pos_sp[0], pos_sp[1], here[2])
        accel, self._ctrl = control(self._ctrl, self._gains(), position=here, velocity=velocity,
                                    pos_sp=pos_sp, vel_ff=vel_ff, acc_ff=acc_ff, dt=self._dt,
                                    hold_xy=self.gps_ok)
        if not self.gps_ok:
            accel = (0.0, 0.0, accel[2])
        # The attitude controller shapes its lean-angle input with ATC_INPUT_TC: the
        # horizontal acceleration follows the demand that much later.
        tc = max(self.param("ATC_INPUT_TC"), 1e-3)
        k = min(self._dt / tc, 1.0)
        lagged = self._lean_accel
        lagged = (lagged[0] + (accel[0] - lagged[0]) * k, lagged[1] + (accel[1] - lagged[1]) * k)
        self._lean_accel = lagged
        accel = (lagged[0], lagged[1], accel[2])
        if yaw is not None:
            self._yaw_goal = yaw
        return Setpoint(accel=accel, yaw=self._yaw_goal, max_tilt_rad=math.radians(self.param("ATC_ANGLE_MAX")))

    def _hold(self) -> Setpoint:
        if self._hold_point is None:
            self._hold_point = self.position
        return self._control(self._hold_point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def _nav_start(self) -> Vec3:
        """Where a new leg starts: the current target (a moving one keeps moving) or here."""
        if self._nav is not None:
            return self._nav.target
        return self._hold_point or self.position

    def _fly_nav(self, *, yaw_to_destination: bool = True) -> Setpoint:
        nav = self._nav
        s = self.state
        self._nav = nav = advance(
            nav, self._dt, radius=self.wp_radius, accel_corner=self._corner_accel(),
            position=self.estimated_position, vehicle_velocity=(s.v_east, s.v_north, s.v_up),
            pos_p=self.param("PSC_NE_POS_P"),
            time_constant=max(self.param("WPNAV_ACCEL") / 100.0 / max(self.param("WPNAV_JERK"), 0.1), 0.1))
        yaw = None
        dest = nav.this.destination
        if yaw_to_destination and math.hypot(dest[0] - s.east, dest[1] - s.north) > 2.0 \
                and int(self.param("WP_YAW_BEHAVIOR")) != 0:
            yaw = math.atan2(dest[0] - s.east, dest[1] - s.north)
        return self._control(nav.target, nav.velocity, nav.acceleration, yaw=yaw)

    def _corner_accel(self) -> float:
        c = self.param("WPNAV_ACCEL_C")
        return c / 100.0 if c > 0 else 2.0 * self.param("WPNAV_ACCEL") / 100.0

    # ------------------------------------------------------------ takeoff
    def _start_takeoff(self, up: float) -> None:
        self._taking_off = True
        self._climb = None
        self._takeoff_up = up
        self._nav = None

    def _takeoff(self) -> Setpoint:
        """Spool up, slew the throttle until the vehicle lifts, then the shaped climb."""
        s = self.state
        if not self._lifted:
            spooled = (self._armed_at or 0.0) + self.param("MOT_SPOOL_TIME")
            if self.time_s < spooled:
                return Setpoint(idle=True)
            self._throttle = min(1.0, self._throttle + self._dt / max(self.param("TKOFF_SLEW_TIME"), 0.1))
            thrust = self._throttle_thrust(self._throttle)
            lifting = s.v_up >= 0.1 * self.param("WPNAV_SPEED_UP") / 100.0 or self.height_above_ground > 0.05
            if not lifting and self._throttle < 0.9:
                accel_up = thrust / self.profile.mass_kg - 9.80665
                return Setpoint(accel=(0.0, 0.0, accel_up), max_tilt_rad=0.0)
            self._lifted = True
            self.landed_state = LANDED_TAKEOFF
            self._climb = None
        if self._climb is None or abs(self._climb[0].destination[2] - self._takeoff_up) > 0.01:
            start = (s.east, s.north, s.up)
            p = self.param
            leg = plan_leg(start, (s.east, s.north, self._takeoff_up), speed_xy=1.0,
                           speed_up=p("WPNAV_SPEED_UP") / 100.0, speed_down=p("WPNAV_SPEED_DN") / 100.0,
                           accel_xy=1.0, accel_z=p("WPNAV_ACCEL_Z") / 100.0, jerk=p("PSC_JERK_D"))
            self._climb = (leg, self.time_s)
        leg, started = self._climb
        t = self.time_s - started
        p, v, a = leg.offset(t)
        target = _add(leg.origin, p)
        if t >= leg.profile.duration:
            self._taking_off, self._climb = False, None
            self._hold_point = leg.destination
            self._nav = None
            self.landed_state = LANDED_IN_AIR
            self._takeoff_complete()
        return self._control(target, v, a)

    def _climb_target(self) -> Vec3 | None:
        """Where the takeoff climb's target is now (None: no climb under way)."""
        if self._climb is None:
            return None
        leg, started = self._climb
        return _add(leg.origin, leg.offset(self.time_s - started)[0])

    def _throttle_thrust(self, throttle: float) -> float:
        """Thrust (N) at a throttle (0..1) on MOT_THST_EXPO 0.65, hover at MOT_THST_HOVER."""
        expo = 0.65
        curve = lambda x: (1.0 - expo) * x + expo * x * x
        weight = self.profile.mass_kg * 9.80665
        return weight * curve(throttle) / curve(self.param("MOT_THST_HOVER"))

    def _takeoff_complete(self) -> None:
        if self.mode is CopterMode.AUTO and self.mission_seq < len(self.mission) \
                and self.mission[self.mission_seq].command == NAV_TAKEOFF:
            self._item_reached(self.mission[self.mission_seq])

    # ------------------------------------------------------------ mission
    def _go_to_item(self, seq: int) -> None:
        self.mission_seq = seq
        self._item_started = -1
        self._loiter_until = None
        self._land_point = None
        self._rtl_phase = ""
        if self.mission_state == MISSION_STATE_COMPLETE:
            self.mission_state = MISSION_STATE_NOT_STARTED

    def _announce(self, item: MissionItem) -> None:
        if self._item_started != item.seq:
            self._item_started = item.seq
            word = COMMAND_WORDS.get(item.command, str(item.command))
            self.say(f"Mission: {item.seq} {word}")

    def _item_reached(self, item: MissionItem) -> None:
        """MISSION_ITEM_REACHED for every command done; the text for waypoints only."""
        self.events.append(Event("position"))
        self.events.append(Event("reached", seq=item.seq))
        if item.command == NAV_WAYPOINT:
            self.say(f"Reached command #{item.seq}")
        self.mission_seq = item.seq + 1

    def _next_nav_item(self, after: int) -> MissionItem | None:
        for item in self.mission[after + 1:]:
            if item.command in NAV_COMMANDS:
                return item
        return None

    def _mission(self) -> Setpoint:
        if self.mission_state == MISSION_STATE_COMPLETE or len(self.mission) <= 1:
            return self._hold()
        self.mission_state = MISSION_STATE_ACTIVE
        self.mission_seq = max(self.mission_seq, 1)
        while self.mission_seq < len(self.mission):
            item = self.mission[self.mission_seq]
            self._announce(item)
            if item.command == DO_CHANGE_SPEED:
                self.command_change_speed(item.param2 if item.param2 > 0 else -1.0)
                self.mission_seq += 1
                continue
            if item.command not in NAV_COMMANDS:
                self.camera.run_mission_item(item, self.time_s, self.state)
                self.mission_seq += 1     # other DO_* and conditions: nothing to fly here
                continue
            break
        else:
            self.mission_state = MISSION_STATE_COMPLETE
            self.mission_seq = len(self.mission) - 1
            self.say("Mission complete")
            return self._hold()
        item = self.mission[self.mission_seq]
        if item.command == NAV_TAKEOFF:
            up = self.item_local(item)[2]
            if not self._taking_off and self.state.up >= up - 0.1:
                self._item_reached(item)
                return self._mission()
            if not self._taking_off or abs(self._takeoff_up - up) > 0.01:
                self._taking_off = True
                self._takeoff_up = up
            return self._takeoff()
        if self._taking_off:      # the mission goes on past its takeoff: the climb ends here
            self._hold_point = self._climb_target() or self.position
            self._taking_off, self._climb = False, None
        if item.command == NAV_RETURN_TO_LAUNCH:
            return self._rtl()
        if item.command == NAV_LAND:
            return self._mission_land(item)
        return self._mission_waypoint(item)

    def _mission_waypoint(self, item: MissionItem) -> Setpoint:
        destination = self.item_local(item)
        nav = self._nav
        if nav is None or nav.this.destination != destination:
            if nav is not None and nav.next is not None and nav.next.destination == destination \
                    and nav.next.elapsed > 0.0:
                nav = WpNav(nav.next, prev=nav.this, track_scale=nav.track_scale,
                            target=nav.target, velocity=nav.velocity, acceleration=nav.acceleration)
            else:
                nav = WpNav(self._leg(self._nav_start(), destination), prev=nav.this if nav else None,
                            track_scale=nav.track_scale if nav else 1.0,
                            target=nav.target if nav else self.position,
                            velocity=nav.velocity if nav else (0.0, 0.0, 0.0))
            following = self._next_nav_item(item.seq)
            fast = item.param1 <= 0.0 and following is not None and following.command == NAV_WAYPOINT
            if fast:
                nav = replace(nav, fast=True, next=self._leg(destination, self.item_local(following)))
            self._nav = nav
        sp = self._fly_nav()
        if self._nav.reached:
            hold = max(item.param1, 0.0)
            if self._loiter_until is None:
                self._loiter_until = self.time_s + hold
            if self.time_s >= self._loiter_until:
                self._loiter_until = None
                self._item_reached(item)
        return sp

    def _mission_land(self, item: MissionItem) -> Setpoint:
        """Fly to the landing point at the current altitude (unless lat/lon are 0), then descend."""
        if self._land_point is None:
            target = self.item_local(item)
            if item.x == 0 and item.y == 0:
                self._land_point = self.position
            else:
                if self._nav is None or self._rtl_phase != "approach":
                    start = self._nav_start()
                    self._nav = WpNav(self._leg(start, (target[0], target[1], start[2])), target=start)
                    self._rtl_phase = "approach"
                sp = self._fly_nav()
                if not self._nav.reached:
                    return sp
                self._land_point = self._nav.this.destination
                self._rtl_phase = ""
        return self._land(self._land_point)

    # ------------------------------------------------------------ RTL
    def _rtl(self) -> Setpoint:
        s = self.state
        home = self.home
        if not self._rtl_phase:
            distance = math.hypot(home[0] - s.east, home[1] - s.north)
            up = return_altitude(s.up, home[2], distance, rtl_alt=self.param("RTL_ALT_M"),
                                 climb_min=self.param("RTL_CLIMB_MIN_M"), cone_slope=self.param("RTL_CONE_SLOPE"))
            speed = self.param("RTL_SPEED_MS") or self.param("WPNAV_SPEED") / 100.0
            start = self._nav_start()
            climb_to = (start[0], start[1], up)
            back = (home[0], home[1], up)
            climb = self._leg(start, climb_to, speed)
            if climb.profile.length > 1e-4:   # from the target to the height it is at: a tiny leg
                nav = WpNav(climb, prev=self._nav.this if self._nav else None, fast=True,
                            next=self._leg(climb_to, back, speed), target=start)
            else:
                nav = WpNav(self._leg(start, back, speed), prev=self._nav.this if self._nav else None, target=start)
            self._nav = nav
            self._rtl_phase = "return"
        if self._rtl_phase == "return":
            nav = self._nav
            sp = self._fly_nav(yaw_to_destination=False)
            if self._nav.reached:
                if self._nav.next is not None:       # the climb is done: the return goes on
                    self._nav = WpNav(self._nav.next, prev=self._nav.this, track_scale=nav.track_scale,
                                      target=self._nav.target, velocity=self._nav.velocity)
                else:
                    self._rtl_phase, self._rtl_wait_from = "loiter", self.time_s
                    self._hold_point = self._nav.this.destination
            return sp
        if self._rtl_phase == "loiter":
            if self.time_s - self._rtl_wait_from < self.param("RTL_LOIT_TIME") / 1000.0:
                return self._hold()
            final = self.param("RTL_ALT_FINAL_M")
            self._rtl_phase = "land" if final <= 0.0 else "final"
            self._land_point = (home[0], home[1], s.up)
            if final > 0.0:
                self._hold_point = (home[0], home[1], home[2] + final)
        if self._rtl_phase == "final":
            return self._control(self._hold_point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        return self._land(self._land_point)

    # ------------------------------------------------------------ landing
    def _descent_rate(self) -> float:
        """ArduCopter's landing speed (m/s, down): LAND_SPD_MS below LAND_ALT_LOW_M; above
        it the position controller's square-root law toward that height, capped at
        LAND_SPD_HIGH_MS (0: WPNAV_SPEED_DN)."""
        height = self.state.up - self.home[2]
        slow = abs(self.param("LAND_SPD_MS"))
        fast = self.param("LAND_SPD_HIGH_MS") or self.param("WPNAV_SPEED_DN") / 100.0
        above = height - self.param("LAND_ALT_LOW_M")
        if above <= 0.0:
            return slow
        accel, kp = self.param("WPNAV_ACCEL_Z") / 100.0, self.param("PSC_D_POS_P")
        linear = accel / (kp * kp)
        root = kp * above if above <= linear else math.sqrt(2.0 * accel * (above - linear / 2.0))
        return max(slow, min(fast, root))

    def _land(self, point: Vec3) -> Setpoint:
        if self._land_point is None:
            self._land_point = point
        limits = AxisLimits(self.param("PSC_JERK_D"), self.param("WPNAV_ACCEL_Z") / 100.0)
        if self._descent.pos != 1.0:     # a fresh descent starts from the vehicle's own rate
            self._descent = Axis(1.0, self.state.v_up, 0.0)
        self._descent = replace(step_axis(self._descent, -self._descent_rate(), limits, self._dt), pos=1.0)
        return self._control(self._land_point, (0.0, 0.0, self._descent.vel), (0.0, 0.0, self._descent.acc),
                             hold_z=False)

    @property
    def landing(self) -> bool:
        if self.mode is CopterMode.LAND:
            return True
        if self.mode is CopterMode.RTL or (self.mode is CopterMode.AUTO and self._current_command() ==
                                           NAV_RETURN_TO_LAUNCH):
            return self._rtl_phase == "land"
        return self.mode is CopterMode.AUTO and self._current_command() == NAV_LAND

    def _current_command(self) -> int | None:
        return self.mission[self.mission_seq].command if self.mission_seq < len(self.mission) else None

    def _detect_ground(self, before: State) -> None:
        s = self.state
        if not self.armed:
            if s.on_ground:
                self.landed_state = LANDED_ON_GROUND
            return
        if self.landed_state == LANDED_ON_GROUND:
            return           # the takeoff's liftoff sets TAKEOFF
        if s.on_ground and not (self._taking_off and not self._lifted):
            if self._ground_since is None:
                self._ground_since = self.time_s
                self._last_fall_speed = -before.v_up
                if self._last_fall_speed > 0.05:
                    self.say(f"SIM Hit ground at {self._last_fall_speed:.6f} m/s")
            if self.time_s - self._ground_since >= LAND_DETECT_S:
                self._touchdown()
            return
        self._ground_since = None
        if self._taking_off:
            self.landed_state = LANDED_TAKEOFF
        elif self.landing:
            self.landed_state = LANDED_LANDING
        else:
            self.landed_state = LANDED_IN_AIR

    def _touchdown(self) -> None:
        self.landed_state = LANDED_ON_GROUND
        self._ground_since = None
        self._lifted, self._taking_off, self._climb, self._nav = False, False, None, None
        self._descent = Axis(0.0)
        self._landed_at = self.time_s
        if self.wrecked or self._last_fall_speed > CRASH_SPEED_MS:
            self.say("Crash: Disarming", SEVERITY_CRITICAL)
            self._disarm()

    def _auto_disarm(self) -> None:
        """Disarm once landed in LAND, RTL or a mission's landing (after the motors spool
        down); otherwise after DISARM_DELAY seconds armed on the ground."""
        if not self.armed or self.in_air or self._landed_at is None or self._taking_off:
            return
        waited = self.time_s - self._landed_at
        landing_mode = self.mode in (CopterMode.LAND, CopterMode.RTL) or (
            self.mode is CopterMode.AUTO and self._current_command() in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
            and self._lifted_once)
        delay = self.param("DISARM_DELAY")
        if (landing_mode and waited >= SPOOL_DOWN_S) or (delay > 0 and waited >= delay):
            if self.mode is CopterMode.AUTO and self.mission_state == MISSION_STATE_ACTIVE:
                item = self.mission[self.mission_seq]
                self.events.append(Event("reached", seq=item.seq))
                self.mission_state = MISSION_STATE_COMPLETE
            self._disarm()
            if self.mode is CopterMode.AUTO and len(self.mission) > 1:
                self._go_to_item(1)        # ArduCopter rewinds the mission on disarm
                self._announce(self.mission[1])

    @property
    def _lifted_once(self) -> bool:
        return self.first_armed_s is not None and self._landed_at is not None and \
            self._landed_at > (self._armed_at or 0.0) + 1.0

    def _disarm(self) -> None:
        self.armed = False
        self._landed_at = None
        self._nav, self._climb, self._taking_off, self._lifted = None, None, False, False
        self._ctrl = ControllerState()
        self._yaw_goal = None
        self.say("Disarming motors")

