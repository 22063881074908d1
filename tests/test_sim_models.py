"""Unit tests of the embedded SITL's models: dynamics, guidance, energy, battery, wind,
configuration, and whole missions flown in-process (no MAVLink)."""
from __future__ import annotations

import math
import random
import subprocess
import sys
from dataclasses import replace

import pytest

from flighttest.sim import VEHICLES, Fault, SimConfig, SimConfigError, Wind
from flighttest.sim.__main__ import parse_config
from flighttest.sim.config import parse_fault, parse_wind, to_argv
from flighttest.sim.dynamics import Setpoint, State, step
from flighttest.sim.energy import (
    GRAVITY, discharge, electrical_power, full_battery, hover_power, open_circuit_voltage,
)
from flighttest.sim.frame import LocalFrame
from flighttest.sim import px4_auto
from flighttest.sim.px4_control import ControllerState, ControlGains, control
from flighttest.sim.autopilot import Autopilot, MissionItem
from flighttest.sim.params import Param
from flighttest.sim.config import STREAM_BUDGET_HZ
from flighttest.sim.mavlink_link import DEFAULT_RATES_HZ, Thinning, stream_thinning
from flighttest.sim.offline import fly_mission, local_waypoints
from flighttest.sim.wind import WindState, step_wind

MAVIC = VEHICLES["mavic2-ea"]
DT = 0.02
# Seed Table 5.3: flight time (s) -> battery used (%), Mavic 2 Enterprise Advanced.
TABLE_5_3 = {1040: 66, 751: 48, 659: 42, 485: 31, 440: 28}


LIMITS = px4_auto.AutoLimits(cruise_ms=5.0, accel_xy=3.0, jerk=4.0, accel_up=4.0, accel_down=3.0,
                              speed_up=5.0, speed_down=3.0, acceptance_m=1.0, alt_acceptance_m=0.8,
                              traj_p=0.5, err_max_xy=2.0)


def fly_leg(profile, start, target, *, limits=LIMITS, wind=(0.0, 0.0), limit_s=120.0, trace=None):
    """Time until the vehicle stops within 0.5 m of `target`, flown as PX4 flies a leg
    that ends in a stop: virtual trajectory -> position controller -> airframe."""
    s = State(*start, on_ground=False, thrust_n=profile.mass_kg * GRAVITY)
    traj, ctrl, t = px4_auto.start_trajectory(start), ControllerState(), 0.0
    while t < limit_s:
        here = (s.east, s.north, s.up)
        traj = px4_auto.step(traj, here, (start, target, target), limits, DT)
        accel, ctrl = control(ctrl, ControlGains(), position=here, velocity=(s.v_east, s.v_north, s.v_up),
                              pos_sp=traj.position, vel_ff=traj.velocity, acc_ff=traj.acceleration, dt=DT)
        s = step(profile, s, Setpoint(accel=accel), wind, DT)
        t += DT
        if trace is not None:
            trace.append((t, s))
        if math.dist((s.east, s.north, s.up), target) < 0.5 and math.hypot(s.v_east, s.v_north) < 0.2:
            return t, s
    raise AssertionError(f"did not reach {target} within {limit_s} s")


def test_straight_100m_leg_at_5ms_takes_20s_plus_acceleration():
    t, s = fly_leg(MAVIC, (0.0, 0.0, 20.0), (100.0, 0.0, 20.0))
    # 20 s at cruise, plus a jerk-limited start and a braking that creeps the last metres.
    assert 22.0 < t < 32.0
    assert abs(s.up - 20.0) < 0.3


def test_headwind_beyond_the_airspeed_limit_slows_the_vehicle():
    calm, _ = fly_leg(MAVIC, (0.0, 0.0, 20.0), (0.0, 100.0, 20.0))
    # 20 m/s from the north: 5 m/s north needs 25 m/s of airspeed, more than the tilt allows.
    upwind, _ = fly_leg(MAVIC, (0.0, 0.0, 20.0), (0.0, 100.0, 20.0), wind=(0.0, -20.0), limit_s=400.0)
    assert upwind > 1.5 * calm


def test_cruise_speed_is_respected_and_climb_rate_limited():
    trace = []
    fly_leg(MAVIC, (0.0, 0.0, 20.0), (300.0, 0.0, 120.0), trace=trace)
    peak_h = max(s.ground_speed for _, s in trace)
    peak_climb = max(s.v_up for _, s in trace)
    assert 4.0 < peak_h <= 5.1
    assert peak_climb <= LIMITS.speed_up * 1.05


def test_climbing_leg_horizontal_first_or_straight():
    """PX4 of Aug 2026 sets a leg's horizontal and vertical speeds apart (the climb
    outlasts the short horizontal part); with straight_legs the leg is a straight line."""
    start, target = (0.0, 0.0, 20.0), (30.0, 0.0, 80.0)
    apart, straight = [], []
    fly_leg(MAVIC, start, target, trace=apart)
    fly_leg(MAVIC, start, target, trace=straight, limits=replace(LIMITS, straight_legs=True))
    done_apart = next(t for t, s in apart if s.east > 29.0)
    done_straight = next(t for t, s in straight if s.east > 29.0)
    assert done_apart < 0.75 * done_straight

    def off_line(trace):   # farthest from the straight line start -> target
        d = [t - s for t, s in zip(target, start)]
        n = math.sqrt(sum(c * c for c in d))
        u = [c / n for c in d]
        worst = 0.0
        for _, s in trace:
            p = [s.east - start[0], s.north - start[1], s.up - start[2]]
            along = sum(a * b for a, b in zip(p, u))
            worst = max(worst, math.sqrt(max(sum(c * c for c in p) - along * along, 0.0)))
        return worst
    assert off_line(straight) < 0.5 * off_line(apart)


def test_corner_speed_falls_with_turn_angle():
    here, corner = (0.0, 0.0, 10.0), (50.0, 0.0, 10.0)
    near = (47.0, 0.0, 10.0)
    straight = px4_auto.max_xy_speed(near, corner, (100.0, 0.0, 10.0), LIMITS)
    right_angle = px4_auto.max_xy_speed(near, corner, (50.0, 50.0, 10.0), LIMITS)
    reverse = px4_auto.max_xy_speed(near, corner, here, LIMITS)
    stop = px4_auto.max_xy_speed(near, corner, corner, LIMITS)
    assert straight == pytest.approx(5.0)
    assert stop < right_angle < straight
    assert reverse == pytest.approx(stop, abs=1e-3)


def test_sharp_turns_cost_time_stop_and_go():
    """Same path length: a zig-zag with hairpin turns takes longer than gentle turns."""
    config = SimConfig()
    gentle = [(0, 0, 20), (50, 5, 20), (100, 0, 20), (150, 5, 20), (200, 0, 20)]
    hairpin = [(0, 0, 20), (50, 0, 20), (0, 1, 20), (50, 1, 20), (0, 2, 20)]
    t_gentle = _leg_time(fly_mission(config, local_waypoints(config, gentle, acceptance_m=2.0)))
    t_hairpin = _leg_time(fly_mission(config, local_waypoints(config, hairpin, acceptance_m=2.0)))
    assert t_hairpin > t_gentle + 5.0


def _leg_time(summary) -> float:
    times = dict(summary.reached)
    return times[4] - times[0]


def test_change_speed_item_shortens_the_leg():
    config = SimConfig()
    leg = [(0, 0, 20), (0, 200, 20)]
    slow = fly_mission(config, local_waypoints(config, leg))
    fast_items = local_waypoints(config, leg)
    faster = (MissionItem(0, 2, 178, 1, 1, 1.0, 10.0, -1.0, 0.0, 0, 0, 0.0),) + tuple(
        replace(item, seq=item.seq + 1, current=0) for item in fast_items)
    fast = fly_mission(config, faster)
    assert _seconds(fast, 2) < _seconds(slow, 1) * 0.65


def _seconds(summary, seq) -> float:
    times = dict(summary.reached)
    return times[seq] - times[seq - 1]


def test_stream_rates_are_thinned_only_above_the_wall_budget():
    """Others are thinned first: global position and the truth's POWER_W keep their
    10 Hz of vehicle time at 60x within the budget; only beyond are they thinned too."""
    from flighttest.sim.mavlink_link import PROTECTED, TRUTH_NAMES

    assert stream_thinning(DEFAULT_RATES_HZ, 1.0) == Thinning()
    thin = stream_thinning(DEFAULT_RATES_HZ, 60.0)
    assert thin.protected == 1.0 and thin.others > 1.0
    assert all(DEFAULT_RATES_HZ[m] / thin.of(m) >= 10.0 for m in PROTECTED)

    def wall(t: Thinning) -> float:   # messages a wall second, NAMED_VALUE_FLOAT once per name sent
        nvf = DEFAULT_RATES_HZ[PROTECTED[1]]
        rest = sum(r / t.of(m) for m, r in DEFAULT_RATES_HZ.items())
        return 60.0 * (rest + nvf * (TRUTH_NAMES - 1) / t.others)

    assert wall(thin) <= STREAM_BUDGET_HZ * (1 + 1e-9)
    tight = stream_thinning(DEFAULT_RATES_HZ, 60.0, 600.0)   # the protected alone exceed 80 % of it
    assert tight.protected > 1.0 and wall(tight) <= 600.0 * (1 + 1e-9)


def test_yaw_rate_is_limited():
    s = State(0.0, 0.0, 10.0, on_ground=False)
    s = step(MAVIC, s, Setpoint(yaw=math.pi * 0.9), (0.0, 0.0), DT)
    assert abs(s.yaw_rate) <= math.radians(MAVIC.max_yaw_rate_dps) + 1e-9


def test_hover_power_matches_profile_and_energy_integrates():
    s = State(0.0, 0.0, 10.0, on_ground=False, thrust_n=MAVIC.mass_kg * GRAVITY)
    battery = full_battery(MAVIC)
    for _ in range(int(60 / DT)):
        s = step(MAVIC, s, Setpoint(), (0.0, 0.0), DT)
        p = electrical_power(MAVIC, thrust_n=s.thrust_n, airspeed_h=0.0, climb_ms=s.v_up)
        battery = discharge(MAVIC, battery, p, DT)
    assert s.thrust_n == pytest.approx(MAVIC.mass_kg * GRAVITY, rel=1e-3)
    assert p == pytest.approx(hover_power(MAVIC), rel=1e-3)
    assert 130.0 < hover_power(MAVIC) < 160.0
    # Cells deliver a little more than the terminals (I^2 R loss).
    assert hover_power(MAVIC) * 60 < battery.consumed_j < hover_power(MAVIC) * 60 * 1.03


def test_energy_model_terms():
    weight = MAVIC.mass_kg * GRAVITY
    hover = hover_power(MAVIC)
    assert electrical_power(MAVIC, thrust_n=weight, airspeed_h=0, climb_ms=3.0) > hover + 20
    assert electrical_power(MAVIC, thrust_n=weight, airspeed_h=0, climb_ms=-2.0) < hover
    cruise = electrical_power(MAVIC, thrust_n=weight, airspeed_h=5.0, climb_ms=0)
    fast = electrical_power(MAVIC, thrust_n=weight, airspeed_h=18.0, climb_ms=0)
    assert cruise < hover < fast           # induced power falls, parasite rises with airspeed
    assert hover_power(MAVIC, payload_kg=0.2) > hover


def test_battery_voltage_sags_under_load_and_falls_with_charge():
    full = full_battery(MAVIC)
    light = discharge(MAVIC, full, 50.0, 1.0)
    heavy = discharge(MAVIC, full, 400.0, 1.0)
    assert heavy.voltage_v < light.voltage_v < open_circuit_voltage(MAVIC, 1.0)
    assert heavy.current_a == pytest.approx(400.0 / heavy.voltage_v)
    assert open_circuit_voltage(MAVIC, 0.2) < open_circuit_voltage(MAVIC, 0.8)
    assert full.with_state_of_charge(0.3).state_of_charge == pytest.approx(0.3)


def _survey(config):
    points = []
    for k in range(10):
        xs = (0.0, 150.0) if k % 2 == 0 else (150.0, 0.0)
        points += [(xs[0], 12.0 * k, 33.0), (xs[1], 12.0 * k, 33.0)]
    return fly_mission(config, local_waypoints(config, points))


def test_mavic_survey_drains_like_table_5_3():
    """A seed-like survey (33 m AGL transects, light wind) draws the ~135 W mean that
    Table 5.3's battery figures imply; the implied drain for each flight time is within
    3 points of the seed's."""
    summary = _survey(SimConfig(home_amsl_m=126.9, wind=Wind(3.0, 270.0, 1.0)))
    assert len(summary.reached) == 21
    assert 128.0 < summary.mean_power_w < 142.0
    for seconds, used in TABLE_5_3.items():
        predicted = summary.mean_power_w * seconds / (MAVIC.battery_capacity_wh * 3600) * 100
        assert abs(predicted - used) <= 3.0, (seconds, predicted, used)


def test_wind_costs_energy_and_gusts_are_seeded():
    calm = _survey(SimConfig())
    windy = _survey(SimConfig(wind=Wind(8.0, 270.0, 3.0), seed=1))
    assert windy.energy_j > calm.energy_j * 1.02
    assert windy.duration_s >= calm.duration_s - 1.0
    a = [step_wind(Wind(5, 0, 2), WindState(), 0.1, random.Random(7)) for _ in range(3)]
    b = step_wind(Wind(5, 0, 2), WindState(), 0.1, random.Random(8))
    assert a[0] == a[1] == a[2] != b


def test_mission_ends_with_rtl_landing_at_home_and_disarm():
    config = SimConfig()
    summary = fly_mission(config, local_waypoints(config, [(0, 60, 25), (60, 60, 30), (60, 0, 25)]))
    assert [seq for seq, _ in summary.reached] == [0, 1, 2, 3]
    assert "Landing detected" in summary.texts and "Disarmed by landing" in summary.texts
    assert math.hypot(summary.landed_at[0], summary.landed_at[1]) < 1.0
    assert summary.landed_at[2] == 0.0


def test_takeoff_hold_and_land_items():
    """NAV_TAKEOFF (relative frame), a waypoint with a 5 s hold, NAV_LAND at a point."""
    config = SimConfig()
    frame = Autopilot(config).frame
    wp_lat, wp_lon, _ = frame.to_geodetic(0.0, 30.0, 0.0)
    land_lat, land_lon, _ = frame.to_geodetic(30.0, 30.0, 0.0)
    items = (
        MissionItem(0, 3, 22, 1, 1, 0.0, 0.0, 0.0, math.nan, 0, 0, 15.0),
        MissionItem(1, 3, 16, 0, 1, 5.0, 1.0, 0.0, math.nan, round(wp_lat * 1e7), round(wp_lon * 1e7), 15.0),
        MissionItem(2, 3, 21, 0, 1, 0.0, 0.0, 0.0, math.nan, round(land_lat * 1e7), round(land_lon * 1e7), 0.0),
    )
    summary = fly_mission(config, items)
    times = dict(summary.reached)
    assert list(times) == [0, 1, 2]
    assert times[2] - times[1] > 5.0 + 30.0 / 5.0 + 15.0 / MAVIC.max_descent_ms
    assert math.dist(summary.landed_at, (30.0, 30.0, 0.0)) < 1.0
    assert "Mission finished" in summary.texts


def test_battery_low_fault_triggers_return():
    config = SimConfig(faults=(Fault("battery_low", at_s=3.0),))
    summary = fly_mission(config, local_waypoints(config, [(0, 40, 20), (40, 40, 20)]))
    assert "Critical battery level! Executing RTL" in summary.texts
    assert summary.reached == ()   # returned before the first waypoint
    assert math.hypot(summary.landed_at[0], summary.landed_at[1]) < 1.0


def test_motor_failure_crashes():
    config = SimConfig(faults=(Fault("motor_failure", at_s=25.0),))
    summary = fly_mission(config, local_waypoints(config, [(0, 200, 40)]))
    assert any(t.startswith("Motor failure") for t in summary.texts)
    assert any(t.startswith("Crash detected") for t in summary.texts)


def test_gps_loss_in_flight_lands_in_place():
    config = SimConfig(faults=(Fault("gps_loss", at_s=25.0),))
    summary = fly_mission(config, local_waypoints(config, [(0, 300, 30)]))
    assert "Failsafe activated: no global position, landing" in summary.texts
    assert math.hypot(summary.landed_at[0], summary.landed_at[1]) > 20.0


def test_position_estimate_drifts_without_gps_and_resets_with_it():
    config = SimConfig(faults=(Fault("gps_loss", at_s=0.0, duration_s=20.0),))
    ap = Autopilot(config)
    for _ in range(int(10 / DT)):
        ap.step(DT)
    drift = math.hypot(*ap.nav_error)
    assert 2.0 < drift < 4.0              # ~0.3 m/s for 10 s
    assert ap.estimated_position != ap.position
    ap.command_arm(True, force=True)      # starts the fault clock; fix returns at 20 s
    for _ in range(int(21 / DT)):
        ap.step(DT)
    assert ap.gps_ok and ap.nav_error == (0.0, 0.0)
    assert any(e.text == "GPS fix regained" for e in ap.events)


def test_local_frame_round_trip():
    frame = LocalFrame(47.5172, -121.8062, 126.9)
    lat, lon, alt = frame.to_geodetic(120.0, -80.0, 40.0)
    assert frame.to_local(lat, lon, alt) == pytest.approx((120.0, -80.0, 40.0), abs=1e-6)
    # ~111.2 km per degree of latitude there
    assert (lat - 47.5172) * 111_200 == pytest.approx(-80.0, rel=0.01)


def test_config_parsing_and_round_trip():
    fault = parse_fault("battery_low@120:value=20")
    assert fault == Fault("battery_low", 120.0, None, 20.0)
    assert parse_wind("8@270~3") == Wind(8.0, 270.0, 3.0)
    config = SimConfig(home_lat_deg=47.5172, home_lon_deg=-121.8062, home_amsl_m=126.9, port=14600,
                       speedup=20.0, wind=Wind(8, 270, 2), faults=(fault, Fault("gps_loss", 5.0, 10.0)), seed=3)
    assert parse_config(to_argv(config)) == config
    # A southern, western home (New Zealand's pycrown stand is at -41 degrees) starts with "-".
    south = replace(config, home_lat_deg=-41.2, home_lon_deg=-175.3)
    assert parse_config(to_argv(south)) == south


@pytest.mark.parametrize("text, word", [
    ("battery_low", "KIND@AT_S"), ("bogus@3", "bogus"), ("gps_loss@x", "not a number"),
    ("gps_loss@3:speed=2", "speed"), ("battery_low@3:value=150", "value"),
])
def test_bad_fault_is_named(text, word):
    with pytest.raises(SimConfigError, match=word):
        parse_fault(text)


def test_cli_rejects_bad_option_by_name():
    run = subprocess.run([sys.executable, "-m", "flighttest.sim", "--fault", "meteor@3"],
                         capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert "meteor" in run.stderr and "Traceback" not in run.stderr


def test_bad_config_is_named():
    with pytest.raises(SimConfigError, match="vehicle"):
        SimConfig(vehicle="x8")
    with pytest.raises(SimConfigError, match="speedup"):
        SimConfig(speedup=0.0)
    with pytest.raises(SimConfigError, match="wind"):
        parse_wind("fast@north")


@pytest.mark.parametrize("east, up, expected", [
    (50.0, 10.0, 30.0),   # far from home, low: climb to RTL_RETURN_ALT (30 m, PX4's multicopter default)
    (50.0, 45.0, 45.0),   # far and higher already: return at the current altitude
    (8.0, 2.0, 8.0),      # inside RTL_MIN_DIST: the 45° cone asks only distance / tan 45° = 8 m
    (5.0, 1.0, 5.0),      # the cone, still above twice NAV_ACC_RAD (4 m)
    (1.5, 0.5, 3.0),      # within NAV_ACC_RAD of home: twice the distance
])
def test_return_altitude_follows_px4s_cone(east, up, expected):
    ap = Autopilot(SimConfig())
    ap.params["NAV_ACC_RAD"] = Param(2.0)   # PX4's is 10 m; 2 m shows each branch
    ap.state = replace(ap.state, east=east, up=up)
    assert ap.return_altitude(math.hypot(east, 0.0)) == pytest.approx(expected)
