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


@dataclass(frozen=True)
class MoveProfile:
    """A planned rest-to-rest move of `length` metres along one line: the S-curve
    ArduCopter's waypoint navigation plans for each leg. Speeding up is a positive jerk
    pulse, (constant acceleration), a negative pulse; then cruise and the mirror image to
    a stop. Each jerk pulse ramps its jerk up and down over `t_snap` (snap-limited,
    linear ramps here), holding it in between. `phases` holds (start time, duration,
    snap, position, velocity, acceleration, jerk at the start)."""

    length: float
    speed: float                    # the cruise speed reached (<= the limit on short moves)
    t_accel_phase: float            # duration of speeding up (and of stopping)
    t_cruise: float
    phases: tuple[tuple[float, float, float, float, float, float, float], ...]

    @property
    def duration(self) -> float:
        return 2.0 * self.t_accel_phase + self.t_cruise

    @property
    def time_accel_end(self) -> float:
        return self.t_accel_phase

    @property
    def time_decel_start(self) -> float:
        return self.t_accel_phase + self.t_cruise

    def at(self, t: float) -> tuple[float, float, float]:
        """(position, velocity, acceleration) along the move at time t (clamped to it)."""
        if t <= 0.0 or not self.phases:
            return (0.0, 0.0, 0.0) if t <= 0.0 or self.length <= 0.0 else (self.length, 0.0, 0.0)
        for start, span, snap, p, v, a, j in self.phases:
            if t < start + span:
                return _advance(p, v, a, j, snap, t - start)[:3]
        return self.length, 0.0, 0.0


def _advance(p: float, v: float, a: float, j: float, snap: float, dt: float):
    """Position, velocity, acceleration and jerk after dt at constant snap."""
    return (p + v * dt + a * dt ** 2 / 2.0 + j * dt ** 3 / 6.0 + snap * dt ** 4 / 24.0,
            v + a * dt + j * dt ** 2 / 2.0 + snap * dt ** 3 / 6.0,
            a + j * dt + snap * dt ** 2 / 2.0, j + snap * dt)


def _speed_up(speed: float, accel: float, jerk: float, t_snap: float):
    """How a rest-to-`speed` speed-up is shaped: (peak acceleration, jerk, jerk hold per
    pulse, constant-acceleration time, duration). The velocity gained by two pulses of
    peak a is a (t_snap + a / jerk)."""
    peak = jerk * (-t_snap + math.sqrt(t_snap * t_snap + 4.0 * speed / jerk)) / 2.0
    if peak >= accel:
        peak, hold = accel, (speed - accel * (t_snap + accel / jerk)) / accel
    else:
        hold = 0.0
    if t_snap > 0.0 and peak < jerk * t_snap:       # too small a change to reach full jerk:
        peak = speed / (2.0 * t_snap)                # triangular jerk pulses
        jerk, hold = peak / t_snap, 0.0
    t_jerk = max(peak / jerk - t_snap, 0.0)
    return peak, jerk, t_jerk, max(hold, 0.0), 2.0 * (2.0 * t_snap + t_jerk) + max(hold, 0.0)


def plan_move(length: float, speed: float, accel: float, jerk: float, snap: float = math.inf) -> MoveProfile:
    """The fastest rest-to-rest move over `length` within the limits (a shorter move
    peaks below `speed`: the speed is found so that speeding up and stopping fill it).
    `snap` limits how fast the jerk changes: each ramp takes jerk * pi / (2 snap), the
    time ArduCopter's S-curve gives its raised-cosine jerk edges."""
    if length <= 1e-6 or speed <= 0.0 or accel <= 0.0 or jerk <= 0.0:
        return MoveProfile(max(length, 0.0), 0.0, 0.0, 0.0, ())
    t_snap = 0.0
    if math.isfinite(snap) and snap > 0:
        # A short or slow move shortens its jerk edges (and so its jerk), as ArduCopter's
        # S-curve does: even a centimetre takes about a second.
        t_snap = min(jerk * math.pi / (2.0 * snap), (length * math.pi / (8.0 * snap)) ** 0.25,
                     (speed * math.pi / (4.0 * snap)) ** (1.0 / 3.0), math.sqrt(accel * math.pi / (2.0 * snap)))
        jerk = min(jerk, 2.0 * snap * t_snap / math.pi)
    distance = lambda v: v * _speed_up(v, accel, jerk, t_snap)[4] / 2.0   # point-symmetric speed-up
    if 2.0 * distance(speed) > length:
        low, high = 0.0, speed
        for _ in range(60):
            mid = 0.5 * (low + high)
            low, high = (low, mid) if 2.0 * distance(mid) > length else (mid, high)
        speed = low
    peak, j, t_jerk, hold, t_phase = _speed_up(speed, accel, jerk, t_snap)
    t_cruise = max(0.0, (length - 2.0 * distance(speed)) / speed) if speed > 0 else 0.0
    s = j / t_snap if t_snap > 0 else 0.0

    def pulse(sign: float):
        if t_snap > 0:
            return [(t_snap, sign * s, None), (t_jerk, 0.0, None), (t_snap, -sign * s, None)]
        return [(t_jerk, 0.0, sign * j), (0.0, 0.0, 0.0)]   # a jerk step (no snap limit)

    pattern = (pulse(1) + [(hold, 0.0, None)] + pulse(-1) + [(t_cruise, 0.0, None)]
               + pulse(-1) + [(hold, 0.0, None)] + pulse(1))
    phases, t, state = [], 0.0, (0.0, 0.0, 0.0, 0.0)
    for span, snap_value, jerk_step in pattern:
        if jerk_step is not None:
            state = (*state[:3], jerk_step)
        if span <= 0.0:
            continue
        phases.append((t, span, snap_value, *state))
        state = _advance(*state, snap_value, span)
        t += span
    return MoveProfile(length, speed, t_phase, t_cruise, tuple(phases))
