"""The PX4 persona's autopilot: PX4's flight modes, arming checks, takeoff, mission,
return, land, land detection and failsafes, on the shared vehicle (`flighttest.sim.vehicle`:
dynamics, energy, wind, faults).

It knows only vehicle time. The MAVLink link (`flighttest.sim.mavlink_link`) calls the
`command_*` methods, feeds it the mission and drains `events` (status texts, items
reached) after each `step`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from . import dynamics, px4_auto
from .camera import SimCamera
from .config import SimConfig
from .dynamics import Setpoint, State
from .energy import GRAVITY, discharge
from .smoothing import Axis
from .params import PX4_DEFAULT_VERSION, PX4_VERSIONS, Param, default_params
from .px4_control import ControllerState, ControlGains, control
from .vehicle import (  # noqa: F401  (re-exported: the link and tests import them from here)
    CRASH_SPEED_MS, DO_CHANGE_SPEED, LANDED_IN_AIR, LANDED_LANDING, LANDED_ON_GROUND, LANDED_TAKEOFF,
    MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE, MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_PAUSED,
    NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT,
    RELATIVE_FRAMES, SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_NOTICE, SEVERITY_WARNING,
    Event, MissionItem, SimVehicle,
)


class Mode(Enum):
    """PX4 flight modes as (main mode, sub mode) of PX4's custom_mode."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    READY = (4, 1)
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RTL = (4, 5)
    LAND = (4, 6)
    ACRO = (5, 0)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)


@dataclass
class Leg:
    """The mission item being flown and how far it has got."""

    seq: int
    target: tuple[float, float, float]
    radius_m: float = 0.0
    hold_s: float = 0.0
    following: tuple[float, float, float] | None = None   # PX4's "next": target itself = stop
    yaw: float | None = None
    vertical_only: bool = False     # a takeoff from the ground: climb in place
    reached_at: float | None = None


FENCE_RETAKE_S = 4.0   # s in another mode outside the fence before PX4's failsafe holds again
# How long the distance to the ground stays valid after the range finder's reading drops
# below EKF2_MIN_RNG (on the ground): EKF2 keeps its terrain estimate valid while the
# estimate's variance stays under (0.5 m)^2 (Ekf::updateTerrainValidity, src/modules/ekf2/
# EKF/terrain_control.cpp, release/1.16), and without range fusion that variance grows by
# EKF2_TERR_NOISE^2 x the 10 ms prediction step per second (0.25 m^2/s: about 1 s).
# Measured, not derived: the two v1.16 SIH ULogs (tests/data/logs) keep dist_bottom_valid
# 1.4 and 1.5 s after the last reading above EKF2_MIN_RNG.
RANGE_HOLD_S = 1.4


class Autopilot(SimVehicle):
    """PX4's flight modes on the shared vehicle. Mutable: it is the simulation's state machine."""

    def __init__(self, config: SimConfig):
        super().__init__(config)
        self.mode = Mode.HOLD
        self.mode_since_s = 0.0   # when the mode last changed (vehicle time)
        self.cruise_override: float | None = None
        self.battery_level_warned = 0   # 0 none, 1 low, 2 critical, 3 emergency
        self._target = (0.0, 0.0, 0.0)
        self._hold_point: tuple[float, float, float] | None = None
        self._previous_target: tuple[float, float, float] | None = None
        self._traj: px4_auto.Trajectory | None = None   # PX4's virtual trajectory (auto modes)
        self._ctrl = ControllerState()
        self._yaw_sp: float | None = None
        self._yaw_rate_sp = 0.0
        self._yaw_goal: float | None = None
        self._rtl_climb_point = (0.0, 0.0, 0.0)
        self._rtl_descend_point = (0.0, 0.0, 0.0)
        self._rtl_wait_from = 0.0
        self._armed_at: float | None = None
        self._ramp_from: float | None = None    # when the takeoff ramp began (None: not yet)
        self._lifted = False                    # left the ground since arming
        self._leg: Leg | None = None
        self._rtl_phase = ""
        self._mission_takeoff_up: float | None = None
        self._ground_since: float | None = None
        self._land_stages: list[float | None] = [None, None, None]   # v1.16 land detector
        self._range_seen_s = 0.0   # when the range finder last read above EKF2_MIN_RNG
        self._landed_at: float | None = None
        self._last_fall_speed = 0.0
        self.camera = SimCamera()
        self._apply_faults()

    # ----------------------------------------------------------------- helpers
    def default_parameters(self) -> dict[str, Param]:
        return default_params(self.profile, self.config.firmware)

    @property
    def firmware_name(self) -> str:
        return self.config.firmware or PX4_DEFAULT_VERSION

    @property
    def firmware_version(self) -> tuple[tuple[int, int, int], int]:
        """AUTOPILOT_VERSION's (major, minor, patch) and FIRMWARE_VERSION_TYPE."""
        return PX4_VERSIONS[self.firmware_name]

    def drain_battery(self, dt: float):
        """With SIM_BAT_ENABLE (a PX4 SITL without a power-train model: SIH), the battery
        PX4 SITL's battery_simulator reports: full while disarmed, then 100 % per
        SIM_BAT_DRAIN seconds armed, never below SIM_BAT_MIN_PCT (BatterySimulator.cpp);
        the load and voltage stay the energy model's. Else the energy model's pack."""
        battery = discharge(self.profile, self.battery, self.power_w, dt)
        if self.param("SIM_BAT_ENABLE") < 1:
            return battery
        if not self.armed:
            return battery.with_state_of_charge(1.0)
        floor = self.param("SIM_BAT_MIN_PCT") / 100.0
        soc = self.battery.state_of_charge   # as it was: a battery_low fault lowers it for good
        drained = max(floor, soc - dt / max(self.param("SIM_BAT_DRAIN"), 1.0)) if soc > floor else soc
        return battery.with_state_of_charge(drained)

    def reported_state_of_charge(self) -> float:
        """The battery's remaining charge as PX4 reports it. v1.15's voltage-based estimate
        (src/lib/battery/battery.cpp, Battery::calculateStateOfChargeVoltageBased, v1.15.4)
        corrects the cell voltage for load where no current is measured, as on SITL's
        battery_simulator (current -1): + thrust setpoint x BAT1_V_LOAD_DROP (0.1 V), so
        it reads throttle x 0.1 / (BAT1_V_CHARGED - BAT1_V_EMPTY) above the timer in the air
        (~11 points hovering SIH at half thrust, capped at full) and falls back to it as the
        thrust goes at touchdown. v1.16 dropped BAT_V_LOAD_DROP (an online internal
        resistance estimate instead, which needs a current): a table without it has the
        model's 0 (MODEL_ONLY), no correction; a v1.15 parameter set brings it."""
        soc = self.battery.state_of_charge
        drop = self.param("BAT1_V_LOAD_DROP")
        if self.param("SIM_BAT_ENABLE") < 1 or drop <= 0 or not self.armed:
            return soc
        span = max(self.param("BAT1_V_CHARGED") - self.param("BAT1_V_EMPTY"), 0.01)
        throttle = self.state.thrust_n / (self.profile.max_thrust_to_weight * self.profile.mass_kg * GRAVITY)
        return min(1.0, soc + max(throttle, 0.0) * drop / span)

    def critical_state_of_charge(self) -> float:
        return self.param("BAT_CRIT_THR")

    def battery_levels(self) -> tuple[float, float, float]:
        return self.param("BAT_LOW_THR"), self.param("BAT_CRIT_THR"), self.param("BAT_EMERGEN_THR")

    # The persona's side of the link (flighttest.sim.persona): modes by custom_mode,
    # the mode-changing commands, parameters by name.
    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def in_mission_mode(self) -> bool:
        return self.mode is Mode.MISSION

    RETURN_MODE, LAND_MODE, HOLD_MODE = Mode.RTL, Mode.LAND, Mode.HOLD


    @property
    def cruise_ms(self) -> float:
        speed = self.cruise_override or self.param("MPC_XY_CRUISE")
        return max(0.5, min(speed, self.param("MPC_XY_VEL_MAX")))

    def set_mode(self, mode: Mode, reason: str = "") -> None:
        if mode is self.mode and not reason:
            return
        self.mode = mode
        self.mode_since_s = self.time_s
        self._hold_point = None
        self._rtl_phase = ""
        if mode is Mode.MISSION:
            self._leg = None
            if self.mission_state in (MISSION_STATE_NOT_STARTED, MISSION_STATE_PAUSED,
                                      MISSION_STATE_COMPLETE):
                self.mission_state = MISSION_STATE_ACTIVE
        elif self.mission_state == MISSION_STATE_ACTIVE:
            self.mission_state = MISSION_STATE_PAUSED
        if reason:
            self.say(reason, SEVERITY_WARNING)

    # ----------------------------------------------------------------- commands
    def arming_problem(self) -> str | None:
        if not self.gps_ok:
            return "Arming denied: no valid global position (GPS)"
        if self.battery.state_of_charge <= self.param("BAT_CRIT_THR"):
            return "Arming denied: battery level too low"
        if self.collision is not None:
            return "Arming denied: airframe damaged (collision)"
        if self.motor_failed:
            return "Arming denied: motor failure"
        if self.mode in (Mode.MANUAL, Mode.ACRO, Mode.STABILIZED):
            return "Arming denied: no manual control input"
        return None

    ARMED_TEXT = "Armed by external command"

    def _on_armed(self) -> None:
        self._ramp_from, self._lifted, self._landed_at = None, False, None

    def _disarm_by_command(self) -> None:
        self._disarm("Disarmed by external command")

    def command_takeoff(self, amsl_m: float) -> int:
        if not self.armed:
            self.say("Takeoff denied: disarmed", SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        if not self.gps_ok:
            self.say("Takeoff denied: no global position", SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        up = (amsl_m - self.frame.amsl0_m) if math.isfinite(amsl_m) else \
            self.home[2] + self.param("MIS_TAKEOFF_ALT")
        self.set_mode(Mode.TAKEOFF)
        self._target = (self.state.east, self.state.north, max(up, self.state.up))
        return MAV_RESULT_ACCEPTED

    def command_set_mode(self, mode: Mode) -> int:
        if mode in (Mode.MANUAL, Mode.ACRO, Mode.STABILIZED, Mode.OFFBOARD):
            self.say(f"Switching to {mode.name.lower()} is not possible: no control input",
                     SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        if mode is Mode.MISSION and not self.mission:
            self.say("Mission rejected: no mission uploaded", SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        if mode is Mode.TAKEOFF:
            return self.command_takeoff(math.nan)
        if mode in (Mode.RTL, Mode.LAND) and not self.in_air:
            # PX4 accepts, and stays on the ground.
            self.set_mode(mode)
            return MAV_RESULT_ACCEPTED
        if mode is Mode.RTL and not self.gps_ok:
            self.say("Return denied: no global position", SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        if mode is Mode.READY:
            mode = Mode.HOLD
        if mode is Mode.MISSION and self.mission_state == MISSION_STATE_COMPLETE:
            self.mission_seq = 0
        self.set_mode(mode)
        return MAV_RESULT_ACCEPTED

    def command_mission_start(self, first: int) -> int:
        if not self.mission:
            self.say("Mission rejected: no mission uploaded", SEVERITY_CRITICAL)
            return MAV_RESULT_DENIED
        if 0 <= first < len(self.mission):
            self.mission_seq = first
        return self.command_set_mode(Mode.MISSION)

    def command_change_speed(self, speed_ms: float) -> int:
        if speed_ms == -1.0:
            self.cruise_override = None
        elif speed_ms > 0.0:
            self.cruise_override = min(speed_ms, self.param("MPC_XY_VEL_MAX"))
        self._leg = None
        return MAV_RESULT_ACCEPTED

    def command_set_home(self, use_current: bool, lat: float, lon: float, amsl: float) -> int:
        if use_current:
            self.home = (self.state.east, self.state.north, self.state.up)
        else:
            self.home = self.frame.to_local(lat, lon, amsl)
        self.say("Home position set")
        return MAV_RESULT_ACCEPTED

    def command_reposition(self, lat: float, lon: float, amsl: float) -> int:
        """MAV_CMD_DO_REPOSITION (MAVSDK goto_location): hold at a new point; NaN keeps
        that coordinate."""
        if not (self.armed and self.in_air and self.gps_ok):
            return MAV_RESULT_DENIED
        east, north, up = self.position
        if math.isfinite(lat) and math.isfinite(lon):
            east, north, _ = self.frame.to_local(lat, lon, self.frame.amsl0_m)
        if math.isfinite(amsl):
            up = amsl - self.frame.amsl0_m
        if self.refuses_outside_fence(east, north):
            return MAV_RESULT_DENIED
        self.set_mode(Mode.HOLD)
        self._hold_point = (east, north, max(up, 1.0))
        return MAV_RESULT_ACCEPTED

    def _check_fence(self) -> None:
        """As SimVehicle's, and PX4's failsafe takes a breach back from a mode the ground
        station switched to while the vehicle is still outside: PX4 v1.16 SITL held again
        FENCE_RETAKE_S into a commanded RTL (tests/data/reference/README.md)."""
        was_outside = self.outside_fence
        super()._check_fence()
        if (was_outside and self.outside_fence and int(self.param("GF_ACTION")) == 2
                and self.mode not in (Mode.HOLD, Mode.LAND)
                and self.time_s - self.mode_since_s >= FENCE_RETAKE_S):
            self._fence_breached()

    def _fence_breached(self) -> None:
        """GF_ACTION: 0 none, 1 warning, 2 hold where it is, 3 return, 4 flight
        termination (motors off), 5 land."""
        action = int(self.param("GF_ACTION"))
        if action == 0:
            return
        words = {1: "", 2: ", holding", 3: ", returning", 4: ", terminating flight", 5: ", landing"}
        self.say("Geofence violation" + words.get(action, ""), SEVERITY_CRITICAL)
        if action == 2:
            self.set_mode(Mode.HOLD)
        elif action == 3:
            self.set_mode(Mode.RTL)
        elif action == 4:
            self.motor_failed = True
        elif action == 5:
            self.set_mode(Mode.LAND)

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.mission = items
        self.mission_seq = next((i.seq for i in items if i.current), 0) if items else 0
        self.mission_state = MISSION_STATE_NOT_STARTED if items else MISSION_STATE_NO_MISSION
        self._leg = None
        if self.mode is Mode.MISSION and self.in_air:
            self.set_mode(Mode.HOLD)

    def set_mission_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.mission):
            return False
        self.mission_seq = seq
        self._leg = None
        if self.mission_state == MISSION_STATE_COMPLETE:
            self.mission_state = MISSION_STATE_NOT_STARTED
        return True

    # ----------------------------------------------------------------- stepping
    def _failsafes(self) -> None:
        if not (self.armed and self.in_air):
            return
        soc = self.battery.state_of_charge
        action = int(self.param("COM_LOW_BAT_ACT"))
        if soc <= self.param("BAT_EMERGEN_THR") and self.battery_level_warned < 3:
            self.battery_level_warned = 3
            if action in (2, 3):
                self.set_mode(Mode.LAND, "Emergency battery level! Landing")
            else:
                self.say("Emergency battery level!", SEVERITY_CRITICAL)
        elif soc <= self.param("BAT_CRIT_THR") and self.battery_level_warned < 2:
            self.battery_level_warned = 2
            if action == 3 and self.gps_ok:
                self.set_mode(Mode.RTL, "Critical battery level! Executing RTL")
            elif action == 2:
                self.set_mode(Mode.LAND, "Critical battery level! Landing")
            else:
                self.say("Critical battery level!", SEVERITY_CRITICAL)
        elif soc <= self.param("BAT_LOW_THR") and self.battery_level_warned < 1:
            self.battery_level_warned = 1
            self.say("Low battery level! Return advised", SEVERITY_WARNING)

        if (not self.link_lost and self.gcs_heard_s is not None
                and self.time_s - self.gcs_heard_s > self.param("COM_DL_LOSS_T")):
            self.link_lost = True
            self.say("Connection to ground station lost", SEVERITY_CRITICAL)
            action = int(self.param("NAV_DLL_ACT"))
            if action == 2 and self.gps_ok and self.mode not in (Mode.RTL, Mode.LAND):
                self.set_mode(Mode.RTL, "Failsafe activated: data link lost, returning")
            elif action == 3 and self.mode is not Mode.LAND:
                self.set_mode(Mode.LAND, "Failsafe activated: data link lost, landing")
            elif action == 1 and self.mode is not Mode.LAND:
                self.set_mode(Mode.HOLD, "Failsafe activated: data link lost, holding")

        if not self.gps_ok and self.mode is not Mode.LAND:
            self.set_mode(Mode.LAND, "Failsafe activated: no global position, landing")

    # ----------------------------------------------------------------- guidance
    def _navigate(self) -> Setpoint:
        if not self.armed:
            self._traj = None
            return Setpoint(idle=True)
        if self.motor_failed:
            return Setpoint(controlled=False, thrust_fraction=0.7 / self.profile.max_thrust_to_weight)
        if not self.in_air and self.mode not in (Mode.TAKEOFF, Mode.MISSION):
            self._traj = None
            return Setpoint(idle=True)
        if self.mode is Mode.TAKEOFF:
            return self._takeoff()
        if self.mode is Mode.MISSION:
            return self._mission()
        if self.mode is Mode.RTL:
            return self._rtl()
        if self.mode is Mode.LAND:
            return self._land_here()
        return self._hold()

    def _limits(self, *, acceptance_m: float | None = None, takeoff: bool = False) -> px4_auto.AutoLimits:
        p = self.param
        speed_up, accel_up = p("MPC_Z_V_AUTO_UP"), p("MPC_ACC_UP_MAX")
        if takeoff and self.state.up - self.home[2] < p("MPC_LAND_ALT1"):
            # PX4's takeoff: slow and gently ramped until clear of the ground.
            speed_up = p("MPC_TKO_SPEED")
            accel_up = min(accel_up, p("MPC_TKO_SPEED") / max(p("MPC_TKO_RAMP_T"), 0.1))
        return px4_auto.AutoLimits(
            cruise_ms=self.cruise_ms, accel_xy=p("MPC_ACC_HOR"), jerk=p("MPC_JERK_AUTO"),
            accel_up=accel_up, accel_down=p("MPC_ACC_DOWN_MAX"), speed_up=speed_up,
            speed_down=p("MPC_Z_V_AUTO_DN"),
            acceptance_m=p("NAV_ACC_RAD") if acceptance_m is None else acceptance_m,
            alt_acceptance_m=p("NAV_MC_ALT_RAD"), traj_p=p("MPC_XY_TRAJ_P"), err_max_xy=p("MPC_XY_ERR_MAX"),
            straight_legs=self.straight_legs, shared_stretch=self.firmware_name != "main",
            err_max_z=self.get_param("MPC_Z_ERR_MAX") or 0.0)   # main's; v1.16 has none

    @property
    def straight_legs(self) -> bool:
        """PX4 v1.16 flies a leg that climbs or descends as one straight 3D line: its
        PositionSmoothing::_generateVelocitySetpoint (src/lib/motion_planning/
        PositionSmoothing.cpp, release/1.16 @ 6ea35391) points one vector from the
        trajectory to the crossing point, sqrt(xy_speed^2 + z_speed^2) long, and clamps
        it with clampToXYNorm / clampToZNorm, so the slower axis slows the other. The main
        of our px4/ references (0d4ae424) sets the two speeds apart (horizontal part
        first)."""
        return self.firmware_name != "main"

    def _gains(self) -> ControlGains:
        p = self.param
        return ControlGains(
            pos_p_xy=p("MPC_XY_P"), pos_p_z=p("MPC_Z_P"), vel_p_xy=p("MPC_XY_VEL_P_ACC"),
            vel_i_xy=p("MPC_XY_VEL_I_ACC"), vel_d_xy=p("MPC_XY_VEL_D_ACC"), vel_p_z=p("MPC_Z_VEL_P_ACC"),
            vel_i_z=p("MPC_Z_VEL_I_ACC"), vel_d_z=p("MPC_Z_VEL_D_ACC"), vel_max_xy=p("MPC_XY_VEL_MAX"),
            vel_max_up=p("MPC_Z_VEL_MAX_UP"), vel_max_down=p("MPC_Z_VEL_MAX_DN"))

    def _steer_yaw(self, wanted: float | None) -> float | None:
        """The heading setpoint, turned toward `wanted` no faster than MPC_YAWRAUTO_MAX
        and with no more angular acceleration than MPC_YAWRAUTO_ACC."""
        if wanted is not None:
            self._yaw_goal = wanted
        if self._yaw_sp is None:
            self._yaw_sp, self._yaw_rate_sp = self.state.yaw, 0.0
        goal = self._yaw_goal if self._yaw_goal is not None else self._yaw_sp
        dt = self._dt
        rate_max = math.radians(self.param("MPC_YAWRAUTO_MAX"))
        accel = math.radians(max(self.param("MPC_YAWRAUTO_ACC"), 1.0))
        error = dynamics.wrap_pi(goal - self._yaw_sp)
        # Fastest rate that still stops on the goal, then at most `accel` away from now.
        wanted_rate = math.copysign(min(rate_max, math.sqrt(2.0 * accel * abs(error))), error)
        rate = max(self._yaw_rate_sp - accel * dt, min(self._yaw_rate_sp + accel * dt, wanted_rate))
        if abs(error) < abs(rate) * dt:
            self._yaw_sp, self._yaw_rate_sp = goal, 0.0
        else:
            self._yaw_sp, self._yaw_rate_sp = dynamics.wrap_pi(self._yaw_sp + rate * dt), rate
        return self._yaw_sp

    @property
    def heading_aligned(self) -> bool:
        """Heading within MIS_YAW_ERR of the goal (PX4's waypoint heading acceptance)."""
        if self._yaw_goal is None:
            return True
        return abs(dynamics.wrap_pi(self._yaw_goal - self.state.yaw)) <= math.radians(self.param("MIS_YAW_ERR"))

    def _track(self, waypoints, *, yaw: float | None = None, acceptance_m: float | None = None,
               single: bool = False, vertical_speed: float | None = None, takeoff: bool = False,
               stop: bool = False) -> Setpoint:
        """One step of PX4's auto flight task toward waypoints (previous, target, next),
        then its position controller: the acceleration the airframe is asked for. A
        landing (`vertical_speed`) has no height target, but the controller still follows
        the trajectory's height, which integrates the land speed (and is slowed by the
        lag as any other: FlightTaskAuto::_prepareLandSetpoints leaves the z target NAN,
        _generateTrajectory then hands the smoothed position on, release/1.16)."""
        s = self.state
        here, velocity = self.estimated_position, (s.v_east, s.v_north, s.v_up)
        if self._traj is None:
            self._traj = px4_auto.start_trajectory(here, velocity)
        limits = self._limits(acceptance_m=acceptance_m, takeoff=takeoff)
        if not takeoff and not self._lifted:
            self._ramp_from = None   # a takeoff abandoned on the ground (e.g. a failsafe RTL)
        ramp_vz = self._takeoff_ramp() if takeoff else None
        if ramp_vz is not None:
            # The ramp owns the vertical axis: the trajectory rides along with the vehicle
            # (PX4 restarts its smoothing from the estimate, then accelerates at only
            # MPC_TKO_SPEED / MPC_TKO_RAMP_T below MPC_LAND_ALT1).
            self._traj = replace(self._traj, z=Axis(here[2], velocity[2], 0.0))
            self._ctrl = replace(self._ctrl, integral=(*self._ctrl.integral[:2], 0.0))
        elif takeoff and s.up - self.home[2] < self.param("MPC_LAND_ALT1"):
            self._traj = px4_auto.hold_at(self._traj, here)
        if not self.gps_ok:
            # No position: PX4 descends in FlightTaskDescend, which holds no horizontal
            # target, so there is no xy lag to slow the trajectory (v1.16 stretches all
            # three axes by it: the drift with the air would freeze the descent).
            self._traj = replace(self._traj, x=Axis(here[0], velocity[0], 0.0), y=Axis(here[1], velocity[1], 0.0))
        self._traj = px4_auto.step(self._traj, here, waypoints, limits, self._dt, single=single,
                                   vertical_speed=vertical_speed if ramp_vz is None else ramp_vz, stop=stop)
        traj = self._traj
        pos_sp = traj.position
        if ramp_vz is not None:
            pos_sp = (pos_sp[0], pos_sp[1], here[2])
            traj = replace(traj, z=Axis(here[2], ramp_vz, 0.0))
        if yaw is None and math.hypot(waypoints[1][0] - here[0], waypoints[1][1] - here[1]) > \
                max(limits.acceptance_m, 2.0):
            yaw = math.atan2(waypoints[1][0] - here[0], waypoints[1][1] - here[1])   # MPC_YAW_MODE 0
        accel, self._ctrl = control(self._ctrl, self._gains(), position=here, velocity=velocity,
                                    pos_sp=pos_sp, vel_ff=traj.velocity, acc_ff=traj.acceleration,
                                    dt=self._dt, hold_xy=self.gps_ok)
        if not self.gps_ok:
            accel = (0.0, 0.0, accel[2])   # no position: level attitude, drift with the air
        return Setpoint(accel=accel, yaw=self._steer_yaw(yaw),
                        max_tilt_rad=math.radians(self.param("MPC_TILTMAX_AIR")))

    def _takeoff_ramp(self) -> float | None:
        """PX4's takeoff from the ground: once the motors have spooled up
        (COM_SPOOLUP_TIME after arming), the upward velocity demand ramps over
        MPC_TKO_RAMP_T from the one that asks for no thrust (-g / MPC_Z_VEL_P_ACC) to
        MPC_TKO_SPEED, so the vehicle lifts gently part-way through. None: no ramp (in
        the air, or done)."""
        if self._ramp_from is None:
            if self.in_air:
                return None
            spooled = (self._armed_at or 0.0) + self.param("COM_SPOOLUP_TIME")
            self._ramp_from = max(self.time_s, spooled)
        ramp_t = max(self.param("MPC_TKO_RAMP_T"), 0.1)
        progress = (self.time_s - self._ramp_from) / ramp_t
        if progress >= 1.0:
            return None
        v_init = -GRAVITY / max(self.param("MPC_Z_VEL_P_ACC"), 0.1)
        return v_init + max(progress, 0.0) * (self.param("MPC_TKO_SPEED") - v_init)

    def _fly_to(self, target, *, following=None, previous=None, yaw: float | None = None,
                acceptance_m: float | None = None, takeoff: bool = False, stop: bool = False) -> Setpoint:
        previous = previous if previous is not None else self._previous_target or self.position
        return self._track((previous, target, following if following is not None else target), yaw=yaw,
                           acceptance_m=acceptance_m, takeoff=takeoff, stop=stop)

    def _hold(self) -> Setpoint:
        if self._hold_point is None:
            # PX4 brakes along its trajectory and holds where it stops; holding the point
            # where the mode began is close enough at mission speeds.
            self._hold_point = self.position
        return self._fly_to(self._hold_point, previous=self._hold_point)

    def _takeoff(self) -> Setpoint:
        if abs(self._target[2] - self.state.up) < self.param("NAV_MC_ALT_RAD") and self.in_air:
            self.say("Takeoff finished, holding")
            self.set_mode(Mode.HOLD)
            self._hold_point = self._target
            return self._hold()
        return self._fly_to(self._target, previous=self._target, takeoff=True)

    def _descent_speed(self) -> float:
        """PX4's landing speed: MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below
        MPC_LAND_ALT2, linear in between (height above home), and MPC_LAND_CRWL below
        MPC_LAND_ALT3 where a distance sensor measures the height."""
        h = self.state.up - self.home[2]
        # The distance to the ground is valid above EKF2_MIN_RNG, and RANGE_HOLD_S longer:
        # on the ground PX4 crawls on, then its land speed goes back to MPC_LAND_SPEED (the
        # v1.16 ULogs: 0.3 m/s demanded for 1.4 s at rest, then 0.7).
        if self.range_valid and self.height_above_ground <= self.param("MPC_LAND_ALT3"):
            return self.param("MPC_LAND_CRWL")
        alt1, alt2 = self.param("MPC_LAND_ALT1"), self.param("MPC_LAND_ALT2")
        fast, slow = self.param("MPC_Z_VEL_MAX_DN"), self.param("MPC_LAND_SPEED")
        if h >= alt1:
            return fast
        if h <= alt2:
            return slow
        return slow + (fast - slow) * (h - alt2) / (alt1 - alt2)

    @property
    def range_valid(self) -> bool:
        """Whether PX4's estimate has a valid distance to the ground (dist_bottom_valid):
        a distance sensor that read above EKF2_MIN_RNG within RANGE_HOLD_S."""
        return self.profile.rangefinder and self.time_s - self._range_seen_s < RANGE_HOLD_S

    def _descend_at(self, point) -> Setpoint:
        here = (point[0], point[1], self.state.up)
        return self._track((here, here, here), vertical_speed=-self._descent_speed())

    def _land_here(self) -> Setpoint:
        if self._hold_point is None:
            self._hold_point = self.position
        return self._descend_at(self._hold_point)

    def return_altitude(self, distance: float) -> float:
        """PX4's multicopter return altitude: RTL_RETURN_ALT above home when farther than
        RTL_MIN_DIST; closer in, only as high as the cone of half-angle RTL_CONE_ANG standing
        on home asks (distance / tan), but at least twice NAV_ACC_RAD (twice the distance
        right above home); never lower than the vehicle already is."""
        home_up, acc = self.home[2], self.param("NAV_ACC_RAD")
        if distance <= acc:
            wanted = home_up + 2.0 * distance
        else:
            wanted = home_up + self.param("RTL_RETURN_ALT")
            cone = self.param("RTL_CONE_ANG")
            if cone > 0 and distance <= self.param("RTL_MIN_DIST"):
                half_angle = math.radians(min(max(cone, 1.0), 89.0))
                wanted = min(wanted, home_up + distance / math.tan(half_angle))
            wanted = max(wanted, home_up + 2.0 * acc)
        return max(wanted, self.state.up)

    def _rtl(self) -> Setpoint:
        """PX4's multicopter return (RtlDirect): climb in place to the return altitude,
        fly home at it, then land from there; only with RTL_LAND_DELAY set does it first
        descend to RTL_DESCEND_ALT above home and wait there (forever when negative)."""
        s = self.state
        home = self.home
        distance = math.hypot(home[0] - s.east, home[1] - s.north)
        if not self._rtl_phase:
            return_up = self.return_altitude(distance)
            self._target = (home[0], home[1], return_up)
            self._rtl_climb_point = (s.east, s.north, return_up)
            self._rtl_phase = "climb"
            self.say(f"RTL: start return at {return_up + self.frame.amsl0_m:.0f} m AMSL "
                     f"({return_up - home[2]:.0f} m above home)")
        alt_rad = self.param("NAV_MC_ALT_RAD")
        if self._rtl_phase == "climb":
            if s.up >= self._target[2] - alt_rad:
                self._rtl_phase = "return"
            else:
                point = self._rtl_climb_point
                return self._fly_to(point, previous=point)
        if self._rtl_phase == "return":
            if distance > self.param("NAV_ACC_RAD"):
                return self._fly_to(self._target, previous=self._rtl_climb_point)
            delay = self.param("RTL_LAND_DELAY")
            self._rtl_descend_point = (home[0], home[1],
                                       min(self._target[2], home[2] + self.param("RTL_DESCEND_ALT")))
            self._rtl_phase = "descend" if delay != 0.0 else "land"
            if self._rtl_phase == "land":
                self.say("RTL: land at destination")
        if self._rtl_phase == "descend":
            point = self._rtl_descend_point
            if s.up > point[2] + alt_rad:
                return self._fly_to(point, previous=self._target)
            self._rtl_phase, self._rtl_wait_from = "wait", self.time_s
        if self._rtl_phase == "wait":
            delay = self.param("RTL_LAND_DELAY")
            if delay < 0.0 or self.time_s - self._rtl_wait_from < delay:
                return self._fly_to(self._rtl_descend_point, previous=self._rtl_descend_point)
            self._rtl_phase = "land"
            self.say("RTL: land at destination")
        return self._descend_at(home)

    # ----------------------------------------------------------------- mission
    def _nav_items(self, start: int) -> list[MissionItem]:
        return [i for i in self.mission[start:] if i.command in
                (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_TAKEOFF, NAV_LAND)]

    def _start_leg(self, item: MissionItem) -> Leg:
        target = self.item_local(item)
        radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0 else self.param("NAV_ACC_RAD")
        hold = item.param1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        following = self._nav_items(item.seq + 1)
        passes_through = (
            item.command == NAV_WAYPOINT and hold <= 0.0 and following
            and following[0].command in (NAV_WAYPOINT, NAV_LOITER_TIME)
            and not any(i.command == NAV_RETURN_TO_LAUNCH for i in self.mission[item.seq + 1:following[0].seq])
        )
        # PX4 gives the trajectory a next waypoint only where the mission flies on
        # through this one; otherwise the next is the target itself: a stop.
        onward = self.item_local(following[0]) if passes_through else target
        yaw = math.radians(item.param4) if item.command == NAV_WAYPOINT and math.isfinite(item.param4) else None
        return Leg(item.seq, target, radius, hold, onward, yaw)

    def _mission(self) -> Setpoint:
        s = self.state
        if self.mission_state == MISSION_STATE_COMPLETE or not self.mission:
            return self._hold() if self.in_air else Setpoint(idle=True)
        if self.mission_state != MISSION_STATE_ACTIVE:
            self.mission_state = MISSION_STATE_ACTIVE
        while self.mission_seq < len(self.mission):
            item = self.mission[self.mission_seq]
            if item.command == DO_CHANGE_SPEED:
                self.command_change_speed(item.param2 if item.param2 > 0 else -1.0)
                self.mission_seq += 1
                continue
            if item.command == NAV_RETURN_TO_LAUNCH:
                self.set_mode(Mode.RTL)
                self.mission_state = MISSION_STATE_ACTIVE   # finished on landing
                return self._rtl()
            if item.command not in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_TAKEOFF, NAV_LAND):
                self.camera.run_mission_item(item, self.time_s, self.state)
                self.mission_seq += 1        # DO_* and conditions: nothing to fly
                continue
            break
        else:
            self._mission_finished()
            return self._hold()

        item = self.mission[self.mission_seq]
        if not self.in_air and item.command != NAV_TAKEOFF:
            # PX4 takes off vertically to MIS_TAKEOFF_ALT before the first waypoint.
            self._mission_takeoff_up = self.home[2] + self.param("MIS_TAKEOFF_ALT")
        if self._mission_takeoff_up is not None:
            if s.up < self._mission_takeoff_up - self.param("NAV_MC_ALT_RAD"):
                point = (s.east, s.north, self._mission_takeoff_up)
                return self._fly_to(point, previous=point, takeoff=True)
            self._mission_takeoff_up = None
            self._previous_target = self.position
        if self._leg is None or self._leg.seq != item.seq:
            if item.command == NAV_TAKEOFF and not self.in_air:
                up = self.item_local(item)[2]
                self._leg = Leg(item.seq, (s.east, s.north, up), following=(s.east, s.north, up),
                                vertical_only=True)
            else:
                self._leg = self._start_leg(item)
        leg = self._leg
        target = leg.target
        if item.command == NAV_LAND:
            return self._mission_land(target)
        if leg.vertical_only:
            sp = self._fly_to(target, previous=target, takeoff=True)
            if abs(target[2] - s.up) <= self.param("NAV_MC_ALT_RAD") and self.in_air:
                self._previous_target = target
                self._reached(item)
            return sp

        horizontal = math.hypot(target[0] - s.east, target[1] - s.north)
        vertical = abs(target[2] - s.up)
        if leg.reached_at is None and horizontal <= leg.radius_m and vertical <= self.param("NAV_MC_ALT_RAD"):
            if self.heading_aligned or leg.yaw is None:
                leg.reached_at = self.time_s
                self.events.append(Event("position"))
                self.events.append(Event("reached", seq=item.seq))
        if leg.reached_at is not None:
            if item.command == NAV_LOITER_UNLIM or self.time_s - leg.reached_at < leg.hold_s:
                return self._fly_to(target, yaw=leg.yaw, acceptance_m=leg.radius_m)
            self.mission_seq += 1
            self._leg = None
            self._previous_target = target
            return self._mission()
        return self._fly_to(target, following=leg.following, yaw=leg.yaw, acceptance_m=leg.radius_m)

    def _mission_land(self, target) -> Setpoint:
        """Fly to the landing point at the current altitude, then descend: PX4's mission
        inserts a move-to-land waypoint only farther than NAV_ACC_RAD from it
        (MissionBase::handleLanding / do_need_move_to_item, src/modules/navigator/
        mission_base.cpp, release/1.16), and the land
        item starts as soon as the vehicle is within it, still braking; the trajectory
        stops it over the point while it descends (the references: descent from 0.2-0.6 s
        after the last waypoint)."""
        s = self.state
        if self._hold_point is None:
            point = (target[0], target[1], s.up)
            if math.hypot(target[0] - s.east, target[1] - s.north) > self.param("NAV_ACC_RAD"):
                return self._fly_to(point)
            self._hold_point = point
        return self._descend_at(target)

    def _reached(self, item: MissionItem) -> None:
        self.events.append(Event("position"))
        self.events.append(Event("reached", seq=item.seq))
        self.mission_seq += 1
        self._leg = None

    def _mission_finished(self) -> None:
        self.set_mode(Mode.HOLD)
        self.mission_state = MISSION_STATE_COMPLETE
        self.mission_seq = len(self.mission) - 1
        self.say("Mission finished, loitering")

    # ----------------------------------------------------------------- landing
    def _detect_ground(self, before: State) -> None:
        s = self.state
        if self.height_above_ground > self.param("EKF2_MIN_RNG"):
            self._range_seen_s = self.time_s
        if not self.armed:
            if s.on_ground:
                self.landed_state = LANDED_ON_GROUND
            return
        if self.height_above_ground > 0.3 and not self._lifted:
            self._lifted = True
            self.say("Takeoff detected")
        ramping = self._ramp_from is not None and self.time_s >= self._ramp_from and not self._lifted
        if self.landed_state == LANDED_ON_GROUND:
            # PX4 reports the takeoff as its ramp begins, before the wheels leave.
            if ramping or self._lifted:
                self.landed_state = LANDED_TAKEOFF
                self._ground_since = None
            return
        if ramping:
            return
        if s.on_ground:
            if self._ground_since is None:
                self._ground_since = self.time_s
                self._last_fall_speed = -before.v_up
            if self._landed_now():
                self._touchdown()
            return
        self._ground_since = None
        self._land_stages = [None, None, None]
        descending = self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land") or \
            (self.mode is Mode.MISSION and self.mission_seq < len(self.mission)
             and self.mission[self.mission_seq].command == NAV_LAND and self._hold_point is not None)
        if descending:
            self.landed_state = LANDED_LANDING
        elif self.mode is Mode.TAKEOFF:
            self.landed_state = LANDED_TAKEOFF
        else:
            self.landed_state = LANDED_IN_AIR

    def _landed_now(self) -> bool:
        """On the ground since _ground_since: has the land detector said landed yet?"""
        crashed = self.wrecked or self._last_fall_speed > CRASH_SPEED_MS or self.collision is not None
        if self.firmware_name == "main" or crashed:
            # (a crash or a failed motor: no controlled thrust to watch; the fixed stages)
            return self.time_s - self._ground_since >= self._land_detect_s()
        return self._land_detector_v116()

    def _land_detector_v116(self) -> bool:
        """PX4 v1.16's multicopter land detector (src/modules/land_detector/
        MulticopterLandDetector.cpp and LandDetector.cpp, release/1.16 @ 6ea35391): three
        hysteresis stages, each true once its condition has held LNDMC_TRIG_TIME / 3 x 3
        (the factor 3 while a distance sensor is fitted but the distance to the ground is
        not valid, as SIH's RANGE_HOLD_S after its reading drops below EKF2_MIN_RNG on the
        ground; x 1 before; the factor of the moment counts, the time from when the
        condition began: LandDetector::_set_hysteresis_factor): ground contact = no vertical motion and the thrust
        setpoint at most MPC_THR_MIN + 60 % of the way to hover (the hover-thrust estimate
        valid, MPC_USE_HTE; 30 % without); maybe landed = ground contact and at most 10 % of
        the way; landed = maybe landed. Before ground contact the thrust falls as the
        velocity controller pushes against the ground under the landing's descent demand
        (the real v1.16 SIH's ULog, land-vwsgaplus: contact, ground_contact, maybe_landed,
        landed 1.5 / 1.3 / 1.0 s apart)."""
        factor = 3.0 if self.profile.rangefinder and not self.range_valid else 1.0
        stage_s = self.param("LNDMC_TRIG_TIME") / 3.0 * factor
        hover = max(self.param("MPC_THR_HOVER"), 0.05)
        thr_min = self.param("MPC_THR_MIN") / hover
        low = 0.6 if self.param("MPC_USE_HTE") >= 1 else 0.3
        weight = self.profile.mass_kg * GRAVITY
        thrust = self.state.thrust_n / weight   # of the hover thrust
        conditions = (thrust <= thr_min + (1.0 - thr_min) * low, None, None)
        stages = self._land_stages
        held = [False, False, False]
        for k in range(3):
            # Once in ground contact, mc_pos_control asks for no thrust at all
            # (MulticopterPositionControl.cpp: flying_but_ground_contact -> empty setpoint,
            # 100 m/s^2 down, integrator reset): the 10 % condition holds at once.
            condition = conditions[0] if k == 0 else held[k - 1]
            if not condition:
                stages[k] = None
                continue
            if stages[k] is None:
                stages[k] = self.time_s
            held[k] = self.time_s - stages[k] >= stage_s
        return held[2]

    def _land_detect_s(self) -> float:
        """PX4's land detector passes three stages (ground contact, maybe landed,
        landed) of a third of LNDMC_TRIG_TIME each; with a distance sensor that reads
        nothing on the ground (below its minimum range) each of the last two takes the
        whole trigger time."""
        trigger = self.param("LNDMC_TRIG_TIME")
        return trigger * (1.0 / 3.0 + 2.0) if self.profile.rangefinder else trigger

    def _touchdown(self) -> None:
        self.landed_state = LANDED_ON_GROUND
        self._ground_since = None
        self._land_stages = [None, None, None]
        self._lifted, self._ramp_from, self._traj = False, None, None
        if self.wrecked or self._last_fall_speed > CRASH_SPEED_MS:
            self.say(f"Crash detected: impact at {self._last_fall_speed:.1f} m/s", SEVERITY_CRITICAL)
            self._disarm("Disarmed: crash")
            return
        self.say("Landing detected")
        if self.mission_state == MISSION_STATE_ACTIVE and self.mode in (Mode.MISSION, Mode.RTL):
            item = self.mission[self.mission_seq] if self.mission_seq < len(self.mission) else None
            if item is not None and item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
                self.events.append(Event("reached", seq=item.seq))
                self.mission_state = MISSION_STATE_COMPLETE
                self.say("Mission finished")
        self._landed_at = self.time_s

    def _auto_disarm(self) -> None:
        """Disarm COM_DISARM_LAND seconds after touchdown."""
        if self.armed and self._landed_at is not None and not self.in_air and \
                self.time_s - self._landed_at >= self.param("COM_DISARM_LAND"):
            self._disarm("Disarmed by landing")

    def _disarm(self, text: str) -> None:
        self.armed = False
        self._landed_at = None
        self._traj, self._ctrl = None, ControllerState()
        self._yaw_sp = self._yaw_goal = None
        self.say(text)
