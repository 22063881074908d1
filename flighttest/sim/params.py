"""The PX4 persona's parameter table: PX4's own names and defaults for what MAVSDK's
Action and Mission plugins read and write, and for everything the simulated PX4's
automatic modes, controller, land detector and failsafes obey."""
from __future__ import annotations

from dataclasses import dataclass

from .config import VehicleProfile


@dataclass(frozen=True)
class Param:
    value: float
    is_int: bool = False   # INT32 on the wire (PX4 bytewise encoding), else REAL32


def default_params(profile: VehicleProfile) -> dict[str, Param]:
    """PX4's multicopter defaults (its parameter definitions of main, Aug 2026, with
    rc.mc_defaults applied: RTL_RETURN_ALT 30, RTL_DESCEND_ALT 10), with the limits that
    are the airframe's from the profile. NAV_ACC_RAD is PX4's 10 m: a mission item's own
    acceptance radius (param2) overrides it, but a return is accepted 10 m from home."""
    floats = {
        "MIS_TAKEOFF_ALT": 2.5,
        "MIS_YAW_ERR": 12.0,             # deg: heading acceptance at a waypoint with a yaw
        "MPC_TKO_SPEED": 1.5,
        "MPC_TKO_RAMP_T": 3.0,
        "MPC_XY_CRUISE": profile.cruise_speed_ms,
        "MPC_XY_VEL_MAX": profile.max_speed_ms,
        "MPC_ACC_HOR": profile.max_accel_ms2,
        "MPC_ACC_UP_MAX": profile.max_vert_accel_ms2 + 1.0,
        "MPC_ACC_DOWN_MAX": profile.max_vert_accel_ms2,
        "MPC_JERK_AUTO": profile.jerk_ms3,
        "MPC_XY_TRAJ_P": 0.5,
        "MPC_XY_ERR_MAX": 2.0,
        "MPC_Z_VEL_MAX_UP": profile.max_climb_ms,
        "MPC_Z_VEL_MAX_DN": profile.max_descent_ms,
        "MPC_Z_V_AUTO_UP": profile.max_climb_ms,
        "MPC_Z_V_AUTO_DN": profile.max_descent_ms,
        "MPC_LAND_SPEED": profile.land_speed_ms,
        "MPC_LAND_ALT1": 10.0,
        "MPC_LAND_ALT2": 5.0,
        "MPC_LAND_ALT3": 1.0,            # below it, with a distance sensor: MPC_LAND_CRWL
        "MPC_LAND_CRWL": 0.3,
        "MPC_YAWRAUTO_MAX": profile.max_yaw_rate_dps,
        "MPC_YAWRAUTO_ACC": profile.max_yaw_accel_dps2,
        "MPC_TILTMAX_AIR": profile.max_tilt_deg,
        "MPC_XY_P": 0.95,
        "MPC_Z_P": 1.0,
        "MPC_XY_VEL_P_ACC": 1.8,
        "MPC_XY_VEL_I_ACC": 0.4,
        "MPC_XY_VEL_D_ACC": 0.2,
        "MPC_Z_VEL_P_ACC": 4.0,
        "MPC_Z_VEL_I_ACC": 2.0,
        "MPC_Z_VEL_D_ACC": 0.0,
        "LNDMC_TRIG_TIME": 1.0,          # the land detector's three 1/3 s stages (not a PX4 parameter)
        "LNDMC_Z_VEL_MAX": 0.25,
        "NAV_ACC_RAD": 10.0,
        "NAV_MC_ALT_RAD": 0.8,
        "RTL_RETURN_ALT": 30.0,  # PX4's multicopter default (rc.mc_defaults), not the 60 of its table
        "RTL_DESCEND_ALT": 10.0,
        "RTL_MIN_DIST": 10.0,
        "RTL_LAND_DELAY": 0.0,   # s at RTL_DESCEND_ALT before landing (0: land at once, < 0: never)
        "COM_SPOOLUP_TIME": 1.0,
        "COM_DISARM_LAND": 2.0,
        "BAT_LOW_THR": 0.15,
        "BAT_CRIT_THR": 0.07,
        "BAT_EMERGEN_THR": 0.05,
    }
    ints = {
        "COM_RC_IN_MODE": 4,     # no RC: no RC-loss failsafe
        "NAV_DLL_ACT": 2,        # data-link loss: return (PX4's default is 0, off; see docs)
        "COM_DL_LOSS_T": 10,     # s of vehicle time without the ground station
        "COM_LOW_BAT_ACT": 3,    # return at critical, land at emergency
        "MPC_YAW_MODE": 0,       # heading toward the next waypoint
        "RTL_CONE_ANG": 45,      # half-angle of the cone over home that lowers the return altitude
        "NAV_RCL_ACT": 2,
        "GF_ACTION": 2,          # geofence breach: 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land
        "SYS_AUTOSTART": profile.px4_autostart,
        "MAV_TYPE": 2,
    }
    params = {name: Param(value) for name, value in floats.items()}
    params.update({name: Param(float(value), is_int=True) for name, value in ints.items()})
    return dict(sorted(params.items()))
