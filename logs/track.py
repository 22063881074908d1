"""Kinematic series of a recorded flight: where the vehicle was, how it was oriented,
and when it was in the air — all in vehicle time."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin

from .flightlog import FlightLog


@dataclass(frozen=True)
class FlightWindow:
    """Takeoff and landing times (s). `source` says what decided them; `landed` is False
    when the recording ends in the air (then landing_s is the last sample)."""

    takeoff_s: float
    landing_s: float
    source: str
    landed: bool = True

    @property
    def duration_s(self) -> float:
        return self.landing_s - self.takeoff_s

    def mask(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.takeoff_s) & (t <= self.landing_s)


def home_origin(log: FlightLog) -> GeoOrigin | None:
    """The launch point as a geodetic origin: the first valid fix, ground = AMSL minus
    height above home."""
    gp = log.channel("/vehicle/global_position")
    if gp is None:
        return None
    ok = np.flatnonzero(np.isfinite(gp["lat_deg"]) & np.isfinite(gp["lon_deg"]) & np.isfinite(gp["alt_amsl_m"]))
    if not len(ok):
        return None
    i = ok[0]
    rel = gp["alt_rel_m"][i] if "alt_rel_m" in gp else np.nan
    return GeoOrigin(float(gp["lat_deg"][i]), float(gp["lon_deg"][i]),
                     float(gp["alt_amsl_m"][i] - (0.0 if np.isnan(rel) else rel)))


def frame_origin(log: FlightLog) -> GeoOrigin | None:
    """The local frame every analysis uses: the map's origin when a map is attached
    (targets and polyhedra live there), else the launch point."""
    return log.proxy.origin if log.proxy is not None else home_origin(log)


def positions_enu(log: FlightLog, origin: GeoOrigin | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t, (n, 3) x east, y north, z up) from the geodetic track about `origin` (default
    frame_origin). Empty arrays when no global position was recorded."""
    gp = log.channel("/vehicle/global_position")
    origin = origin or frame_origin(log)
    if gp is None or origin is None:
        return np.zeros(0), np.zeros((0, 3))
    lla = np.column_stack([gp["lat_deg"], gp["lon_deg"], gp["alt_amsl_m"]])
    ok = np.isfinite(lla).all(axis=1)
    return gp.t[ok], geodetic_to_enu(origin, lla[ok])


def local_track(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """(t, (n, 3) ENU about home) for distances: the autopilot's local position estimate
    where recorded (smoother than GPS), else the geodetic track about home."""
    lp = log.channel("/vehicle/local_position")
    if lp is not None and all(lp.has_values(k) for k in ("north_m", "east_m", "down_m")):
        xyz = np.column_stack([lp["east_m"], lp["north_m"], -lp["down_m"]])
        ok = np.isfinite(xyz).all(axis=1)
        return lp.t[ok], xyz[ok]
    return positions_enu(log, home_origin(log))


def cumulative_distance(xyz: np.ndarray) -> np.ndarray:
    """3D path length from the first sample to each sample (m)."""
    if len(xyz) == 0:
        return np.zeros(0)
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])


def _transitions(t: np.ndarray, airborne: np.ndarray, end_s: float) -> tuple[float | None, float, bool]:
    """First ground->air time; the air->ground time after the last airborne sample, or
    `end_s` when the series ends in the air (a state written on change says nothing
    more until it changes); and whether that landing was seen."""
    idx = np.flatnonzero(airborne)
    if len(idx) == 0:
        return None, end_s, False
    if idx[-1] + 1 < len(t):
        return float(t[idx[0]]), float(t[idx[-1] + 1]), True
    return float(t[idx[0]]), max(end_s, float(t[idx[-1]])), False


def flight_window(log: FlightLog, *, min_height_m: float = 1.0) -> FlightWindow | None:
    """Takeoff -> landing from the vehicle's in_air state, else the takeoff / landed
    events, else height above home crossing `min_height_m`. None without a takeoff."""
    end = log.end_s or 0.0
    st = log.channel("/vehicle/state")
    if st is not None and "in_air" in st and st["in_air"].dtype == bool:
        up, down, landed = _transitions(st.t, st["in_air"], end)
        if up is not None:
            return FlightWindow(up, down, "vehicle state in_air", landed)
    takeoffs, landings = log.events("takeoff"), log.events("landed")
    if len(takeoffs):
        after = landings[landings > takeoffs[0]]
        if len(after):
            return FlightWindow(float(takeoffs[0]), float(after[-1]), "flight events")
    gp = log.channel("/vehicle/global_position")
    ground = _ground_at_arming(log, gp)
    if ground is not None:
        # An autopilot's log without a land detector: its home altitude may be set before
        # the estimate settled (ArduPlane SITL's reads 6.75 m on the ground), so the
        # height is taken above where the vehicle stood when it was armed.
        up, down, landed = _transitions(gp.t, gp["alt_amsl_m"] - ground > min_height_m, end)
        if up is not None:
            return FlightWindow(up, down, f"height above the point of arming > {min_height_m:g} m", landed)
    if gp is not None and gp.has_values("alt_rel_m"):
        up, down, landed = _transitions(gp.t, gp["alt_rel_m"] > min_height_m, end)
        if up is not None:
            return FlightWindow(up, down, f"height above home > {min_height_m:g} m", landed)
    return None


def _ground_at_arming(log: FlightLog, gp) -> float | None:
    """AMSL where the vehicle stood when first armed (an autopilot's log, logs.readers),
    None for our own recordings or without arming and altitude."""
    if log.flight.get("backend") != "log" or gp is None or not gp.has_values("alt_amsl_m"):
        return None
    st = log.channel("/vehicle/state")
    if st is not None and "armed" in st and st["armed"].astype(bool).any():
        armed_s = float(st.t[np.flatnonzero(st["armed"].astype(bool))[0]])
    elif len(log.events("armed")):   # a converted log whose state had no in_air to record
        armed_s = float(log.events("armed")[0])
    else:
        return None
    ok = np.isfinite(gp["alt_amsl_m"]) & (gp.t <= armed_s)
    return float(gp["alt_amsl_m"][ok][-1]) if ok.any() else None


def attitude_at(log: FlightLog, t: np.ndarray) -> np.ndarray | None:
    """(n, 3) roll, pitch, yaw in radians at times `t` (linear, yaw unwrapped), None when
    no attitude was recorded."""
    att = log.channel("/vehicle/attitude")
    if att is None or not all(att.has_values(k) for k in ("roll_deg", "pitch_deg", "yaw_deg")):
        return None
    rpy = np.radians(np.column_stack([att["roll_deg"], att["pitch_deg"], att["yaw_deg"]]))
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    return np.column_stack([np.interp(t, att.t, rpy[:, i]) for i in range(3)])


def series_at(t: np.ndarray, ts: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of a (possibly NaN-holed) series at `t`, clamped at the ends."""
    ok = np.isfinite(values)
    if not ok.any():
        return np.full(np.shape(t), np.nan)
    return np.interp(t, ts[ok], values[ok])


def integrate(t: np.ndarray, y: np.ndarray, window: FlightWindow | None = None) -> float:
    """Trapezoidal ∫ y dt, over `window` if given (cut at its edges, never beyond the
    samples)."""
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    if len(t) < 2:
        return 0.0
    if window is not None:
        lo = min(max(window.takeoff_s, t[0]), t[-1])
        hi = min(max(window.landing_s, t[0]), t[-1])
        inside = (t > lo) & (t < hi)
        y = np.concatenate([[np.interp(lo, t, y)], y[inside], [np.interp(hi, t, y)]])
        t = np.concatenate([[lo], t[inside], [hi]])
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


@dataclass(frozen=True, eq=False)
class FlightSeries:
    """Time series for plots and replay, vehicle time (s). `xyz` is the track in the
    analysis frame (frame_origin); `distance_m` is cumulative 3D distance from takeoff."""

    t: np.ndarray
    xyz: np.ndarray
    alt_amsl_m: np.ndarray
    speed_ms: np.ndarray
    distance_m: np.ndarray
    battery_t: np.ndarray
    battery_pct: np.ndarray
    takeoff_s: float | None
    origin: GeoOrigin | None
    rpy: np.ndarray | None  # (n, 3) roll, pitch, yaw (rad) at t; None without attitude


def flight_series(log: FlightLog, origin: GeoOrigin | None = None) -> FlightSeries:
    """The series every plot and the Rerun replay draw from."""
    origin = origin or frame_origin(log)
    t, xyz = positions_enu(log, origin)
    gp = log.channel("/vehicle/global_position")
    amsl = series_at(t, gp.t, gp["alt_amsl_m"]) if gp is not None and len(t) else np.zeros(0)
    lt, lxyz = local_track(log)
    w = flight_window(log)
    takeoff = w.takeoff_s if w is not None else None
    if len(lt) >= 2:
        dist = cumulative_distance(lxyz)
        if w is not None:
            dist = dist - np.interp(w.takeoff_s, lt, dist)
            dist = np.clip(dist, 0.0, float(np.interp(w.landing_s, lt, dist)))
        dist_t = np.interp(t, lt, dist)
        step = np.gradient(lxyz, lt, axis=0) if len(lt) > 2 else np.zeros_like(lxyz)
        speed = np.interp(t, lt, np.linalg.norm(step, axis=1))
    else:
        dist_t, speed = np.zeros(len(t)), np.zeros(len(t))
    bat = log.channel("/vehicle/battery")
    if bat is not None and bat.has_values("remaining_pct"):
        ok = np.isfinite(bat["remaining_pct"])
        bt, bp = bat.t[ok], bat["remaining_pct"][ok]
    else:
        bt, bp = np.zeros(0), np.zeros(0)
    return FlightSeries(t, xyz, amsl, speed, dist_t, bt, bp, takeoff, origin,
                        attitude_at(log, t) if len(t) else None)
