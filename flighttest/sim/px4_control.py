"""PX4's multicopter position controller: position P loop, velocity PID loop.

The controller turns a trajectory point (position, velocity and acceleration
feedforward) into the acceleration the airframe is asked for: a velocity setpoint
v_sp = v_ff + K_p (p_sp - p) (MPC_XY_P, MPC_Z_P), then a_sp = a_ff + K_v (v_sp - v) +
integral - K_d dv/dt (MPC_XY_VEL_P_ACC / _I_ACC / _D_ACC, MPC_Z_VEL_*). Air drag is not
known to it: only the integrator learns it, which is why a real multicopter lags its
trajectory and never quite reaches cruise speed on a short leg. The dynamics then
realise the acceleration within the tilt (MPC_TILTMAX_AIR) and thrust limits.
Written from the behaviour of PX4's PositionControl; our own code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ControlGains:
    pos_p_xy: float = 0.95      # MPC_XY_P
    pos_p_z: float = 1.0        # MPC_Z_P
    vel_p_xy: float = 1.8       # MPC_XY_VEL_P_ACC
    vel_i_xy: float = 0.4       # MPC_XY_VEL_I_ACC
    vel_d_xy: float = 0.2       # MPC_XY_VEL_D_ACC
    vel_p_z: float = 4.0        # MPC_Z_VEL_P_ACC
    vel_i_z: float = 2.0        # MPC_Z_VEL_I_ACC
    vel_d_z: float = 0.0        # MPC_Z_VEL_D_ACC
    vel_max_xy: float = 12.0    # MPC_XY_VEL_MAX
    vel_max_up: float = 3.0     # MPC_Z_VEL_MAX_UP
    vel_max_down: float = 1.5   # MPC_Z_VEL_MAX_DN


@dataclass(frozen=True)
class ControllerState:
    integral: Vec3 = (0.0, 0.0, 0.0)     # m/s^2: what the loop has learnt (drag, wind)
    last_velocity: Vec3 | None = None


def control(c: ControllerState, g: ControlGains, *, position: Vec3, velocity: Vec3,
            pos_sp: Vec3 | None, vel_ff: Vec3, acc_ff: Vec3, dt: float,
            hold_xy: bool = True) -> tuple[Vec3, ControllerState]:
    """Acceleration demand (east, north, up; gravity not included) and the new state.
    `pos_sp` None: velocity control only (no position to hold, e.g. without GPS);
    `hold_xy` False: no horizontal control at all (the airframe levels and drifts)."""
    if pos_sp is None:
        v_sp = list(vel_ff)
    else:
        v_sp = [vel_ff[0] + g.pos_p_xy * (pos_sp[0] - position[0]),
                vel_ff[1] + g.pos_p_xy * (pos_sp[1] - position[1]),
                vel_ff[2] + g.pos_p_z * (pos_sp[2] - position[2])]
    xy = math.hypot(v_sp[0], v_sp[1])
    if xy > g.vel_max_xy:
        v_sp[0], v_sp[1] = v_sp[0] * g.vel_max_xy / xy, v_sp[1] * g.vel_max_xy / xy
    v_sp[2] = max(-g.vel_max_down * 1.2, min(g.vel_max_up * 1.2, v_sp[2]))
    previous = c.last_velocity or velocity
    dv_dt = [(v - p) / dt if dt > 0 else 0.0 for v, p in zip(velocity, previous)]
    gains = ((g.vel_p_xy, g.vel_i_xy, g.vel_d_xy),) * 2 + ((g.vel_p_z, g.vel_i_z, g.vel_d_z),)
    acc, integral = [], []
    for axis, (kp, ki, kd) in enumerate(gains):
        error = v_sp[axis] - velocity[axis]
        acc.append(acc_ff[axis] + kp * error + c.integral[axis] - kd * dv_dt[axis])
        # Anti-windup: the integrator is bounded by what the airframe can give (~1 g).
        integral.append(max(-9.8, min(9.8, c.integral[axis] + ki * error * dt)))
    if not hold_xy:
        acc[0] = acc[1] = 0.0
        integral[0] = integral[1] = 0.0
    return (acc[0], acc[1], acc[2]), ControllerState(tuple(integral), tuple(velocity))
