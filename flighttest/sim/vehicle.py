"""The simulated vehicle that every autopilot persona flies: airframe dynamics, wind,
battery, injected faults and the dead-reckoning of a lost GPS — how the vehicle moves,
whoever its autopilot is.

A persona's autopilot (`flighttest.sim.autopilot` for PX4, `flighttest.sim.arducopter`
for ArduCopter) subclasses `SimVehicle` and supplies the flight modes: its parameter
table, failsafes, guidance (`_navigate` returns the airframe's setpoint each step),
land detection and automatic disarm. It knows only vehicle time; the MAVLink link
(`flighttest.sim.mavlink_link`) calls its `command_*` methods, feeds it the mission and
drains `events` (status texts, items reached) after each `step`.
"""
from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass

from planner.vehicle.vehiclefile import vehicle_params

from ..obstacles import Collision, Obstacles
from . import dynamics
from .config import UPLINK_ONLY, SimConfig, SimConfigError
from .dynamics import Setpoint, State
from .energy import Battery, discharge, electrical_power, full_battery
from .frame import LocalFrame
from .geofence import Fence, FenceError
from .params import Param
from .wind import WindState, air_velocity, step_wind

# MAVLink enums used here (values fixed by the MAVLink common dialect).
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
MAV_RESULT_FAILED = 4
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4
SEVERITY_EMERGENCY, SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO = 0, 2, 4, 5, 6
MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE = 1, 2, 3
MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE = 4, 5
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME = 16, 17, 19
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 20, 21, 22, 178
RELATIVE_FRAMES = (3, 6, 10, 11)  # relative to home (terrain = flat ground at home)

CRASH_SPEED_MS = 3.0


@dataclass(frozen=True)
class Wander:
    """A random horizontal push the airframe's controller does not know of: per axis a
    first-order (Ornstein-Uhlenbeck) acceleration of standard deviation `accel_ms2` and
    correlation time `tau_s`, drawn from the simulator's seeded generator while in the air."""

    accel_ms2: float
    tau_s: float


# The horizontal wander of a real SITL's vehicle about where its controller holds it, by
# (profile, firmware). A FITTED STAND-IN for what the point-mass model lacks. Its likely
# cause: PX4 v1.16's SIH adds IMU noise while there is thrust (Sih::
# reconstruct_sensors_signals, src/modules/simulation/simulator_sih/sih.cpp, release/1.16:
# accelerometer 0.5 / 1.7 / 1.4 m/s^2, gyro 0.14 / 0.07 / 0.03 rad/s standard deviation),
# which main turned off (cf8a65c5, Dec 2025: "too much noise at least for the low update
# rate"); the push is not that noise. It is sized on the tuned px4-v1.16 references'
# vertical-only final descents (held-out ones not used): 0.24 m mean horizontal distance
# from the median position (0.13-0.39 m) and 0.15 m/s of horizontal path at 10 Hz
# (0.12-0.18), against main's px4/ references' 0.02-0.05 m and 0.04-0.08 m/s; this push
# gives 0.21 m and 0.18 m/s hovering down (lag behind the trajectory 0.22 m). A 3 s
# correlation time matching both better (0.8 m/s^2: 0.25 m, 0.17 m/s) varied more within
# one landing and took two tuned phases out (dense-vwsgaplus-sf1 landing 1.195,
# dense-vwsgaplus RTL 0.897). It matters twice: v1.16 slows all three axes of its
# trajectory by the horizontal lag (px4_auto.time_stretch), and the wander adds path.
WANDER = {("px4-sih-quadx", "v1.16"): Wander(accel_ms2=0.65, tau_s=1.0)}


def _obstacles(path: str, frame: LocalFrame) -> tuple[Obstacles, tuple[float, float]]:
    """The trees of the map file at `path`, and where the map's origin stands in the
    simulator's `frame` (east, north): both are local tangent planes a few hundred
    metres apart at most, so a shift places one in the other. SimConfigError (exit 2) if
    the file is no map."""
    from planner.geometry.proxy import ProxyError
    from planner.maps.mapfile import load_map    # only a simulator given a map needs the planner's reader
    try:
        proxy = load_map(path)
    except ProxyError as exc:   # its message names the file
        raise SimConfigError(f"--map {exc}") from None
    origin = proxy.origin
    return Obstacles(proxy), frame.to_local(origin.lat_deg, origin.lon_deg, frame.amsl0_m)[:2]


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT as uploaded (x, y in degE7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0


@dataclass(frozen=True)
class Event:
    kind: str          # "text" | "reached" | "position"
    severity: int = SEVERITY_INFO
    text: str = ""
    seq: int = -1


class SimVehicle:
    """The shared flight model; a persona's autopilot subclasses it. Mutable: it is the
    simulation's state."""

    def __init__(self, config: SimConfig):
        self.config = config
        self.profile = config.profile
        self.params: dict[str, Param] = self.default_parameters()
        # A fitted profile's boot parameters, then --param NAME=VALUE, as a defaults file would.
        for name, value in vehicle_params(config.vehicle) + tuple(config.params):
            if name in self.params:
                self.params[name] = self.params[name].with_value(value)
        self.frame = LocalFrame(config.home_lat_deg, config.home_lon_deg, config.home_amsl_m)
        self.home = (0.0, 0.0, 0.0)
        self.time_s = 0.0
        self.state = State()
        self.battery: Battery = full_battery(self.profile)
        self.wind_state = WindState()
        self.rng = random.Random(config.seed)
        self.armed = False
        self.landed_state = LANDED_ON_GROUND
        self.events: list[Event] = []
        self.mission: tuple[MissionItem, ...] = ()
        self.mission_seq = 0
        self.mission_state = MISSION_STATE_NO_MISSION
        self.first_armed_s: float | None = None
        self.faults_started: set[int] = set()
        self.gps_ok = True
        self.injected: set[str] = set()   # failures injected over MAVLink (MAV_CMD_INJECT_FAILURE)
        self.nav_error = (0.0, 0.0)       # dead-reckoning error (east, north) while GPS is lost
        self._nav_drift = (0.0, 0.0)
        self.uplink_cut = False         # link_loss: nothing from the ground station arrives
        self.downlink_cut = False       # link_loss: nothing the vehicle sends arrives
        self.motor_failed = False
        self.gcs_heard_s: float | None = None
        self.link_lost = False
        self.power_w = 0.0
        self.air = (0.0, 0.0)           # wind at the vehicle (east, north), gusts included
        self.push = (0.0, 0.0)          # the Wander's acceleration now (east, north)
        self._dt = 0.02
        self.obstacles, self._map_offset = _obstacles(config.map_path, self.frame) if config.map_path else (None, None)
        self.collision: Collision | None = None   # where it hit one; the airframe is wrecked
        self.fence: Fence | None = None           # the uploaded geofence (mission type 1)
        self.fence_items: tuple[MissionItem, ...] = ()
        self.outside_fence = False

    # ------------------------------------------------------------ persona hooks
    def default_parameters(self) -> dict[str, Param]:
        raise NotImplementedError

    def reported_state_of_charge(self) -> float:
        """The remaining charge the autopilot reports (a persona may estimate it otherwise)."""
        return self.battery.state_of_charge

    def critical_state_of_charge(self) -> float:
        """The state of charge (0..1) a battery_low fault without a value drops to."""
        raise NotImplementedError

    def battery_levels(self) -> tuple[float, float, float]:
        """States of charge (0..1) reported as low, critical and emergency."""
        raise NotImplementedError

    def _failsafes(self) -> None:
        raise NotImplementedError

    def _navigate(self) -> Setpoint:
        raise NotImplementedError

    def _detect_ground(self, before: State) -> None:
        raise NotImplementedError

    def _auto_disarm(self) -> None:
        raise NotImplementedError

    def _fence_breached(self) -> None:
        """The persona's geofence action (PX4 GF_ACTION, ArduCopter FENCE_ACTION)."""
        raise NotImplementedError

    def fence_enabled(self) -> bool:
        """Whether an uploaded fence is enforced (ArduCopter: FENCE_ENABLE)."""
        return True

    # ----------------------------------------------------------------- helpers
    @property
    def wander(self) -> Wander | None:
        """WANDER of this profile and firmware (None: none known)."""
        return WANDER.get((self.profile.name, self.firmware_name))

    @property
    def firmware_name(self) -> str:
        """The autopilot version the vehicle flies with (a persona names its default)."""
        return self.config.firmware

    def param(self, name: str) -> float:
        return self.params[name].value

    # The persona's modes for the ground station's return / land / hold requests.
    RETURN_MODE = LAND_MODE = HOLD_MODE = None

    def command_set_mode(self, mode) -> int:
        raise NotImplementedError

    def command_return(self) -> int:
        return self.command_set_mode(self.RETURN_MODE)

    def command_land(self) -> int:
        return self.command_set_mode(self.LAND_MODE)

    def command_hold(self) -> int:
        return self.command_set_mode(self.HOLD_MODE)

    def set_param(self, name: str, value: float) -> str | None:
        """PARAM_SET: the name set, or None for one this autopilot does not have."""
        if name not in self.params:
            return None
        self.params[name] = self.params[name].with_value(value)
        return name

    def get_param(self, name: str) -> float | None:
        return self.params[name].value if name in self.params else None

    # How the persona answers and words arming; each persona sets its own.
    ARM_REFUSED = MAV_RESULT_DENIED
    ARMED_TEXT = "Armed"
    DISARM_REFUSED_TEXT = "Disarming denied: not landed"

    def arming_problem(self) -> str | None:
        """Why arming is refused now (the persona's words), or None."""
        return None

    def _on_armed(self) -> None:
        """The persona's own state reset when the motors arm."""

    def _disarm_by_command(self) -> None:
        self.armed = False

    def command_arm(self, arm: bool, force: bool = False) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: refused with the persona's reason unless forced;
        disarming in the air is refused unless forced."""
        if arm:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            problem = self.arming_problem()
            if problem and not force:
                self.say(problem, SEVERITY_CRITICAL)
                return self.ARM_REFUSED
            self.armed = True
            self._armed_at = self.time_s
            if self.first_armed_s is None:
                self.first_armed_s = self.time_s
            self._on_armed()
            self.say(self.ARMED_TEXT)
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if self.in_air and not force:
            self.say(self.DISARM_REFUSED_TEXT, SEVERITY_CRITICAL)
            return self.ARM_REFUSED
        self._disarm_by_command()
        return MAV_RESULT_ACCEPTED

    def say(self, text: str, severity: int = SEVERITY_INFO) -> None:
        self.events.append(Event("text", severity, text))

    @property
    def position(self) -> tuple[float, float, float]:
        return self.state.east, self.state.north, self.state.up

    @property
    def in_air(self) -> bool:
        return self.landed_state != LANDED_ON_GROUND

    @property
    def wrecked(self) -> bool:
        """No longer flyable: a motor failed or the airframe hit a tree."""
        return self.motor_failed or self.collision is not None

    @property
    def fault_clock_s(self) -> float:
        return 0.0 if self.first_armed_s is None else self.time_s - self.first_armed_s

    def item_local(self, item: MissionItem) -> tuple[float, float, float]:
        """Item position in the local frame; lat/lon 0 means 'here', alt by frame."""
        up = item.z + self.home[2] if item.frame in RELATIVE_FRAMES else item.z - self.frame.amsl0_m
        if item.x == 0 and item.y == 0:
            return self.state.east, self.state.north, up
        east, north, _ = self.frame.to_local(item.x * 1e-7, item.y * 1e-7, self.frame.amsl0_m)
        return east, north, up

    def heard_gcs(self) -> None:
        if self.uplink_cut:
            return
        self.gcs_heard_s = self.time_s
        if self.link_lost:
            self.link_lost = False
            self.say("Data link regained")

    def command_inject_failure(self, kind: str, *, present: bool = True) -> int:
        """MAVSDK's Failure plugin (MAV_CMD_INJECT_FAILURE), mapped onto our faults;
        `present=False` (FAILURE_TYPE_OK) clears a GPS failure."""
        if kind == "gps_loss":
            if present:
                self.injected.add(kind)
            else:
                self.injected.discard(kind)
        elif not present:
            return MAV_RESULT_UNSUPPORTED
        elif kind == "motor_failure":
            self._motor_failure()
        elif kind == "battery_low":
            self.battery = self.battery.with_state_of_charge(self.critical_state_of_charge())
        else:
            return MAV_RESULT_UNSUPPORTED
        return MAV_RESULT_ACCEPTED

    # ----------------------------------------------------------------- stepping
    def step(self, dt: float) -> None:
        self.time_s += dt
        self._dt = dt
        self._apply_faults()
        self._failsafes()
        setpoint = self._navigate()
        if self.collision is not None and self.armed:   # broken propellers: no thrust, it falls
            setpoint = Setpoint(controlled=False, thrust_fraction=0.0)
        self.wind_state = step_wind(self.config.wind, self.wind_state, dt, self.rng)
        air = self.air = air_velocity(self.config.wind, self.wind_state)
        before = self.state
        self.push = self._step_wander(dt)
        self.state = dynamics.step(self.profile, self.state, setpoint, air, dt,
                                   ground_up=self.ground_up(self.state.east, self.state.north),
                                   disturbance=self.push)
        self._check_collision(before)
        self._check_fence()
        self._detect_ground(before)
        self._auto_disarm()
        self._dead_reckon(dt)
        self.power_w = self._power(air) if self.armed else 0.35 * self.profile.avionics_power_w
        self.battery = self.drain_battery(dt)

    def _step_wander(self, dt: float) -> tuple[float, float]:
        """The Wander's next acceleration (exact discretisation of the first-order
        process); none on the ground or without a Wander."""
        wander = self.wander
        if wander is None or wander.accel_ms2 <= 0.0 or not self.armed or self.state.on_ground:
            return (0.0, 0.0)
        keep = math.exp(-dt / wander.tau_s)
        spread = wander.accel_ms2 * math.sqrt(1.0 - keep * keep)
        return tuple(a * keep + spread * self.rng.gauss(0.0, 1.0) for a in self.push)

    def drain_battery(self, dt: float) -> Battery:
        """The pack after `dt` of the present load (a persona may report another battery)."""
        return discharge(self.profile, self.battery, self.power_w, dt)

    def _power(self, air: tuple[float, float]) -> float:
        s = self.state
        airspeed = math.hypot(s.v_east - air[0], s.v_north - air[1])
        if s.on_ground and s.thrust_n < 0.5 * self.profile.mass_kg * 9.80665:
            # Armed on the ground: motors at idle.
            return self.profile.avionics_power_w + 0.15 * electrical_power(
                self.profile, thrust_n=self.profile.mass_kg * 9.80665, airspeed_h=0.0, climb_ms=0.0)
        return electrical_power(self.profile, thrust_n=s.thrust_n, airspeed_h=airspeed, climb_ms=s.v_up)

    def _apply_faults(self) -> None:
        clock = self.fault_clock_s
        gps_ok, uplink_cut, downlink_cut = "gps_loss" not in self.injected, False, False
        for index, fault in enumerate(self.config.faults):
            if not fault.active(clock):
                continue
            first = index not in self.faults_started
            self.faults_started.add(index)
            if fault.kind == "gps_loss":
                gps_ok = False
            elif fault.kind == "link_loss":
                uplink_cut = True
                downlink_cut = downlink_cut or fault.value != UPLINK_ONLY
            elif fault.kind == "battery_low" and first:
                soc = fault.value / 100.0 if fault.value is not None else self.critical_state_of_charge()
                self.battery = self.battery.with_state_of_charge(min(soc, self.battery.state_of_charge))
            elif fault.kind == "motor_failure" and first:
                self._motor_failure()
        if self.gps_ok and not gps_ok:
            self.say("GPS fix lost", SEVERITY_CRITICAL)
        elif gps_ok and not self.gps_ok and self.time_s > 0.0:
            self.say("GPS fix regained", SEVERITY_NOTICE)
        self.gps_ok = gps_ok
        if uplink_cut and not self.uplink_cut and self.gcs_heard_s is not None:
            self.gcs_heard_s = min(self.gcs_heard_s, self.time_s)
        self.uplink_cut, self.downlink_cut = uplink_cut, downlink_cut

    def set_fence(self, items: tuple[MissionItem, ...]) -> str | None:
        """Take an uploaded fence (none: cleared); the problem with it, or None."""
        try:
            fence = Fence(items, self.frame) if items else None
        except FenceError as exc:
            return str(exc)
        self.fence, self.fence_items, self.outside_fence = fence, tuple(items), False
        return None

    def refuses_outside_fence(self, east: float, north: float) -> bool:
        """A go-to target outside an enforced fence is refused, as both autopilots do."""
        if self.fence is None or not self.fence_enabled() or self.fence.contains(east, north):
            return False
        self.say("Geofence: target outside the fence, refused", SEVERITY_CRITICAL)
        return True

    def _check_fence(self) -> None:
        """Leaving the fence in the air triggers the persona's action once; coming back
        inside re-arms it."""
        if self.fence is None or not self.fence_enabled() or not (self.armed and self.in_air):
            return
        outside = not self.fence.contains(self.state.east, self.state.north)
        if outside and not self.outside_fence:
            self.outside_fence = True
            self._fence_breached()
        elif not outside:
            self.outside_fence = False

    @property
    def height_above_ground(self) -> float:
        """How high the vehicle is above the ground under it (what lifting off means)."""
        return self.state.up - self.ground_up(self.state.east, self.state.north)

    def ground_up(self, east: float, north: float) -> float:
        """The ground's height (m, in the frame's up) at a point: the map's terrain where
        the simulator was given a map that has one, else flat at home."""
        if self.obstacles is None or self.obstacles.proxy.terrain is None:
            return 0.0
        dx, dy = self._map_offset
        return float(self.obstacles.ground_amsl(east - dx, north - dy)) - self.frame.amsl0_m

    def _check_collision(self, before: State) -> None:
        """Flying into a polyhedron is a crash: the vehicle stops dead against it and
        falls; the persona's land detector then reports the crash and disarms."""
        if self.obstacles is None or self.collision is not None or not self.armed:
            return
        s, (dx, dy), home = self.state, self._map_offset, self.frame.amsl0_m
        hit = self.obstacles.hit(self.obstacles.map_point(before.east - dx, before.north - dy, home + before.up),
                                 self.obstacles.map_point(s.east - dx, s.north - dy, home + s.up),
                                 self.profile.body_radius_m)
        if hit is None:
            return
        self.collision = hit
        self.state = dataclasses.replace(s, v_east=0.0, v_north=0.0, v_up=min(s.v_up, 0.0))
        self.say(f"Collision: {hit.describe()}", SEVERITY_EMERGENCY)

    def _dead_reckon(self, dt: float) -> None:
        """Without GPS the position estimate walks away from the truth at a seeded
        ~0.3 m/s; a regained fix resets it."""
        if self.gps_ok:
            self.nav_error = self._nav_drift = (0.0, 0.0)
            return
        if self._nav_drift == (0.0, 0.0):
            heading = self.rng.uniform(0.0, 2.0 * math.pi)
            self._nav_drift = (0.3 * math.sin(heading), 0.3 * math.cos(heading))
        self.nav_error = (self.nav_error[0] + self._nav_drift[0] * dt,
                          self.nav_error[1] + self._nav_drift[1] * dt)

    @property
    def estimated_position(self) -> tuple[float, float, float]:
        """What the autopilot believes and reports (truth plus dead-reckoning error)."""
        return (self.state.east + self.nav_error[0], self.state.north + self.nav_error[1], self.state.up)

    def _motor_failure(self) -> None:
        if not self.motor_failed:
            self.motor_failed = True
            self.say("Motor failure detected: motor 1 not responding", SEVERITY_CRITICAL)
