"""Multirotor point-mass dynamics with a velocity controller.

The vehicle tracks a velocity setpoint under horizontal and vertical acceleration
limits, a tilt limit and a thrust limit; air drag acts on the velocity relative to the
wind, and the controller compensates it only through a lagged wind estimate, so gusts
push the vehicle off its path and headwind above the airspeed limit slows it. Roll and
pitch follow from the thrust direction, yaw is rate-limited. The thrust magnitude feeds
the energy model (`flighttest.sim.energy`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .config import VehicleProfile
from .energy import AIR_DENSITY, GRAVITY

VELOCITY_TAU_S = 0.35      # velocity loop time constant
YAW_TAU_S = 0.3
WIND_ESTIMATE_TAU_S = 2.0  # how fast the controller learns the wind
MAX_TILT_RAD = math.radians(35.0)
TUMBLE_YAW_RATE = 4.0      # rad/s: an airframe that lost a motor spins


@dataclass(frozen=True)
class State:
    east: float = 0.0
    north: float = 0.0
    up: float = 0.0
    v_east: float = 0.0
    v_north: float = 0.0
    v_up: float = 0.0
    yaw: float = 0.0           # rad, compass (0 north, clockwise positive)
    yaw_rate: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    thrust_n: float = 0.0
    on_ground: bool = True
    wind_est_east: float = 0.0
    wind_est_north: float = 0.0

    @property
    def ground_speed(self) -> float:
        return math.hypot(self.v_east, self.v_north)


@dataclass(frozen=True)
class Setpoint:
    v_east: float = 0.0
    v_north: float = 0.0
    v_up: float = 0.0
    yaw: float | None = None        # None keeps the heading
    thrust_fraction: float = 1.0    # of the profile's maximum thrust (motor failure < 1)
    controlled: bool = True         # False: thrust straight up, no attitude control
    idle: bool = False              # motors at idle on the ground (disarmed or landed)
    # An acceleration demand (east, north, up; gravity excluded) from a position
    # controller (`flighttest.sim.px4_control`): the airframe tilts and throttles to give
    # exactly that, within its tilt limit, and drag acts on top (the velocity fields are
    # then ignored).
    accel: tuple[float, float, float] | None = None
    max_tilt_rad: float = MAX_TILT_RAD


def wrap_pi(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _clamp_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(x, y)
    if norm > limit > 0.0:
        return x * limit / norm, y * limit / norm
    return x, y


def step(profile: VehicleProfile, s: State, sp: Setpoint, air: tuple[float, float], dt: float, *,
         ground_up: float = 0.0, disturbance: tuple[float, float] = (0.0, 0.0)) -> State:
    """Advance the vehicle by `dt` seconds under setpoint `sp` in air moving at `air`
    (east, north m/s), over ground at height `ground_up` (m, in the frame's up: 0 is
    flat ground at home; a terrain's ground differs). `disturbance`: a horizontal
    acceleration (east, north, m/s^2) the controller does not know of (`Wander`)."""
    m = profile.mass_kg
    weight = m * GRAVITY
    if sp.idle and s.on_ground:
        return replace(s, v_east=0.0, v_north=0.0, v_up=0.0, roll=0.0, pitch=0.0,
                       yaw_rate=0.0, thrust_n=0.0, up=ground_up)
    if sp.idle:   # motors stopped in the air: it falls
        sp = Setpoint(controlled=False, thrust_fraction=0.0)

    k = min(1.0, dt / WIND_ESTIMATE_TAU_S)
    est_e = s.wind_est_east + (air[0] - s.wind_est_east) * k
    est_n = s.wind_est_north + (air[1] - s.wind_est_north) * k
    half_rho_cda = 0.5 * AIR_DENSITY * profile.drag_area_m2

    linear = profile.linear_drag_ns_m

    def drag(wind_e: float, wind_n: float) -> tuple[float, float, float]:
        re, rn, ru = s.v_east - wind_e, s.v_north - wind_n, s.v_up
        speed = math.sqrt(re * re + rn * rn + ru * ru)
        k = half_rho_cda * speed + linear
        return -k * re, -k * rn, -k * ru

    actual = drag(air[0], air[1])
    t_max = profile.max_thrust_to_weight * weight * sp.thrust_fraction
    if sp.controlled and sp.accel is not None:
        # The controller's demand, drag unknown to it (its integrator learns that).
        t_e, t_n = m * sp.accel[0], m * sp.accel[1]
        t_u = max(0.1 * weight, m * (sp.accel[2] + GRAVITY))
        t_e, t_n = _clamp_norm(t_e, t_n, math.tan(sp.max_tilt_rad) * t_u)
    elif sp.controlled:
        expected = drag(est_e, est_n)
        # Headwind beyond the tilt budget: cap the air-relative speed command.
        cmd_e, cmd_n = sp.v_east - est_e, sp.v_north - est_n
        cmd_e, cmd_n = _clamp_norm(cmd_e, cmd_n, profile.max_airspeed_ms)
        cmd_e, cmd_n = cmd_e + est_e, cmd_n + est_n
        a_e, a_n = _clamp_norm((cmd_e - s.v_east) / VELOCITY_TAU_S,
                               (cmd_n - s.v_north) / VELOCITY_TAU_S, profile.max_accel_ms2)
        a_u = max(-profile.max_vert_accel_ms2,
                  min(profile.max_vert_accel_ms2, (sp.v_up - s.v_up) / VELOCITY_TAU_S))
        t_e = m * a_e - expected[0]
        t_n = m * a_n - expected[1]
        t_u = max(0.1 * weight, m * (a_u + GRAVITY) - expected[2])
        t_e, t_n = _clamp_norm(t_e, t_n, math.tan(MAX_TILT_RAD) * t_u)
    else:
        t_e, t_n, t_u = 0.0, 0.0, t_max
    thrust = math.sqrt(t_e * t_e + t_n * t_n + t_u * t_u)
    if thrust > t_max:
        scale = t_max / thrust
        t_e, t_n, t_u, thrust = t_e * scale, t_n * scale, t_u * scale, t_max

    acc_e = (t_e + actual[0]) / m + disturbance[0]
    acc_n = (t_n + actual[1]) / m + disturbance[1]
    acc_u = (t_u + actual[2]) / m - GRAVITY
    v_e, v_n, v_u = s.v_east + acc_e * dt, s.v_north + acc_n * dt, s.v_up + acc_u * dt
    east, north, up = s.east + v_e * dt, s.north + v_n * dt, s.up + v_u * dt
    on_ground = False
    if up <= ground_up:
        up, on_ground = ground_up, True
        v_u = max(v_u, 0.0)
        if v_u == 0.0:
            v_e = v_n = 0.0

    if not sp.controlled:
        yaw_rate = TUMBLE_YAW_RATE
    elif sp.yaw is None:
        yaw_rate = 0.0
    else:
        limit = math.radians(profile.max_yaw_rate_dps)
        yaw_rate = max(-limit, min(limit, wrap_pi(sp.yaw - s.yaw) / YAW_TAU_S))
    yaw = wrap_pi(s.yaw + yaw_rate * dt)

    # Tilt from the thrust direction, expressed in the heading frame.
    forward = t_e * math.sin(yaw) + t_n * math.cos(yaw)
    right = t_e * math.cos(yaw) - t_n * math.sin(yaw)
    pitch = -math.atan2(forward, t_u)
    roll = math.atan2(right, t_u)
    return State(east, north, up, v_e, v_n, v_u, yaw, yaw_rate, roll, pitch, thrust,
                 on_ground, est_e, est_n)
