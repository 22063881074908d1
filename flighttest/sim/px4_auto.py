"""PX4's automatic flight task for a multicopter, as a pure function.

Each control step PX4's auto modes (takeoff, mission, hold, return, land) hand the
position controller a point of a virtual trajectory instead of the waypoint itself:
- a velocity target points from the trajectory toward the current waypoint (or, while
  turning onto a leg, toward a look-ahead point on it), its size the fastest speed from
  which the vehicle can still brake — jerk- and acceleration-limited — to the speed it
  may have at the waypoint: zero where the mission stops (a hold, the last waypoint, a
  reversal), the corner speed sqrt(MPC_XY_TRAJ_P * MPC_ACC_HOR * R * tan(alpha / 2))
  where it flies on;
- the trajectory follows that target with bounded jerk (MPC_JERK_AUTO) and acceleration
  (MPC_ACC_HOR; MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX), its speed capped by the cruise
  speed and MPC_Z_V_AUTO_UP / _DN (MPC_TKO_SPEED and a ramp below MPC_LAND_ALT1 during
  takeoff);
- the trajectory's clock slows for a vehicle that lags behind it, stopping at
  MPC_XY_ERR_MAX (`time_stretch`; PX4 v1.16 and main differ in the vertical).

Coordinates are local east, north, up in metres (PX4 works in NED; the geometry is the
same). Written from the behaviour of PX4's FlightTaskAuto and PositionSmoothing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .smoothing import Axis, AxisLimits, max_speed_from_distance, max_speed_in_turn, step_synchronised

Vec3 = tuple[float, float, float]
TURN_COS = 0.98          # velocity and target direction further apart than ~11 deg: turning
L1_MIN_M = 5.0           # look-ahead distance on the leg while turning


@dataclass(frozen=True)
class AutoLimits:
    """The PX4 parameters one step needs, read from the parameter table each step."""

    cruise_ms: float            # MPC_XY_CRUISE or the mission's speed
    accel_xy: float             # MPC_ACC_HOR
    jerk: float                 # MPC_JERK_AUTO
    accel_up: float             # MPC_ACC_UP_MAX
    accel_down: float           # MPC_ACC_DOWN_MAX
    speed_up: float             # MPC_Z_V_AUTO_UP
    speed_down: float           # MPC_Z_V_AUTO_DN
    acceptance_m: float         # the waypoint's horizontal acceptance radius
    alt_acceptance_m: float     # NAV_MC_ALT_RAD
    traj_p: float               # MPC_XY_TRAJ_P: share of MPC_ACC_HOR used in turns
    err_max_xy: float           # MPC_XY_ERR_MAX
    # PX4 main of Aug 2026 (our reference recordings) sets the horizontal and vertical
    # speed of a leg independently, so a leg that also climbs or descends is flown
    # horizontal part first; later PX4 scales one 3D direction: a straight line.
    straight_legs: bool = False
    # How the lag slows the trajectory's clock (see `time_stretch`): v1.16 stretches all
    # three axes by the horizontal lag alone; main stretches z by its own vertical lag
    # (MPC_Z_ERR_MAX; 0: not at all).
    shared_stretch: bool = False
    err_max_z: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    """PX4's virtual trajectory: where the position controller is told to be."""

    x: Axis
    y: Axis
    z: Axis
    turn_speed_cap: float = math.inf    # the speed held through a turn

    @property
    def position(self) -> Vec3:
        return self.x.pos, self.y.pos, self.z.pos

    @property
    def velocity(self) -> Vec3:
        return self.x.vel, self.y.vel, self.z.vel

    @property
    def acceleration(self) -> Vec3:
        return self.x.acc, self.y.acc, self.z.acc


def start_trajectory(position: Vec3, velocity: Vec3 = (0.0, 0.0, 0.0)) -> Trajectory:
    """A trajectory that starts where the vehicle is, moving as it moves."""
    return Trajectory(*(Axis(p, v) for p, v in zip(position, velocity)))


def _unit(v: Vec3) -> Vec3:
    """v / |v|, or zero within 1e-5 m as PX4's Vector::unit_or_zero (src/lib/matrix/
    matrix/Vector.hpp): a trajectory converging on its target (its speed ~ 0.67 x the
    distance left) comes to rest exactly once within it, some 16 s after stopping."""
    n = math.sqrt(sum(c * c for c in v))
    return (0.0, 0.0, 0.0) if n <= 1e-5 else (v[0] / n, v[1] / n, v[2] / n)


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _xy_norm(v: Vec3) -> float:
    return math.hypot(v[0], v[1])


def _angle_at(target: Vec3, start: Vec3, following: Vec3, *, horizontal: bool) -> float:
    """Angle at `target` between the way back to `start` and the way on to `following`."""
    a, b = _sub(start, target), _sub(following, target)
    if horizontal:
        a, b = (a[0], a[1], 0.0), (b[0], b[1], 0.0)
    ua, ub = _unit(a), _unit(b)
    cos = max(-1.0, min(1.0, sum(x * y for x, y in zip(ua, ub))))
    return min(math.acos(cos), math.pi - 1e-6)


def max_xy_speed(start: Vec3, target: Vec3, following: Vec3, lim: AutoLimits) -> float:
    """Fastest horizontal speed at `start` that still meets the corner speed at
    `target` (zero when `following` is `target`: the vehicle stops there)."""
    exit_speed = 0.0
    onward = _xy_norm(_sub(following, target))
    if onward > 1e-3 and onward >= lim.acceptance_m:
        alpha = _angle_at(target, start, following, horizontal=True)
        exit_speed = min(max_speed_in_turn(alpha, lim.traj_p * lim.accel_xy, lim.acceptance_m), lim.cruise_ms)
    distance = _xy_norm(_sub(target, start))
    return min(lim.cruise_ms, max_speed_from_distance(lim.jerk, lim.accel_xy, distance, exit_speed))


def max_z_speed(start: Vec3, target: Vec3, following: Vec3, lim: AutoLimits, *, up: bool) -> float:
    """The vertical counterpart: brake in time to the vertical speed allowed at the
    target (zero unless the next leg keeps climbing or descending)."""
    z_speed_max = lim.speed_up if up else lim.speed_down
    z_accel = lim.accel_up if up else lim.accel_down
    arrival = 0.0
    if abs(target[2] - following[2]) > 1e-3:
        alpha = _angle_at(target, start, following, horizontal=False)
        arrival = min(max_speed_in_turn(alpha, z_accel, lim.alt_acceptance_m), z_speed_max)
    distance = abs(target[2] - start[2])
    return min(z_speed_max, max_speed_from_distance(lim.jerk, z_accel, distance, arrival))


def _is_turning(traj: Trajectory, target: Vec3, lim: AutoLimits) -> bool:
    vel = (traj.x.vel, traj.y.vel, 0.0)
    to_target = _sub(target, traj.position)
    to_target = (to_target[0], to_target[1], 0.0)
    if _xy_norm(vel) <= 0.2 or _xy_norm(to_target) <= lim.acceptance_m:
        return False
    return sum(a * b for a, b in zip(_unit(vel), _unit(to_target))) < TURN_COS


def _look_ahead(traj: Trajectory, previous: Vec3, target: Vec3, lim: AutoLimits) -> Vec3:
    """The point L1 ahead on the leg previous -> target (L1-style guidance), used while
    the trajectory is still turning onto the leg."""
    leg = _sub(target, previous)
    length = math.sqrt(sum(c * c for c in leg))
    if length < 1e-6:
        return target
    u = tuple(c / length for c in leg)
    along = sum(a * b for a, b in zip(_sub(traj.position, previous), u))
    if along >= length:
        return target
    closest = tuple(p + c * along for p, c in zip(previous, u))
    cross = math.sqrt(sum(c * c for c in _sub(closest, traj.position)))
    l1 = max(lim.acceptance_m, L1_MIN_M)
    ahead = math.sqrt(l1 * l1 - cross * cross) if l1 > cross else 0.0
    return tuple(c + ahead * d for c, d in zip(closest, u))


def _clamp_xy(v: Vec3, limit: float, accuracy: float = 0.5) -> Vec3:
    """Scale v down so that its horizontal part fits `limit` (only the horizontal part
    when both are tiny, so rounding cannot stop the vertical motion)."""
    norm = _xy_norm(v)
    if norm <= limit or norm < 1e-9:
        return v
    k = limit / norm
    if limit < accuracy and norm < accuracy:
        return v[0] * k, v[1] * k, v[2]
    return v[0] * k, v[1] * k, v[2] * k


def _clamp_z(v: Vec3, limit: float, accuracy: float = 0.5) -> Vec3:
    norm = abs(v[2])
    if norm <= limit or norm < 1e-9:
        return v
    k = limit / norm
    if limit < accuracy and norm < accuracy:
        return v[0], v[1], v[2] * k
    return v[0] * k, v[1] * k, v[2] * k


def velocity_target(traj: Trajectory, waypoints: tuple[Vec3, Vec3, Vec3], lim: AutoLimits, *,
                    single: bool = False, horizontal_only: bool = False) -> tuple[Vec3, float]:
    """The unsmoothed velocity the trajectory should take now toward waypoints
    (previous, target, next), and the turn-speed cap to carry on. `horizontal_only`: the
    target has no height (a landing; PositionSmoothing::_generateVelocitySetpoint's 2D
    branch), the vertical part is left 0 for the caller."""
    previous, target, following = waypoints
    here = traj.position
    turning = not single and _is_turning(traj, target, lim)
    aim = _look_ahead(traj, previous, target, lim) if turning else target
    direction = _unit(_sub(aim, here))
    xy_speed = max_xy_speed(here, target, following, lim)
    cap = traj.turn_speed_cap
    if turning:
        xy_speed = min(cap, xy_speed)
    else:
        cap = xy_speed
    up = target[2] > here[2]
    z_speed = max_z_speed(here, target, following, lim, up=up)
    if horizontal_only:
        to_aim = _sub(aim, here)
        xy_dir = _unit((to_aim[0], to_aim[1], 0.0))
        v = (xy_dir[0] * xy_speed, xy_dir[1] * xy_speed, 0.0)
    elif lim.straight_legs:
        # Scale the one 3D direction to fit both limits: the slower axis limits the other.
        speed = math.hypot(xy_speed, z_speed)
        v = _clamp_z(_clamp_xy(tuple(c * speed for c in direction), xy_speed), z_speed)
    else:
        to_aim = _sub(aim, here)
        xy_dir = _unit((to_aim[0], to_aim[1], 0.0))
        z_sign = 1.0 if to_aim[2] > 0.0 else -1.0 if to_aim[2] < 0.0 else 0.0
        v = (xy_dir[0] * xy_speed, xy_dir[1] * xy_speed, z_sign * z_speed)
    return v, cap


def step(traj: Trajectory, vehicle: Vec3, waypoints: tuple[Vec3, Vec3, Vec3], lim: AutoLimits,
         dt: float, *, single: bool = False, vertical_speed: float | None = None,
         stop: bool = False) -> Trajectory:
    """Advance the virtual trajectory by `dt` toward `waypoints` (previous, target,
    next; next == target: stop at the target). `vertical_speed` (m/s, up positive)
    replaces the vertical target: a landing descends at a speed, not to a height.
    `stop`: brake to a standstill where it is (PX4 waiting for heading)."""
    if stop:
        v_target, cap = (0.0, 0.0, 0.0), traj.turn_speed_cap
    else:
        v_target, cap = velocity_target(traj, waypoints, lim, single=single,
                                        horizontal_only=vertical_speed is not None)
    if vertical_speed is not None:
        v_target = (v_target[0], v_target[1], vertical_speed)
    up = v_target[2] > 0.0
    xy_limits = AxisLimits(lim.jerk, lim.accel_xy)
    z_limits = AxisLimits(lim.jerk, lim.accel_up if up else lim.accel_down)
    stretch_xy, stretch_z = time_stretch(traj, vehicle, lim)
    x, y, z = step_synchronised((traj.x, traj.y, traj.z), v_target, (xy_limits, xy_limits, z_limits),
                                (dt * stretch_xy, dt * stretch_xy, dt * stretch_z))
    return Trajectory(x, y, z, cap)


def time_stretch(traj: Trajectory, vehicle: Vec3, lim: AutoLimits) -> tuple[float, float]:
    """How much slower than the vehicle's clock the trajectory runs (horizontal, vertical):
    a vehicle lagging behind it slows it down (PositionSmoothing::_generateTrajectory,
    src/lib/motion_planning/PositionSmoothing.cpp). The horizontal factor is
    1 - |xy lag| / MPC_XY_ERR_MAX unless the vehicle is ahead (the lag against the
    trajectory's horizontal velocity; a trajectory standing still in xy counts as behind,
    so a hover's xy error slows a vertical move). PX4 v1.16 (release/1.16 @ 6ea35391)
    applies that one factor to all three axes; main (495803a1, "per-axis time-stretch with
    new MPC_Z_ERR_MAX", in our px4/ references' 0d4ae424) gives z its own,
    1 - |z lag| / MPC_Z_ERR_MAX while the trajectory moves away from the vehicle."""
    lag = (traj.x.pos - vehicle[0], traj.y.pos - vehicle[1])
    stretch_xy = 1.0
    if lim.err_max_xy > 0.0 and lag[0] * traj.x.vel + lag[1] * traj.y.vel >= 0.0:
        stretch_xy = 1.0 - min(math.hypot(*lag) / lim.err_max_xy, 1.0)
    if lim.shared_stretch:
        return stretch_xy, stretch_xy
    stretch_z = 1.0
    lag_z = traj.z.pos - vehicle[2]
    if lim.err_max_z > 0.0 and lag_z * traj.z.vel >= 0.0:
        stretch_z = 1.0 - min(abs(lag_z) / lim.err_max_z, 1.0)
    return stretch_xy, stretch_z


def hold_at(traj: Trajectory, position: Vec3) -> Trajectory:
    """Pin the trajectory's altitude to the vehicle's (PX4 does so during the
    takeoff ramp, so the setpoint never sinks into the ground)."""
    return replace(traj, z=Axis(position[2], traj.z.vel, traj.z.acc))
