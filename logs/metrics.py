"""Flight performance measures of Table 5.3 and Table 4.1, in vehicle time.

Every measure is taken over the flight window (takeoff -> landing, `track.flight_window`).
A measure whose channel is missing is None, with a warning that says why.

Thrust: Table 4.1's "thrust (kN)" is the sum of the simulated thrust over the
trajectory's time steps, which depends on the step. We report the rate-independent
impulse Σ thrust·dt in kN·s; the seed's figure is this impulse divided by its step.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.terrain import ground_amsl

from .flightlog import FlightLog
from .track import FlightWindow, cumulative_distance, flight_window, integrate, local_track, series_at


@dataclass(frozen=True)
class FlightMetrics:
    takeoff_s: float | None
    landing_s: float | None
    mission_time_s: float | None
    distance_m: float | None
    avg_speed_ms: float | None
    battery_used_pct: float | None
    battery_used_wh: float | None
    energy_kj: float | None
    energy_source: str | None
    thrust_kns: float | None
    max_alt_agl_m: float | None
    min_alt_agl_m: float | None
    max_alt_amsl_m: float | None
    min_alt_amsl_m: float | None
    ceiling_amsl_m: float | None
    time_above_ceiling_pct: float | None
    window_source: str | None
    warnings: tuple[str, ...] = ()

    @property
    def mission_time_mmss(self) -> str | None:
        return None if self.mission_time_s is None else mmss(self.mission_time_s)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["mission_time_mmss"] = self.mission_time_mmss
        d["warnings"] = list(self.warnings)
        return d


def mmss(seconds: float) -> str:
    """17:20 style (minutes may exceed 59)."""
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}"


def _battery(log: FlightLog, w: FlightWindow, warnings: list[str]):
    bat = log.channel("/vehicle/battery")
    if bat is None:
        return None, None, None
    ends = np.array([w.takeoff_s, w.landing_s])
    pct = None
    if bat.has_values("remaining_pct"):
        start, end = series_at(ends, bat.t, bat["remaining_pct"])
        pct = float(start - end)
    vi = None
    if bat.has_values("voltage_v") and bat.has_values("current_a"):
        vi = integrate(bat.t, bat["voltage_v"] * bat["current_a"], w)  # J
    if bat.has_values("consumed_wh"):
        start, end = series_at(ends, bat.t, bat["consumed_wh"])
        wh = float(end - start)
    elif vi is not None:
        wh = vi / 3600.0
    else:
        wh = None
        warnings.append("battery Wh unknown: neither consumed_wh nor current_a was recorded")
    return pct, wh, vi


def never_flew_reason(log: FlightLog) -> str:
    """Why a log has no flight window, from what it holds: never armed, or armed but no
    in_air state, takeoff event or climb above home."""
    st = log.channel("/vehicle/state")
    if st is not None and "armed" in st and not st["armed"].astype(bool).any():
        return "the vehicle was never armed"
    return "no in_air state, takeoff event or climb above home"


def flight_metrics(log: FlightLog, *, ceiling_amsl_m: float | None = None) -> FlightMetrics:
    """Table 5.3 / Table 4.1 measures of one flight; `ceiling_amsl_m` (e.g. 245 m,
    Table 5.1) adds the share of airborne time spent above it."""
    warnings: list[str] = []
    w = flight_window(log)
    if w is None:
        warnings.append(f"no flight in this log: never took off (no takeoff found: {never_flew_reason(log)}): "
                        "flight-window metrics are left out")
        return FlightMetrics(*([None] * 14), ceiling_amsl_m, None, None, tuple(warnings))
    if not w.landed:
        warnings.append(f"no landing recorded: the window runs from takeoff to the last sample "
                        f"({w.landing_s:.1f} s)")

    t, xyz = local_track(log)
    inside = w.mask(t)
    distance = float(cumulative_distance(xyz[inside])[-1]) if inside.sum() >= 2 else None
    if distance is None:
        warnings.append("distance unknown: no position samples inside the flight window")
    time_s = w.duration_s
    speed = distance / time_s if distance is not None and time_s > 0 else None

    pct, wh, vi_j = _battery(log, w, warnings)
    truth = log.channel("/sim/truth")
    if truth is not None and truth.has_values("power_w"):
        energy_kj, energy_source = integrate(truth.t, truth["power_w"], w) / 1e3, "sim truth power"
    elif vi_j is not None:
        energy_kj, energy_source = vi_j / 1e3, "battery voltage x current"
    else:
        energy_kj, energy_source = None, None
    thrust = (integrate(truth.t, truth["thrust_n"], w) / 1e3
              if truth is not None and truth.has_values("thrust_n") else None)

    alt = dict.fromkeys(("max_agl", "min_agl", "max_amsl", "min_amsl"))
    above = None
    gp = log.channel("/vehicle/global_position")
    if gp is not None and gp.has_values("alt_amsl_m"):
        m = w.mask(gp.t) & np.isfinite(gp["alt_amsl_m"])
        amsl = gp["alt_amsl_m"][m]
        if len(amsl):
            # AGL above the map's ground where a map is attached (its terrain under each
            # fix, where it has one), else above home.
            if log.proxy is not None:
                proxy = log.proxy
                xy = geodetic_to_enu(proxy.origin, np.column_stack([gp["lat_deg"][m], gp["lon_deg"][m], amsl]))[:, :2]
                agl = amsl - ground_amsl(proxy.terrain, proxy.origin.ground_amsl_m, xy)
            else:
                agl = gp["alt_rel_m"][m] if gp.has_values("alt_rel_m") else amsl - amsl[0]
            alt.update(max_agl=float(np.nanmax(agl)), min_agl=float(np.nanmin(agl)),
                       max_amsl=float(amsl.max()), min_amsl=float(amsl.min()))
            if ceiling_amsl_m is not None:
                tt = gp.t[m]
                dt = np.diff(tt, append=tt[-1])  # sample-and-hold weights
                above = float(100.0 * dt[amsl > ceiling_amsl_m].sum() / dt.sum()) if dt.sum() > 0 else 0.0
    else:
        warnings.append("altitudes unknown: no global position recorded")
    return FlightMetrics(
        w.takeoff_s, w.landing_s, time_s, distance, speed, pct, wh, energy_kj, energy_source,
        thrust, alt["max_agl"], alt["min_agl"], alt["max_amsl"], alt["min_amsl"],
        ceiling_amsl_m, above, w.source, tuple(warnings))
