"""Jerk-limited trajectory primitives: the maths PX4's automatic modes build on.

A virtual trajectory runs ahead of the vehicle; each axis of it tracks a velocity target
with bounded jerk and acceleration (a minimum-time "S-curve": jerk up, constant
acceleration, jerk down), and the axes of one move are synchronised so that they finish
together and a straight leg stays straight. The vehicle's position controller then
follows that trajectory. Written after the behaviour of PX4's motion-planning library
(VelocitySmoothing, TrajMath); these are our own closed forms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

SETTLED_VEL = 1e-4       # m/s: an axis this close to its target velocity is on it


@dataclass(frozen=True)
class Axis:
    """One axis of the virtual trajectory."""

    pos: float
    vel: float = 0.0
    acc: float = 0.0


@dataclass(frozen=True)
class AxisLimits:
    jerk: float      # m/s^3
    accel: float     # m/s^2


def settle_time(axis: Axis, v_target: float, limits: AxisLimits) -> float:
    """Shortest time for the axis to reach `v_target` at zero acceleration (the
    acceleration it already has counts: it must first ramp that away)."""
    j, a_max = limits.jerk, limits.accel
    ramp = axis.acc * abs(axis.acc) / (2.0 * j)        # velocity gained by ramping acc to 0
    dv = v_target - axis.vel - ramp
    t_ramp_out = abs(axis.acc) / j
    dv = abs(dv)
    if dv < SETTLED_VEL:
        return t_ramp_out
    if dv >= a_max * a_max / j:                       # reaches the acceleration limit
        return t_ramp_out + dv / a_max + a_max / j
    return t_ramp_out + 2.0 * math.sqrt(dv / j)


def step_axis(axis: Axis, v_target: float, limits: AxisLimits, dt: float) -> Axis:
    """Advance one axis by `dt` toward `v_target` under its jerk and acceleration limits.

    Bang-bang in jerk, except on the final ramp-down, where the jerk is the one that
    brings the acceleration to zero exactly as the velocity reaches the target (no
    chattering around it)."""
    j, a_max = limits.jerk, limits.accel
    a, v = axis.acc, axis.vel
    dv = v_target - v
    if abs(dv) < SETTLED_VEL and abs(a) <= j * dt:
        return Axis(axis.pos + v_target * dt, v_target, 0.0)
    ramp = a * abs(a) / (2.0 * j)
    if a * dv > 0.0 and abs(ramp) >= abs(dv):
        # Ramp-down: the acceleration must reach 0 as the velocity reaches the target.
        jerk = -a * a / (2.0 * dv)
        jerk = max(-2.0 * j, min(2.0 * j, jerk))
        a_new = a + jerk * dt
        if a_new * a <= 0.0:
            a_new = 0.0
    else:
        direction = 1.0 if dv - ramp > 0.0 else -1.0
        a_new = max(-a_max, min(a_max, a + direction * j * dt))
    v_new = v + 0.5 * (a + a_new) * dt
    if (v_new - v_target) * (v - v_target) < 0.0 and abs(a_new) <= j * dt:
        v_new, a_new = v_target, 0.0     # crossed the target within the step
    pos = axis.pos + 0.5 * (v + v_new) * dt
    return Axis(pos, v_new, a_new)


def step_synchronised(axes: tuple[Axis, ...], targets: tuple[float, ...],
                      limits: tuple[AxisLimits, ...], dts: tuple[float, ...]) -> tuple[Axis, ...]:
    """Advance several axes so that they reach their targets together: each faster axis
    is time-scaled (acceleration by k, jerk by k^2, k = its own time / the slowest one's),
    which keeps a move from rest a straight line. Each axis advances by its own `dts`
    entry (a lagging vehicle slows the horizontal clock alone)."""
    times = [settle_time(a, v, lim) for a, v, lim in zip(axes, targets, limits)]
    slowest = max(times)
    out = []
    for axis, v, lim, t, dt in zip(axes, targets, limits, times, dts):
        k = t / slowest if slowest > 1e-6 else 1.0
        k = max(k, 0.05)       # an axis that is nearly settled keeps some authority
        out.append(step_axis(axis, v, AxisLimits(lim.jerk * k * k, lim.accel * k), dt))
    return tuple(out)


def max_speed_from_distance(jerk: float, accel: float, distance: float, final_speed: float) -> float:
    """Highest speed from which a jerk-limited braking reaches `final_speed` within
    `distance`: the positive root of v^2 + (4 a^2 / j) v - (2 a d + v_f^2) = 0 (a
    conservative bound that counts the acceleration ramp at both ends)."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance, 0.0) - final_speed * final_speed
    speed = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return max(speed, final_speed)


def max_speed_in_turn(alpha: float, accel: float, radius: float) -> float:
    """Speed at a waypoint whose incoming and outgoing legs meet at angle `alpha`
    (pi: straight on, 0: reversal): a circle tangent to both legs inside the acceptance
    radius, flown at centripetal acceleration `accel`: v = sqrt(a R tan(alpha / 2))."""
    return math.sqrt(max(accel * radius * math.tan(alpha / 2.0), 0.0))
