"""What a sortie costs: the time a multirotor takes to fly it as PX4 flies a mission,
and the energy its battery gives for it under the vehicle's energy model
(planner/vehicle/energy.py, the model the embedded SITL's battery runs on).

Eq. B.4 of the seed budgets a sortie as t_k = 2 h_k / v_h + d_k / v_s < T_max. This
module generalises it to what the battery pays, leg by leg:
- the takeoff climb at home, at MPC_TKO_SPEED below MPC_LAND_ALT1 and the climb speed
  above (PX4's takeoff), after the motors spool up;
- each straight leg, its horizontal part at the leg's speed (transit v_h to the first
  viewpoint, survey v_s between viewpoints) and its vertical part at the climb or
  descent speed, run side by side as PX4 does, plus the time to brake to a stop and
  accelerate again (jerk-limited) and to turn towards the next leg;
- the stop at each waypoint (its hold);
- the return (RTL: up to RTL_RETURN_ALT first if lower, straight back at v_h) and the
  landing descent: the descent speed above MPC_LAND_ALT1, easing to MPC_LAND_SPEED at
  MPC_LAND_ALT2, that speed below, then the land detector and the disarm delay.
Power on a leg is the energy model's for steady flight at its speed (thrust balancing
weight and drag), plus what the climb costs per metre; a descent is charged as level
flight (it recovers little, and the budget should not count on it). The cells give
more than the terminals take (the pack's resistance), counted at the landing reserve's
state of charge, where the voltage sags most.

The PX4 values are PX4's multicopter defaults, which the embedded SITL's PX4 persona
uses (flighttest/sim/params.py); the vehicle's own limits come from its profile.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..mission.mission import Mission
from ..vehicle.energy import AIR_DENSITY, GRAVITY, electrical_power, open_circuit_voltage
from ..vehicle.vehicle import VehicleProfile

TAKEOFF_SPEED_MS = 1.5      # MPC_TKO_SPEED
SLOW_ALT_M = 10.0           # MPC_LAND_ALT1: below it takeoff and landing go slowly
LAND_SLOW_ALT_M = 5.0       # MPC_LAND_ALT2: landing at MPC_LAND_SPEED below it
RTL_RETURN_ALT_M = 30.0     # RTL_RETURN_ALT (rc.mc_defaults)
SPOOLUP_S = 1.0 + 3.0       # COM_SPOOLUP_TIME, then MPC_TKO_RAMP_T of the takeoff ramp
LANDED_S = 1.0 + 2.0        # the land detector's trigger time, then COM_DISARM_LAND
# A leg's turn where the next one is not known (a route arc): the mean heading change
# between legs in random directions.
TYPICAL_TURN_DEG = 90.0
ENERGY_MARGIN = 1.06


@dataclass(frozen=True)
class Cost:
    """Time (s), energy drawn from the cells (J) and 3D distance (m) of a flight or a
    part of one; costs add."""

    time_s: float = 0.0
    energy_j: float = 0.0
    distance_m: float = 0.0

    def __add__(self, other: "Cost") -> "Cost":
        return Cost(self.time_s + other.time_s, self.energy_j + other.energy_j, self.distance_m + other.distance_m)


@dataclass(frozen=True)
class FlightModel:
    """A vehicle flying at survey speed `cruise_ms` (v_s) and transit speed `transit_ms`
    (v_h) that must land with `reserve` of its battery left."""

    profile: VehicleProfile
    cruise_ms: float
    transit_ms: float
    reserve: float = 0.25
    # Energy counted beyond the model's own figure. Without it, missions of 21-367
    # waypoints flown in-process on the embedded SITL drew up to 1.05 of the model's
    # energy (px4-sih-quadx on a 21-waypoint Sec. 4.2 plan; tests/test_sorties.py
    # flies its sorties and bench/sorties.py measures the ratio).
    margin: float = ENERGY_MARGIN

    def __post_init__(self) -> None:
        for name in ("cruise_ms", "transit_ms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.5 <= value <= self.profile.max_speed_ms):
                raise ValueError(f"{name} must be within 0.5..{self.profile.max_speed_ms:g} m/s "
                                 f"(the {self.profile.name}'s limit), got {value!r}")
        if not (math.isfinite(self.reserve) and 0.0 <= self.reserve < 1.0):
            raise ValueError(f"reserve must be a fraction of the battery in [0, 1), got {self.reserve!r}")

    @property
    def capacity_j(self) -> float:
        return self.profile.battery_capacity_wh * 3600.0

    @property
    def usable_j(self) -> float:
        """What a sortie may draw and still land with the reserve."""
        return (1.0 - self.reserve) * self.capacity_j

    def power_w(self, speed_ms: float, climb_ms: float = 0.0) -> float:
        """Electrical power in steady flight at `speed_ms` horizontally, climbing at `climb_ms`."""
        p = self.profile
        weight = p.mass_kg * GRAVITY
        drag = 0.5 * AIR_DENSITY * p.drag_area_m2 * speed_ms**2 + p.linear_drag_ns_m * speed_ms
        return electrical_power(p, thrust_n=math.hypot(weight, drag), airspeed_h=speed_ms, climb_ms=climb_ms)

    def flying_j_per_s(self, speed_ms: float) -> float:
        """What level flight at `speed_ms` draws from the cells per second (at least hovering's)."""
        return self._draw(max(self.power_w(speed_ms), self.power_w(0.0)), 1.0)

    def cell_factor(self, power_w: float) -> float:
        """Energy the cells give per joule at the terminals: OCV / terminal voltage at
        `power_w`, at the reserve's state of charge (planner.vehicle.energy.discharge)."""
        ocv = open_circuit_voltage(self.profile, self.reserve)
        disc = ocv * ocv - 4.0 * power_w * self.profile.battery_resistance_ohm
        return 2.0 * ocv / (ocv + math.sqrt(max(disc, 0.0)))

    def _draw(self, power_w: float, seconds: float) -> float:
        return power_w * seconds * self.cell_factor(power_w) * self.margin

    def climb_j_per_m(self) -> float:
        """What climbing costs per metre beyond hovering: (P(climb) - P(hover)) / climb speed."""
        vz = self.profile.max_climb_ms
        return self._draw(self.power_w(0.0, vz), 1.0) / vz - self._draw(self.power_w(0.0), 1.0) / vz

    def hover(self, seconds: float) -> Cost:
        return Cost(seconds, self._draw(self.power_w(0.0), seconds))

    def vertical_time_s(self, dz):
        """Rest to rest through `dz` (m, a number or an array) at the climb or descent
        speed under the vertical acceleration limit and the jerk."""
        p = self.profile
        dz = np.asarray(dz, float)
        speed = np.where(dz > 0, p.max_climb_ms, p.max_descent_ms)
        t = rest_to_rest_s(np.abs(dz), speed, p.max_vert_accel_ms2, p.jerk_ms3)
        return float(t) if t.ndim == 0 else t

    def yaw_time_s(self, turn_deg: float) -> float:
        """Rest to rest through `turn_deg` under the yaw rate and yaw acceleration limits."""
        p = self.profile
        rate, accel, turn = p.max_yaw_rate_dps, p.max_yaw_accel_dps2, abs(turn_deg)
        return 2.0 * math.sqrt(turn / accel) if turn <= rate * rate / accel else turn / rate + rate / accel

    def legs(self, dxy, dz, speed_ms: float, turn_deg: float = TYPICAL_TURN_DEG) -> tuple[np.ndarray, np.ndarray]:
        """Time (s) and energy (J) of straight legs `dxy` (m) across and `dz` (m) up
        (arrays of one shape) flown at `speed_ms` from a stop to a stop, horizontal and
        vertical parts side by side, turning through `turn_deg` to face each on the way
        (PX4 accepts a waypoint only once its heading is reached, MIS_YAW_ERR)."""
        p = self.profile
        dxy, dz = np.asarray(dxy, float), np.asarray(dz, float)
        moves = dxy > 1e-9
        moving = rest_to_rest_s(dxy, speed_ms, p.max_accel_ms2, p.jerk_ms3)
        seconds = np.maximum(np.maximum(moving, self.vertical_time_s(dz)),
                             np.where(moves, self.yaw_time_s(turn_deg), 0.0))
        # Short legs are flown mostly below cruise speed, where a multirotor draws its hover power or more.
        hover = self.power_w(0.0)
        flying = max(self.power_w(speed_ms), hover)
        per_s = np.where(moves, self._draw(flying, 1.0), self._draw(hover, 1.0))
        return seconds, seconds * per_s + np.maximum(dz, 0.0) * self.climb_j_per_m()

    def leg(self, a, b, speed_ms: float, turn_deg: float = TYPICAL_TURN_DEG) -> Cost:
        """One leg from `a` to `b` (x, y, up in m), as `legs` flies it."""
        dxy, dz = math.hypot(b[0] - a[0], b[1] - a[1]), b[2] - a[2]
        seconds, energy = self.legs(dxy, dz, speed_ms, turn_deg)
        return Cost(float(seconds), float(energy), math.hypot(dxy, dz))

    def takeoff(self, height_m: float) -> Cost:
        """Spool-up and the climb from the ground to `height_m` above home."""
        slow = min(height_m, SLOW_ALT_M)
        t_slow, t_fast = slow / TAKEOFF_SPEED_MS, max(height_m - slow, 0.0) / self.profile.max_climb_ms
        energy = (self._draw(self.power_w(0.0, TAKEOFF_SPEED_MS), t_slow)
                  + self._draw(self.power_w(0.0, self.profile.max_climb_ms), t_fast))
        return self.hover(SPOOLUP_S) + Cost(t_slow + t_fast, energy, height_m)

    def landing(self, height_m: float) -> Cost:
        """The descent from `height_m` above home to the ground, and the landed wait."""
        fast, slow = self.profile.max_descent_ms, self.profile.land_speed_ms
        h = max(height_m, 0.0)
        t = max(h - SLOW_ALT_M, 0.0) / fast
        eased = max(min(h, SLOW_ALT_M) - LAND_SLOW_ALT_M, 0.0)   # speed falls linearly from fast to slow
        span = SLOW_ALT_M - LAND_SLOW_ALT_M
        if eased > 0:
            top = slow + (fast - slow) * eased / span
            t += span / (fast - slow) * math.log(top / slow) if fast > slow else eased / slow
        t += min(h, LAND_SLOW_ALT_M) / slow
        return self.hover(t + LANDED_S) + Cost(0.0, 0.0, h)

    def outbound(self, home, takeoff_m: float, first) -> Cost:
        """Take off at `home` (x, y, up of its ground) to `takeoff_m` above it, then the
        transit to the first waypoint `first`."""
        top = (home[0], home[1], home[2] + takeoff_m)
        return self.takeoff(takeoff_m) + self.leg(top, first, self.transit_ms)

    def inbound(self, last, home) -> Cost:
        """RTL from the waypoint `last` to `home`: up to the return altitude if lower,
        back at transit speed, the landing descent."""
        up = max(last[2], home[2] + RTL_RETURN_ALT_M)
        climb = self.leg(last, (last[0], last[1], up), self.transit_ms)
        back = self.leg((last[0], last[1], up), (home[0], home[1], up), self.transit_ms)
        return climb + back + self.landing(up - home[2])

    def stop(self, hold_s: float) -> Cost:
        return self.hover(hold_s)

    def mission(self, mission: Mission) -> Cost:
        """The whole flight of a mission: takeoff, every waypoint and its hold, the
        return (RTL) or the landing below the last waypoint ("land"); each leg turning
        through the heading change from the leg before it."""
        home = self.mission_home(mission)
        points = self.mission_points(mission)
        if not len(points):
            return self.takeoff(mission.takeoff_alt_agl) + self.landing(mission.takeoff_alt_agl)
        cost = self.outbound(home, mission.takeoff_alt_agl, points[0]) + self.stop(mission.waypoints[0].hold_s)
        turns = turns_deg(points)
        for i in range(1, len(points)):
            cost += self.leg(points[i - 1], points[i], self.cruise_ms, turns[i]) + self.stop(mission.waypoints[i].hold_s)
        if mission.end == "land":
            return cost + self.landing(mission.waypoints[-1].z)
        return cost + self.inbound(points[-1], home)

    def battery_after(self, cost: Cost) -> float:
        """State of charge (0..1) at landing after drawing `cost` from a full battery."""
        return 1.0 - cost.energy_j / self.capacity_j

    @staticmethod
    def mission_home(mission: Mission) -> tuple[float, float, float]:
        x, y = mission.meta.get("launch_xy", (0.0, 0.0))
        return float(x), float(y), 0.0

    @staticmethod
    def mission_points(mission: Mission) -> np.ndarray:
        """(k, 3) waypoints as x, y and height above the launch point (AMSL difference)."""
        return np.array([[w.x, w.y, w.alt_amsl_m - mission.launch_amsl_m] for w in mission.waypoints],
                        dtype=float).reshape(-1, 3)

    def timeline(self, mission: Mission) -> tuple[np.ndarray, np.ndarray]:
        """Knot times (s from the start of the takeoff climb) and positions (x, y,
        height above home) along the mission as this model flies it, for sampling
        the planned trajectory in time (linear between knots)."""
        home = np.array(self.mission_home(mission))
        points = self.mission_points(mission)
        t = SPOOLUP_S
        times, where = [0.0, t], [home, home]

        def go(to: np.ndarray, seconds: float) -> None:
            nonlocal t
            t += seconds
            times.append(t)
            where.append(np.asarray(to, float))

        top = home + [0.0, 0.0, mission.takeoff_alt_agl]
        go(top, self.takeoff(mission.takeoff_alt_agl).time_s - SPOOLUP_S)
        previous, speed = top, self.transit_ms
        for p, w, turn in zip(points, mission.waypoints, turns_deg(points)):
            go(p, self.leg(previous, p, speed, turn).time_s)
            if w.hold_s > 0:
                go(p, w.hold_s)
            previous, speed = p, self.cruise_ms
        up = max(previous[2], RTL_RETURN_ALT_M)
        high = np.array([previous[0], previous[1], up])
        go(high, self.leg(previous, high, self.transit_ms).time_s)
        above = np.array([home[0], home[1], up])
        go(above, self.leg(high, above, self.transit_ms).time_s)
        go(home, self.landing(up).time_s - LANDED_S)
        return np.array(times), np.array(where)


def turns_deg(points: np.ndarray) -> np.ndarray:
    """(k,) heading change (deg, 0..180) onto the leg ending at each point from the leg
    before it (the first two: half a turn, the heading at takeoff being unknown)."""
    d = np.diff(np.asarray(points, float)[:, :2], axis=0)
    heading = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    turn = np.full(len(points), 180.0)
    if len(heading) > 1:
        turn[2:] = np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)
    return turn


def rest_to_rest_s(distance, speed, accel: float, jerk: float) -> np.ndarray:
    """Least time (s) to move `distance` (m, array) from rest to rest under a speed, an
    acceleration and a jerk limit (a symmetric S-curve, as PX4's jerk-limited
    trajectories fly): cruising where the move is long enough, else peaking below
    the speed limit, with or without reaching the acceleration limit."""
    d = np.asarray(distance, float)
    v = np.broadcast_to(np.asarray(speed, float), d.shape)
    ramp = accel / jerk                                     # time to build up the acceleration
    reaches_accel = v >= accel * ramp
    # Getting to speed v (and back to rest) takes t_v and covers v * t_v.
    t_v = np.where(reaches_accel, v / accel + ramp, 2.0 * np.sqrt(v / jerk))
    cruise = d >= v * t_v
    # Too short to cruise: the peak speed below v, first with the acceleration limit reached ...
    peak = (-accel * ramp + np.sqrt((accel * ramp) ** 2 + 4.0 * accel * d)) / 2.0
    with_accel = 2.0 * (peak / accel + ramp)
    # ... else a pure jerk profile: d = 2 j t^3 each half, four jerk phases in all.
    jerk_only = 4.0 * np.cbrt(d / (2.0 * jerk))
    short = np.where(peak >= accel * ramp, with_accel, jerk_only)
    t = np.where(cruise, d / np.maximum(v, 1e-9) + t_v, short)
    return np.where(d > 1e-9, t, 0.0)


def predicted_flight(mission: Mission, profile: VehicleProfile, reserve: float = 0.25) -> dict:
    """The flight of `mission` as `profile`'s energy model and PX4's mission timing
    predict it (what the sorties are budgeted by), and whether it lands with `reserve`
    of the battery: `plan` prints it, `fly` warns before arming where it does not."""
    try:
        model = FlightModel(profile, mission.cruise_speed_ms, mission.cruise_speed_ms, reserve)
    except ValueError as exc:   # a speed beyond what the vehicle flies: no prediction, and why
        return {"vehicle": profile.name, "unavailable": str(exc)}
    cost = model.mission(mission)
    left = model.battery_after(cost)
    return {"vehicle": profile.name, "time_s": cost.time_s, "distance_m": cost.distance_m,
            "energy_wh": cost.energy_j / 3600.0, "battery_at_landing": left, "reserve": reserve,
            "fits_one_battery": bool(left >= reserve)}
