"""`flighttest calibrate LOG... --out profile.toml`: the embedded flight model fitted to
real flights (any format read_flight reads), as a profile file (planner/vehicle/vehiclefile.py)
that `fly --vehicle profile.toml` and `fidelity --embedded profile.toml` fly.

What is fitted, from every log's flight window pooled (each value's source is written
into the file's [fit] tables):
- kinematics: the autopilot's own parameters where the log holds them (PX4 MPC_XY_CRUISE,
  MPC_ACC_HOR, MPC_JERK_AUTO, MPC_Z_V_AUTO_UP/DN, MPC_LAND_SPEED, NAV_ACC_RAD; ArduCopter
  WPNAV_SPEED, WPNAV_ACCEL, WPNAV_SPEED_UP/DN, LAND_SPEED, WPNAV_RADIUS, in cm); else from
  the motion: horizontal acceleration the 98th percentile of |dv/dt| of the smoothed
  ground velocity, climb and descent speeds the 95th percentile of the vertical speed
  above 3 m, landing speed the median descent below 2 m in the final descent;
- power (Abeywickrama et al. 2018, planner/vehicle/energy.py): the propulsion efficiency from
  the hover power (V x I with under 0.5 m/s horizontally and 0.3 m/s vertically), the
  drag area from the power at speed (above 70 % of the fastest); without a current
  sensor the base profile's power stands;
- battery: the capacity from the modelled energy of the flights against the % they used
  (the simulator drains by that model), so the fitted flight lands with the battery it
  landed with; the log's own Wh are quoted beside.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np

from planner.vehicle.energy import AIR_DENSITY, GRAVITY, electrical_power, hover_power
from planner.vehicle.vehicle import VEHICLES, VehicleProfile
from planner.vehicle.vehiclefile import VehicleFile

from .errors import LogError
from .fidelity import ground_speed
from .flightlog import FlightLog
from .metrics import flight_metrics
from .track import flight_window, integrate, local_track

# Parameter -> (profile field, scale to SI) per autopilot.
PX4_PARAMS = {"MPC_XY_CRUISE": ("cruise_speed_ms", 1.0), "MPC_ACC_HOR": ("max_accel_ms2", 1.0),
              "MPC_JERK_AUTO": ("jerk_ms3", 1.0), "MPC_Z_V_AUTO_UP": ("max_climb_ms", 1.0),
              "MPC_Z_V_AUTO_DN": ("max_descent_ms", 1.0), "MPC_LAND_SPEED": ("land_speed_ms", 1.0),
              "MPC_XY_VEL_MAX": ("max_speed_ms", 1.0)}
ARDUPILOT_PARAMS = {"WPNAV_SPEED": ("cruise_speed_ms", 0.01), "WPNAV_ACCEL": ("max_accel_ms2", 0.01),
                    "WPNAV_SPEED_UP": ("max_climb_ms", 0.01), "WPNAV_SPEED_DN": ("max_descent_ms", 0.01),
                    "LAND_SPEED": ("land_speed_ms", 0.01)}
ACCEPTANCE = {"NAV_ACC_RAD": ("NAV_ACC_RAD", 1.0), "WPNAV_RADIUS": ("WP_RADIUS_M", 0.01)}


def default_base(logs: Sequence[FlightLog]) -> str:
    """The embedded profile standing for the logs' autopilot's SITL airframe."""
    ardupilot = sum(log.flight.get("autopilot", "").lower() == "ardupilot" for log in logs)
    return "ardupilot-sitl-quad" if ardupilot > len(logs) / 2 else "px4-sih-quadx"


def _airborne(log: FlightLog):
    w = flight_window(log)
    if w is None:
        return None, None, None, None
    t, xyz = local_track(log)
    keep = w.mask(t)
    return w, t[keep], xyz[keep], xyz[keep, 2] - (xyz[keep, 2].min() if keep.any() else 0.0)


def _smooth(t: np.ndarray, y: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """A centred running mean over `window_s` (for derivatives of noisy logs)."""
    if len(t) < 3:
        return y
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(window_s / dt)))
    kernel = np.ones(n) / n
    pad = np.pad(y, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, kernel, mode="valid")


def motion_fit(logs: Sequence[FlightLog]) -> dict[str, tuple[float, str]]:
    """Kinematic limits measured from the flights' own motion."""
    acc, up, down, land = [], [], [], []
    for log in logs:
        w, t, xyz, height = _airborne(log)
        if w is None or len(t) < 10:
            continue
        t, first = np.unique(t, return_index=True)
        xyz, height = xyz[first], height[first]
        v = np.gradient(np.column_stack([_smooth(t, xyz[:, 0]), _smooth(t, xyz[:, 1])]), t, axis=0)
        a = np.gradient(np.column_stack([_smooth(t, v[:, 0]), _smooth(t, v[:, 1])]), t, axis=0)
        acc.append(np.linalg.norm(a, axis=1))
        vz = np.gradient(_smooth(t, xyz[:, 2]), t)
        high = height > 3.0
        up.append(vz[high & (vz > 0.3)])
        down.append(-vz[high & (vz < -0.3)])
        tail = (t > w.landing_s - 20.0) & (height < 2.0) & (vz < -0.1)
        land.append(-vz[tail])
    out = {}
    for key, chunks, q, what in (("max_accel_ms2", acc, 98, "98th percentile of horizontal |dv/dt|"),
                                 ("max_climb_ms", up, 95, "95th percentile of the climb rate above 3 m"),
                                 ("max_descent_ms", down, 95, "95th percentile of the descent rate above 3 m"),
                                 ("land_speed_ms", land, 50, "median descent rate below 2 m, last 20 s")):
        values = np.concatenate(chunks) if chunks else np.zeros(0)
        if len(values) >= 10:
            out[key] = (float(np.percentile(values, q)), f"{what} ({len(values)} samples)")
    return out


def _power_samples(log: FlightLog):
    """(t, V x I, horizontal speed, vertical speed) while airborne; None without current."""
    bat = log.channel("/vehicle/battery")
    w = flight_window(log)
    if w is None or bat is None or not (bat.has_values("voltage_v") and bat.has_values("current_a")):
        return None
    keep = w.mask(bat.t) & np.isfinite(bat["current_a"]) & np.isfinite(bat["voltage_v"])
    if keep.sum() < 5:
        return None
    t = bat.t[keep]
    st, speed = ground_speed(log)
    lt, xyz = local_track(log)
    lt, first = np.unique(lt, return_index=True)
    vz = np.gradient(_smooth(lt, xyz[first, 2]), lt) if len(lt) > 3 else np.zeros(len(lt))
    return t, (bat["voltage_v"] * bat["current_a"])[keep], np.interp(t, st, speed), np.interp(t, lt, vz)


def power_fit(logs: Sequence[FlightLog], base: VehicleProfile) -> dict[str, tuple[float, str]]:
    """Propulsion efficiency from the hover power, drag area from the power at speed."""
    samples = [s for s in map(_power_samples, logs) if s is not None]
    if not samples:
        return {}
    power = np.concatenate([s[1] for s in samples])
    speed = np.concatenate([s[2] for s in samples])
    vz = np.concatenate([s[3] for s in samples])
    out = {}
    hover = (speed < 0.5) & (np.abs(vz) < 0.3)
    if hover.sum() >= 5:
        p_hover = float(np.median(power[hover]))
        shaft = hover_power(dataclasses.replace(base, propulsion_efficiency=1.0, avionics_power_w=0.0))
        if p_hover > base.avionics_power_w:
            eta = float(np.clip(shaft / (p_hover - base.avionics_power_w), 0.05, 1.0))
            out["propulsion_efficiency"] = (eta, f"hover power {p_hover:.1f} W (median V x I of {hover.sum()} "
                                                 f"samples) against {shaft:.1f} W of rotor power")
    eta = out.get("propulsion_efficiency", (base.propulsion_efficiency, ""))[0]
    fast = (speed > 0.7 * np.nanmax(speed)) & (np.abs(vz) < 0.3) & (speed > 1.0)
    if fast.sum() >= 5:
        v = float(np.median(speed[fast]))
        p_fast = float(np.median(power[fast]))
        no_drag = dataclasses.replace(base, propulsion_efficiency=eta, drag_area_m2=0.0)
        p0 = electrical_power(no_drag, thrust_n=base.mass_kg * GRAVITY, airspeed_h=v, climb_ms=0.0)
        area = max(0.0, 2.0 * eta * (p_fast - p0) / (AIR_DENSITY * v ** 3))
        out["drag_area_m2"] = (area, f"power {p_fast:.1f} W at {v:.2f} m/s ({fast.sum()} samples), "
                                     f"{p0:.1f} W without drag")
    return out


def modelled_energy_j(log: FlightLog, profile: VehicleProfile) -> float | None:
    """The flight's energy by the profile's power model along its track: the thrust is
    what the track's acceleration, the weight and the linear drag (PX4 SIH's) ask for;
    the quadratic drag is the model's parasite term."""
    w, t, xyz, _ = _airborne(log)
    if w is None or len(t) < 3:
        return None
    t, first = np.unique(t, return_index=True)
    xyz = xyz[first]
    v = np.gradient(np.column_stack([_smooth(t, xyz[:, i]) for i in range(3)]), t, axis=0)
    a = np.gradient(np.column_stack([_smooth(t, v[:, i]) for i in range(3)]), t, axis=0)
    force = profile.mass_kg * a + profile.linear_drag_ns_m * v
    force[:, 2] += profile.mass_kg * GRAVITY
    thrust = np.linalg.norm(force, axis=1)
    p = np.array([electrical_power(profile, thrust_n=float(f), airspeed_h=float(np.hypot(x, y)), climb_ms=float(z))
                  for f, (x, y, z) in zip(thrust, v)])
    return integrate(t, p, w)


def battery_fit(logs: Sequence[FlightLog], profile: VehicleProfile) -> dict[str, tuple[float, str]]:
    """Battery capacity (Wh) so that the profile's modelled energy of the flights is the
    % of it they used (the simulator drains its battery by that model, so the fitted
    flight lands with the battery it landed with); the log's own Wh, where it has them,
    is quoted beside."""
    modelled_wh, used_pct, logged_wh = 0.0, 0.0, []
    for log in logs:
        m = flight_metrics(log)
        energy = modelled_energy_j(log, profile)
        if m.battery_used_pct is None or m.battery_used_pct <= 0 or energy is None:
            continue
        modelled_wh += energy / 3600.0
        used_pct += m.battery_used_pct
        if m.battery_used_wh is not None:
            logged_wh.append(m.battery_used_wh)
    if used_pct <= 0:
        return {}
    beside = f"; the logs' own: {sum(logged_wh):.2f} Wh" if logged_wh else " (no current in the logs)"
    return {"battery_capacity_wh": (100.0 * modelled_wh / used_pct,
                                    f"{modelled_wh:.2f} Wh modelled for {used_pct:.1f} % used{beside}")}


def parameter_fit(logs: Sequence[FlightLog]) -> tuple[dict[str, tuple[float, str]], dict[str, tuple[float, str]]]:
    """Profile fields and boot parameters from the autopilot parameters the logs hold."""
    fields, params = {}, {}
    for log in logs:
        table = ARDUPILOT_PARAMS if log.flight.get("autopilot") == "ardupilot" else PX4_PARAMS
        p = log.parameters
        for name, (key, scale) in table.items():
            if name in p and key not in fields:
                fields[key] = (p[name] * scale, f"the log's parameter {name} = {p[name]:g}")
        for name, (key, scale) in ACCEPTANCE.items():
            if name in p and key not in params:
                params[key] = (p[name] * scale, f"the log's parameter {name} = {p[name]:g}")
    return fields, params


def calibrate(logs: Sequence[FlightLog], *, base: str | None = None, name: str = "calibrated") -> VehicleFile:
    """The profile fitted to `logs` (see the module docstring)."""
    flown = [log for log in logs if flight_window(log) is not None]
    if not flown:
        raise LogError("calibrate: none of the logs holds a flight (no takeoff in any)")
    base = base or default_base(flown)
    if base not in VEHICLES:
        raise LogError(f"calibrate --base {base!r}: not a vehicle profile (one of {', '.join(VEHICLES)})")
    fields, params = parameter_fit(flown)
    for key, value in motion_fit(flown).items():
        fields.setdefault(key, value)
    profile = dataclasses.replace(VEHICLES[base], name=name, **{k: v for k, (v, _) in fields.items()})
    fields.update(power_fit(flown, profile))
    profile = dataclasses.replace(profile, **{k: v for k, (v, _) in fields.items()})
    fields.update(battery_fit(flown, profile))
    profile = dataclasses.replace(profile, **{k: v for k, (v, _) in fields.items()})
    if profile.max_speed_ms < profile.cruise_speed_ms:
        profile = dataclasses.replace(profile, max_speed_ms=profile.cruise_speed_ms)
    fit = {k: {"value": round(v, 4), "source": why} for k, (v, why) in {**fields, **params}.items()}
    fit["logs"] = {"files": ", ".join(Path(log.path).name for log in flown), "count": len(flown)}
    return VehicleFile(profile, base, {k: round(v, 4) for k, (v, _) in fields.items()},
                       tuple((k, round(v, 4)) for k, (v, _) in params.items()), fit)
