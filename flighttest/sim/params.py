"""The PX4 persona's parameter table: every parameter a PX4 SITL vehicle has at run
time, as PX4's own source makes it (flighttest/sim/data/px4-<version>-sihsim_quadx.params,
made by `px4_param_table` from the parameter definitions, rc.mc_defaults, rcS's SITL
settings, the SIH airframe file and px4-rc.simulator), the airframe limits of a profile
standing for another airframe over it, then
this SITL's own settings. The simulated PX4's automatic modes, controller, land
detector and failsafes read their values from it; the rest are carried so that a ground
station sees (and can change) the full list a real vehicle has."""
from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

from planner.vehicle.paramfile import ParamValue, header_lines, read_params

from .config import VehicleProfile

Param = ParamValue   # the simulator's name for one table entry

DATA = Path(__file__).parent / "data"
PX4_TABLES = {"v1.16": "px4-v1.16-sihsim_quadx.params", "main": "px4-main-sihsim_quadx.params"}
PX4_DEFAULT_VERSION = "v1.16"   # the latest PX4 release the tables hold
# AUTOPILOT_VERSION's flight_sw_version of each (main: the next release, in development).
PX4_VERSIONS = {"v1.16": ((1, 16, 0), 255), "main": ((1, 17, 0), 0)}

# What this SITL sets over the tables, as the project's PX4 SITL runs (docker-compose.yml,
# and the references: no RC, COM_RC_IN_MODE 4 where rcS sets 1) and as its failsafe tests
# rely on (a data-link loss returns: PX4's default NAV_DLL_ACT is 0, off).
SITL_SETTINGS = {"COM_RC_IN_MODE": 4.0, "NAV_DLL_ACT": 2.0}
# The battery: a profile with a power train of its own reports the energy model's pack
# (SIM_BAT_ENABLE 0); PX4's SIH airframe has none, so px4-sih-quadx reports PX4 SITL's
# battery_simulator, a timer, as docker-compose.yml's PX4 SITL sets it (1800 s, floor 30 %;
# PX4's defaults are 60 s and 50 %).
SIH_BATTERY = {"SIM_BAT_ENABLE": 1.0, "SIM_BAT_DRAIN": 1800.0, "SIM_BAT_MIN_PCT": 30.0}
TIMER_BATTERY_PROFILES = ("px4-sih-quadx",)
# Profiles that are the PX4 airframe the tables are made for: their limits are the table's
# own (v1.16's MPC_YAWRAUTO_MAX 45 and _ACC 60 are not main's 60 and 20), not the profile's.
TABLE_PROFILES = ("px4-sih-quadx",)
# The model's own knobs that are not PX4 parameters in every version (main dropped
# LNDMC_TRIG_TIME and SIM_BAT_ENABLE, v1.16 BAT1_V_LOAD_DROP): the land detector's three
# 1/3 s stages, whether the battery is PX4 SITL's timer, v1.15's load correction of the
# reported charge (0: none, as v1.16 and main; a v1.15 set gives its 0.1 V).
MODEL_ONLY = {"LNDMC_TRIG_TIME": ParamValue(1.0), "SIM_BAT_ENABLE": ParamValue(0.0, True),
              "BAT1_V_LOAD_DROP": ParamValue(0.0)}


class UnknownVersion(ValueError):
    """No parameter table of that autopilot version; the message names the known ones."""


@lru_cache(maxsize=None)
def px4_table(version: str) -> tuple[tuple[str, ParamValue], ...]:
    if version not in PX4_TABLES:
        raise UnknownVersion(f"PX4 version {version!r} has no parameter table; known: {', '.join(PX4_TABLES)}")
    return tuple(read_params(DATA / PX4_TABLES[version]).items())


@lru_cache(maxsize=None)
def px4_ranges(version: str) -> dict[str, tuple[float, float]]:
    """NAME -> (min, max) of the definitions of that version (what PX4's docs state)."""
    path = (DATA / PX4_TABLES[version]).with_suffix(".ranges")
    ranges = {}
    for line in path.read_text().splitlines():
        if line and not line.startswith("#"):
            name, lo, hi = line.split("\t")
            ranges[name] = (float(lo), float(hi))
    return ranges


def px4_source(version: str) -> str:
    """The table's origin, one line: version, commit and the files applied."""
    lines = header_lines(DATA / PX4_TABLES[version])
    return "; ".join(lines[:2])


def airframe_limits(profile: VehicleProfile) -> dict[str, float]:
    """The profile's limits in PX4's terms, for a profile standing for another airframe."""
    return {
        "MPC_XY_CRUISE": profile.cruise_speed_ms,
        "MPC_XY_VEL_MAX": profile.max_speed_ms,
        "MPC_ACC_HOR": profile.max_accel_ms2,
        "MPC_ACC_UP_MAX": profile.max_vert_accel_ms2 + 1.0,
        "MPC_ACC_DOWN_MAX": profile.max_vert_accel_ms2,
        "MPC_JERK_AUTO": profile.jerk_ms3,
        "MPC_Z_VEL_MAX_UP": profile.max_climb_ms,
        "MPC_Z_VEL_MAX_DN": profile.max_descent_ms,
        "MPC_Z_V_AUTO_UP": profile.max_climb_ms,
        "MPC_Z_V_AUTO_DN": profile.max_descent_ms,
        "MPC_LAND_SPEED": profile.land_speed_ms,
        "MPC_YAWRAUTO_MAX": profile.max_yaw_rate_dps,
        "MPC_YAWRAUTO_ACC": profile.max_yaw_accel_dps2,
        "MPC_TILTMAX_AIR": profile.max_tilt_deg,
        "SYS_AUTOSTART": float(profile.px4_autostart),
    }


def default_params(profile: VehicleProfile, version: str = "") -> dict[str, Param]:
    """PX4 `version`'s run-time parameters (default: PX4_DEFAULT_VERSION) with the
    profile's airframe limits and SITL_SETTINGS over them, sorted by name as PX4 lists
    them. On v1.16: NAV_ACC_RAD 2 (rc.mc_defaults; main dropped that line in June 2026,
    back to the definition's 10), RTL_RETURN_ALT 30, RTL_DESCEND_ALT 10."""
    params = dict(px4_table(version or PX4_DEFAULT_VERSION))
    battery = SIH_BATTERY if profile.name in TIMER_BATTERY_PROFILES else {"SIM_BAT_ENABLE": 0.0}
    for name, param in MODEL_ONLY.items():
        params.setdefault(name, param)
    limits = {} if profile.name in TABLE_PROFILES else airframe_limits(profile)
    for name, value in {**limits, **SITL_SETTINGS, **battery}.items():
        params[name] = params[name].with_value(value) if name in params else ParamValue(value)
    return dict(sorted(params.items()))


def out_of_range(version: str, name: str, value: float) -> tuple[float, float] | None:
    """The range `value` lies outside of for PX4 `version`'s `name`, or None."""
    lo, hi = px4_ranges(version or PX4_DEFAULT_VERSION).get(name, (-math.inf, math.inf))
    return None if lo <= value <= hi else (lo, hi)
