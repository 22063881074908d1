"""The PX4 flight model of the embedded simulator: the jerk-limited primitives, PX4's
behaviours that set a mission's time (braking creep, takeoff ramp, landing crawl, return),
and its parameters honoured the moment they change."""
import math

import pytest

from flighttest.sim.autopilot import LANDED_ON_GROUND, Autopilot, Mode
from flighttest.sim.config import SimConfig, SimConfigError
from flighttest.sim.offline import local_waypoints
from flighttest.sim.params import Param
from flighttest.sim.smoothing import (Axis, AxisLimits, max_speed_from_distance, max_speed_in_turn,
                                      settle_time, step_axis, step_synchronised)

DT = 0.02
LIMITS = AxisLimits(jerk=4.0, accel=3.0)


def test_axis_reaches_its_target_velocity_within_jerk_and_acceleration_limits():
    axis, t, accels = Axis(0.0), 0.0, []
    while abs(axis.vel - 5.0) > 1e-6 or axis.acc != 0.0:
        before = axis
        axis = step_axis(axis, 5.0, LIMITS, DT)
        accels.append(axis.acc)
        assert abs(axis.acc - before.acc) <= LIMITS.jerk * DT * 2.0 + 1e-9
        t += DT
        assert t < 10.0
    assert max(accels) == pytest.approx(LIMITS.accel)
    # 5 m/s at 3 m/s^2 with 0.75 s ramps at each end: 5/3 + 3/4 s.
    assert t == pytest.approx(5.0 / 3.0 + 0.75, abs=0.1)
    assert settle_time(Axis(0.0), 5.0, LIMITS) == pytest.approx(5.0 / 3.0 + 0.75)


def test_synchronised_axes_keep_a_start_from_rest_straight():
    axes = (Axis(0.0), Axis(0.0))
    for step in range(200):
        axes = step_synchronised(axes, (4.0, 1.0), (LIMITS, LIMITS), (DT, DT))
        if step > 5:   # the slower axis is time-scaled: the two stay nearly in proportion
            assert axes[1].pos == pytest.approx(axes[0].pos / 4.0, rel=0.15)
    assert axes[0].vel == pytest.approx(4.0) and axes[1].vel == pytest.approx(1.0)
    assert axes[1].pos == pytest.approx(axes[0].pos / 4.0, rel=0.02)


def test_braking_speed_and_corner_speed():
    # v^2 + 9 v - 2*3*d = 0 for a stop within d (jerk 4, accel 3).
    assert max_speed_from_distance(4.0, 3.0, 1.5, 0.0) == pytest.approx(0.908, abs=1e-3)
    assert max_speed_from_distance(4.0, 3.0, 0.0, 2.0) == 2.0
    assert max_speed_in_turn(math.pi / 2, 1.5, 1.0) == pytest.approx(math.sqrt(1.5))
    assert max_speed_in_turn(1e-6, 1.5, 1.0) == pytest.approx(0.0, abs=1e-3)


def _fly(ap: Autopilot, until, limit_s: float = 600.0, each=None):
    while ap.time_s < limit_s:
        ap.step(DT)
        if each:
            each(ap)
        if until(ap):
            return ap.time_s
    raise AssertionError("did not happen in time")


def _armed_on(points, **config):
    cfg = SimConfig(vehicle="px4-sih-quadx", **config)
    ap = Autopilot(cfg)
    ap.set_mission(local_waypoints(cfg, points, acceptance_m=1.0, hold_s=0.1))
    assert ap.command_arm(True) == 0
    return ap


def test_takeoff_waits_for_spool_up_and_ramps():
    ap = _armed_on([(0.0, 0.0, 20.0), (10.0, 0.0, 20.0)])
    ap.command_set_mode(Mode.MISSION)
    lift = _fly(ap, lambda a: a.state.up > 0.05)
    # COM_SPOOLUP_TIME 1 s, then the ramp from -g/4 to 1.5 m/s over 3 s crosses 0 at ~1.9 s.
    assert 2.4 < lift < 3.4
    assert ap.landed_state != LANDED_ON_GROUND     # reported taking off before the lift


def test_a_leg_creeps_into_its_waypoint_and_never_reaches_cruise_when_short():
    ap = _armed_on([(0.0, 0.0, 20.0), (20.0, 0.0, 20.0)])
    ap.command_set_mode(Mode.MISSION)
    _fly(ap, lambda a: a.mission_seq >= 1)
    speeds = []
    _fly(ap, lambda a: a.mission_seq >= 2, each=lambda a: speeds.append((a.state.east, a.state.ground_speed)))
    assert max(v for _, v in speeds) < 4.5
    # Braking from distance, jerk-limited: the last metres are slow (the vehicle lags
    # its trajectory a little, which creeps below 1 m/s inside 1.5 m).
    assert max(v for e, v in speeds if 18.5 < e < 19.0) < 1.5
    assert max(v for e, v in speeds if 15.0 < e < 16.0) < 2.6


def test_parameters_are_honoured_at_once():
    ap = _armed_on([(0.0, 0.0, 20.0), (200.0, 0.0, 20.0)])
    ap.command_set_mode(Mode.MISSION)
    _fly(ap, lambda a: a.state.east > 30.0)
    assert ap.state.ground_speed > 4.0
    ap.params["MPC_XY_CRUISE"] = Param(2.0)
    _fly(ap, lambda a: a.state.east > 60.0)
    # Averaged over 5 m: v1.16 SIH's wander (vehicle.WANDER) moves the speed a little.
    speeds = []
    _fly(ap, lambda a: a.state.east > 65.0, each=lambda a: speeds.append(a.state.ground_speed))
    assert sum(speeds) / len(speeds) < 2.1
    ap.params["MPC_XY_CRUISE"] = Param(5.0)
    ap.params["MPC_LAND_SPEED"] = Param(0.3)
    ap.params["MPC_LAND_ALT2"] = Param(8.0)
    ap.command_set_mode(Mode.LAND)
    rates = []
    _fly(ap, lambda a: not a.in_air, each=lambda a: rates.append((a.state.up, a.state.v_up)))
    assert all(v > -0.35 for up, v in rates if 1.5 < up < 5.0)


def test_return_lands_at_once_on_arrival_unless_a_land_delay_is_set():
    for delay, expect_wait in ((0.0, False), (5.0, True)):
        ap = _armed_on([(0.0, 0.0, 20.0), (80.0, 0.0, 20.0)])
        ap.params["RTL_LAND_DELAY"] = Param(delay)
        ap.command_set_mode(Mode.MISSION)
        _fly(ap, lambda a: a.mission_seq >= 2)
        ap.command_set_mode(Mode.RTL)
        heights = []
        _fly(ap, lambda a: not a.in_air, each=lambda a: heights.append((a.time_s, a.state.up, a.position)))
        near_home = [(t, up) for t, up, p in heights if math.hypot(p[0], p[1]) < 1.0]
        at_descend_alt = [t for t, up in near_home if 9.0 < up < 11.0]
        waited = (max(at_descend_alt) - min(at_descend_alt)) if at_descend_alt else 0.0
        assert (waited > 4.0) == expect_wait, (delay, waited)


def test_new_parameters_are_in_the_table():
    params = Autopilot(SimConfig(vehicle="px4-sih-quadx")).params
    for name, value in {"MPC_JERK_AUTO": 4.0, "MPC_ACC_HOR": 3.0, "MPC_XY_TRAJ_P": 0.5, "MPC_XY_ERR_MAX": 2.0,
                        "MPC_Z_V_AUTO_UP": 3.0, "MPC_Z_V_AUTO_DN": 1.5, "MPC_TKO_RAMP_T": 3.0,
                        "MPC_YAWRAUTO_MAX": 45.0, "MPC_YAWRAUTO_ACC": 60.0, "MIS_YAW_ERR": 12.0,
                        "NAV_ACC_RAD": 2.0, "RTL_DESCEND_ALT": 10.0, "RTL_RETURN_ALT": 30.0,
                        "RTL_LAND_DELAY": 0.0, "MPC_LAND_CRWL": 0.3, "COM_SPOOLUP_TIME": 1.0,
                        "SYS_AUTOSTART": 10040}.items():
        assert params[name].value == pytest.approx(value), name
    assert len(params) >= 300
    assert params["SYS_AUTOSTART"].is_int and not params["NAV_ACC_RAD"].is_int
    # PX4 main dropped rc.mc_defaults' NAV_ACC_RAD 2 (June 2026): the definition's 10 m again.
    main = Autopilot(SimConfig(vehicle="px4-sih-quadx", firmware="main")).params
    assert main["NAV_ACC_RAD"].value == 10.0 and main["RTL_RETURN_ALT"].value == 30.0
    # v1.16's yaw limits (a real v1.16 SITL reports them so) are not main's.
    assert (main["MPC_YAWRAUTO_MAX"].value, main["MPC_YAWRAUTO_ACC"].value) == (60.0, 20.0)
    with pytest.raises(SimConfigError, match="firmware"):
        SimConfig(firmware="v9.9")


def test_sih_battery_is_px4_sitls_timer_and_other_profiles_keep_the_energy_model():
    """PX4 SIH has no power train: its battery is battery_simulator's, 100 % per
    SIM_BAT_DRAIN s armed, never below SIM_BAT_MIN_PCT, full again once disarmed."""
    ap = _armed_on([(0.0, 0.0, 20.0), (2000.0, 0.0, 20.0)])
    assert (ap.param("SIM_BAT_ENABLE"), ap.param("SIM_BAT_DRAIN"), ap.param("SIM_BAT_MIN_PCT")) == (1, 1800, 30)
    ap.command_set_mode(Mode.MISSION)
    start = ap.time_s
    _fly(ap, lambda a: a.time_s - start >= 90.0)
    assert ap.battery.state_of_charge == pytest.approx(1.0 - 90.0 / 1800.0, abs=2e-3)
    ap.params["SIM_BAT_DRAIN"] = Param(60.0)
    _fly(ap, lambda a: a.time_s - start >= 150.0)
    assert ap.battery.state_of_charge == pytest.approx(0.30, abs=1e-6)   # the floor
    assert ap.in_air
    other = Autopilot(SimConfig(vehicle="generic-quad"))
    assert other.param("SIM_BAT_ENABLE") == 0


def test_v115_reports_the_charge_corrected_for_load_as_its_battery_library_does():
    """v1.15's voltage-based estimate adds thrust x BAT1_V_LOAD_DROP to the cell voltage
    where no current is measured (battery_simulator's -1): hovering at half thrust it
    reads ~11 points above the timer, capped at full; v1.16 has no such parameter (the
    model's 0): the timer as it is."""
    ap = _armed_on([(0.0, 0.0, 20.0), (2000.0, 0.0, 20.0)])
    assert ap.param("BAT1_V_LOAD_DROP") == 0.0
    ap.command_set_mode(Mode.MISSION)
    start = ap.time_s
    _fly(ap, lambda a: a.time_s - start >= 400.0)
    timer = ap.battery.state_of_charge
    assert ap.reported_state_of_charge() == timer < 0.8
    ap.params["BAT1_V_LOAD_DROP"] = Param(0.1)
    throttle = ap.state.thrust_n / (ap.profile.max_thrust_to_weight * ap.profile.mass_kg * 9.80665)
    assert 0.3 < throttle < 0.7
    assert ap.reported_state_of_charge() == pytest.approx(timer + throttle * 0.1 / 0.45)
    assert ap.battery.state_of_charge == timer   # the timer itself goes on as before


def _off_line(points, firmware: str) -> float:
    """Furthest the vehicle strays from the straight line of the mission's second leg."""
    ap = _armed_on(points, firmware=firmware)
    ap.command_set_mode(Mode.MISSION)
    _fly(ap, lambda a: a.mission_seq >= 1)
    (a, b), worst = points, 0.0
    length = math.dist(a, b)
    unit = tuple((q - p) / length for p, q in zip(a, b))

    def track(ap):
        nonlocal worst
        rel = tuple(q - p for p, q in zip(a, ap.position))
        along = sum(r * u for r, u in zip(rel, unit))
        if 2.0 < along < length - 2.0:
            worst = max(worst, math.dist(rel, tuple(along * u for u in unit)))
    _fly(ap, lambda a: a.mission_seq >= 2, each=track)
    return worst


def test_v116_flies_a_climbing_leg_as_a_straight_line_main_horizontal_part_first():
    """v1.16's PositionSmoothing clamps one 3D vector to the xy and z limits; the main of
    the px4/ references sets the two speeds apart (climbs-vwsga: cross-track max 1.85 m on
    the real v1.16, 10.5 m flown the main way)."""
    points = [(0.0, 0.0, 20.0), (40.0, 0.0, 60.0)]
    assert _off_line(points, "v1.16") < 2.0
    assert _off_line(points, "main") > 5.0


def _ground_to_landed(firmware: str, trig_s: float | None = None) -> float:
    ap = _armed_on([(0.0, 0.0, 10.0), (5.0, 0.0, 10.0)], firmware=firmware)
    if trig_s is not None:
        ap.params["LNDMC_TRIG_TIME"] = Param(trig_s)
    ap.command_set_mode(Mode.MISSION)
    _fly(ap, lambda a: a.mission_seq >= 1)
    ap.command_set_mode(Mode.LAND)
    contact = _fly(ap, lambda a: a.state.on_ground)
    return _fly(ap, lambda a: a.landed_state == LANDED_ON_GROUND) - contact


def test_v116_land_detector_passes_three_stages_of_the_trigger_time():
    """v1.16 (MulticopterLandDetector: LNDMC_TRIG_TIME / 3 per stage, x3 while the distance
    sensor reads nothing on the ground) says landed no sooner than 3 trigger times after
    touchdown; main's fixed-time detector sooner."""
    v116 = _ground_to_landed("v1.16")
    assert 3.0 <= v116 < 4.5
    assert _ground_to_landed("v1.16", trig_s=2.0) >= 6.0
    assert _ground_to_landed("main") < 3.0 < v116
