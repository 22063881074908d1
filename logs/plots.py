"""PNG plots of a set of flights, one figure per FOV group: altitude over time
(Fig. 5.5 / 5.6), cumulative distance (Fig. C.1 / C.2), battery (Fig. C.3 / C.4) and a
top-down map of planned vs flown paths with polyhedra and targets (Fig. 5.7 / 5.8).

Works on anything shaped like report.FlightSummary (label, group, fov_key, series,
planned, proxy, dri). Figures are matplotlib `Figure`s drawn straight to the Agg
canvas (no pyplot, no global figure registry) with fixed margins, so that saving one
is one draw."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from planner.constraints import FAA_CEILING_AGL_M
from planner.geometry.terrain import height_at
from planner.outfile import save_figure

from .colours import DRI_STYLE, vehicle_colour

DRI_RANKS = tuple(DRI_STYLE)   # worst first, as logs.dri.DRI_CLASSES
DPI = 110
# Margins (fractions of the figure) that hold the axis labels, the altitude plot's
# second axis and, for maps, the legend beside the axes: fixed, so that saving a figure
# draws it once (tight_layout draws it an extra time to measure).
TIME_MARGINS = {"left": 0.095, "right": 0.9, "bottom": 0.12, "top": 0.92}
MAP_MARGINS = {"left": 0.08, "right": 0.7, "bottom": 0.08, "top": 0.94}


def _figure(size: tuple[float, float], margins: dict) -> tuple[Figure, object]:
    fig = Figure(figsize=size)
    fig.subplots_adjust(**margins)
    return fig, fig.subplots()


def _save(fig: Figure, path: Path) -> Path:
    return save_figure(fig, path, dpi=DPI)   # whole or not at all


def _minutes(summary) -> np.ndarray:
    s = summary.series
    t0 = s.takeoff_s if s.takeoff_s is not None else (s.t[0] if len(s.t) else 0.0)
    return (s.t - t0) / 60.0


MAX_LINE_POINTS = 3000   # an 8-inch plot at 110 dpi has ~900 columns: more points draw the same line


def thinned(*columns: np.ndarray, most: int = MAX_LINE_POINTS) -> tuple[np.ndarray, ...]:
    """Every k-th sample (and the last) of equally long columns, k so that at most
    `most` remain: an hour at 10 Hz draws in a fraction of the time, looking the same."""
    n = len(columns[0]) if columns else 0
    if n <= most:
        return columns
    keep = np.unique(np.append(np.arange(0, n, int(np.ceil(n / most))), n - 1))
    return tuple(np.asarray(c)[keep] for c in columns)


def legend_label(summary) -> str:
    """The flight's name, and FAILED (or ABORTED, NO OUTCOME) for one that did not complete."""
    return summary.label + (f" ({summary.status.upper()})" if getattr(summary, "failed", False) else "")


def _mark_end(ax, summary, x, y, colour) -> None:
    """A cross where a flight that did not complete stopped."""
    if getattr(summary, "failed", False) and len(x):
        ax.plot([x[-1]], [y[-1]], marker="X", ms=11, color=colour, mec="black", ls="", zorder=8)


def _time_plot(group: str, flights, y_of, ylabel: str, title: str, path: Path, t_of=None, decorate=None) -> Path:
    fig, ax = _figure((8, 4.5), TIME_MARGINS)
    for i, s in enumerate(flights):
        t, y = (t_of or _minutes)(s), y_of(s)
        if len(t) and len(y):
            ax.plot(*thinned(t, y), label=legend_label(s), linewidth=1.4, color=f"C{i % 10}")
            _mark_end(ax, s, t, y, f"C{i % 10}")
    if decorate is not None:
        decorate(ax, flights)
    ax.set_xlabel("mission time since takeoff (min)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} — {group}")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return _save(fig, path)


def _ground_amsl(flights) -> float | None:
    proxy = next((s.proxy for s in flights if s.proxy is not None), None)
    return None if proxy is None else proxy.origin.ground_amsl_m


def _altitude_axes(ax, flights) -> None:
    """A second axis in metres above the map's ground, and the FAA ceiling line on it;
    over a map's terrain, the terrain under each track and the ceiling above it."""
    ground = _ground_amsl(flights)
    if ground is None:
        return
    proxy = next(s.proxy for s in flights if s.proxy is not None)
    if proxy.terrain is not None:
        _terrain_under_tracks(ax, flights, proxy.terrain)
        agl = ax.secondary_yaxis("right", functions=(lambda a: a - ground, lambda h: h + ground))
        agl.set_ylabel("altitude (m above the origin's ground)")
        return
    agl = ax.secondary_yaxis("right", functions=(lambda a: a - ground, lambda h: h + ground))
    agl.set_ylabel("altitude (m above the map's ground)")
    top = max((float(np.nanmax(s.series.alt_amsl_m)) for s in flights if len(s.series.alt_amsl_m)), default=ground)
    ceiling = ground + FAA_CEILING_AGL_M
    if ceiling <= top + 0.25 * (top - ground) + 10.0:   # drawn where it is in sight
        ax.axhline(ceiling, color="tab:red", ls="--", lw=1.0, label=f"ceiling {FAA_CEILING_AGL_M:g} m AGL")


def _terrain_under_tracks(ax, flights, terrain) -> None:
    """The ground under each flight's track (the lowest of them filled) and the FAA
    ceiling above it, against mission time: how high above the terrain it really flew."""
    under = [(i, *thinned(_minutes(s), height_at(terrain, s.series.xyz[:, :2])))
             for i, s in enumerate(flights) if len(s.series.t)]   # i: the flight's colour, as _time_plot gives it
    if not under:
        return
    floor = min(float(g.min()) for _, _, g in under) - 10.0
    for n, (i, t, g) in enumerate(under):
        first = n == 0
        ax.fill_between(t, floor, g, color="tan", alpha=0.5, lw=0, label="terrain under the track" if first else None)
        # one flight: the ceiling in red as over flat ground; several: each above its own track, in its colour
        ax.plot(t, g + FAA_CEILING_AGL_M, color="tab:red" if len(under) == 1 else f"C{i % 10}", ls="--", lw=1.0,
                label=f"ceiling {FAA_CEILING_AGL_M:g} m above the terrain" if first else None)
    ax.set_ylim(bottom=floor)


def smooth_levels(t: np.ndarray, pct: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A battery reported in whole percent as the line through the middle of each step:
    the level is crossed between two reports, so the staircase says less than it shows."""
    t, pct = np.asarray(t, float), np.asarray(pct, float)
    ok = np.isfinite(pct)
    t, pct = t[ok], pct[ok]
    if len(t) < 3:
        return t, pct
    change = np.flatnonzero(np.diff(pct) != 0) + 1
    if not len(change):
        return t, pct
    # Each new level is reached halfway between the last report of the old one and the first of the new.
    mid_t = (t[change - 1] + t[change]) / 2.0
    mid_v = (pct[change - 1] + pct[change]) / 2.0
    return np.concatenate([[t[0]], mid_t, [t[-1]]]), np.concatenate([[pct[0]], mid_v, [pct[-1]]])


def _battery_t0(summary) -> float:
    s = summary.series
    return s.takeoff_s if s.takeoff_s is not None else (s.battery_t[0] if len(s.battery_t) else 0.0)


def battery_plot(group: str, flights, path: Path) -> Path:
    smooth = {id(s): smooth_levels(s.series.battery_t, s.series.battery_pct) for s in flights}
    return _time_plot(group, flights, lambda s: smooth[id(s)][1], "battery remaining (%)", "battery", path,
                      lambda s: (smooth[id(s)][0] - _battery_t0(s)) / 60.0)


def map_plot(group: str, flights, path: Path) -> Path:
    """Top-down local frame: polyhedra (bottom filled, top outlined), flown (solid) and
    planned (dashed, drawn over it) paths with home and waypoint markers, targets
    coloured and shaped by the best DRI class any flight reached; the legend beside the
    map, not over it."""
    fig, ax = _figure((9.5, 7), MAP_MARGINS)
    proxy = next((s.proxy for s in flights if s.proxy is not None), None)
    if proxy is not None:
        b = np.asarray(proxy.boundary)
        ax.fill(b[:, 0], b[:, 1], facecolor="none", edgecolor="red", linewidth=1.2, label="area of interest")
        ax.add_collection(PolyCollection([p.bottom[:, :2] for p in proxy.polyhedra], facecolors="#2e7d32",
                                         alpha=0.25, linewidths=0))
        ax.add_collection(PolyCollection([p.top[:, :2] for p in proxy.polyhedra], facecolors="none",
                                         edgecolors="#1b5e20", linewidths=0.8))
    for i, s in enumerate(flights):
        colour = f"C{i % 10}"
        if len(s.series.xyz):
            (xyz,) = thinned(s.series.xyz, most=4 * MAX_LINE_POINTS)   # a map keeps the turns
            ax.plot(xyz[:, 0], xyz[:, 1], "-", color=colour, linewidth=1.2, alpha=0.75,
                    label=f"{legend_label(s)} flown", zorder=2)
            _mark_end(ax, s, xyz[:, 0], xyz[:, 1], colour)
        if len(s.planned):
            ax.plot(s.planned[:, 0], s.planned[:, 1], "--", color=colour, linewidth=1.0, zorder=3,
                    label=f"{s.label} planned")
            ax.scatter(s.planned[:, 0], s.planned[:, 1], s=9, color=colour, edgecolor="black", linewidths=0.3,
                       zorder=4)
    home = next((s.series.xyz[0] for s in flights if len(s.series.xyz)), None)
    if home is not None:
        ax.plot(home[0], home[1], marker="^", ms=10, color="tab:orange", mec="black", ls="", label="home", zorder=6)
    if any(getattr(s, "failed", False) for s in flights):
        ax.plot([], [], marker="X", ms=10, color="white", mec="black", ls="", label="where a failed flight stopped")
    best: dict[str, tuple[int, object]] = {}
    for s in flights:
        for r in s.dri:
            rank = DRI_RANKS.index(r.dri_class)
            if r.target.name not in best or rank > best[r.target.name][0]:
                best[r.target.name] = (rank, r)
    for rank, r in best.values():
        colour, marker = DRI_STYLE[DRI_RANKS[rank]]
        ax.scatter([r.position[0]], [r.position[1]], s=70, marker=marker, edgecolor="black",
                   color=colour, zorder=5)
        ax.annotate(r.target.name, r.position[:2], xytext=(5, 5), textcoords="offset points", fontsize=9,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7}, zorder=7)
    for cls, (colour, marker) in DRI_STYLE.items():
        if any(DRI_RANKS[rank] == cls for rank, _ in best.values()):
            ax.scatter([], [], s=70, marker=marker, color=colour, edgecolor="black", label=f"target: {cls}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f"planned vs flown — {group}")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return _save(fig, path)


def operation_map(flights: Sequence[tuple[object, int]], path: Path, *, title: str = "") -> Path:
    """Top view of an operation: the trees and area, every sortie's flown track in its
    vehicle's colour (a vehicle's later sorties dashed, then dotted), each home, and
    every sortie's name at its first waypoint. `flights`: (summary, vehicle) pairs."""
    fig, ax = _figure((10, 7.5), MAP_MARGINS)
    proxy = next((s.proxy for s, _ in flights if s.proxy is not None), None)
    if proxy is not None:
        b = np.vstack([proxy.boundary, proxy.boundary[:1]])
        ax.plot(b[:, 0], b[:, 1], color="red", linewidth=1.2, label="area of interest")
        ax.add_collection(PolyCollection([p.bottom[:, :2] for p in proxy.polyhedra], facecolors="#2e7d32",
                                         alpha=0.3, linewidths=0))
    styles = ("-", "--", ":", "-.")
    count: dict[int, int] = {}
    for s, vehicle in flights:
        k = count[vehicle] = count.get(vehicle, -1) + 1
        colour = tuple(c / 255 for c in vehicle_colour(vehicle))
        (xyz,) = thinned(s.series.xyz, most=4 * MAX_LINE_POINTS) if len(s.series.xyz) else (s.series.xyz,)
        if len(xyz):
            ax.plot(xyz[:, 0], xyz[:, 1], styles[k % len(styles)], color=colour, linewidth=1.3,
                    label=legend_label(s), zorder=3)
            _mark_end(ax, s, xyz[:, 0], xyz[:, 1], colour)
            ax.plot(xyz[0, 0], xyz[0, 1], marker="^", ms=11, color=colour, mec="black", ls="", zorder=5)
        if len(s.planned):
            ax.annotate(s.label, s.planned[min(1, len(s.planned) - 1), :2], fontsize=8, zorder=6,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": colour, "alpha": 0.8})
    ax.plot([], [], marker="^", ms=10, color="white", mec="black", ls="", label="home (launch)")
    if any(getattr(s, "failed", False) for s, _ in flights):
        ax.plot([], [], marker="X", ms=10, color="white", mec="black", ls="", label="where a failed flight stopped")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title or f"operation: {len(flights)} sortie(s) on {len(count)} vehicle(s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return _save(fig, path)


def altitude_plot(group: str, flights, path: Path) -> Path:
    return _time_plot(group, flights, lambda s: s.series.alt_amsl_m, "altitude (m AMSL)", "altitude", path,
                      decorate=_altitude_axes)


def distance_plot(group: str, flights, path: Path) -> Path:
    return _time_plot(group, flights, lambda s: s.series.distance_m, "cumulative distance (m)",
                      "distance travelled", path)


DRAW = {"altitude": altitude_plot, "distance": distance_plot, "battery": battery_plot, "map": map_plot}


def draw_figure(kind: str, group: str, flights, path: Path) -> Path:
    """One figure of logs.figure_jobs.KINDS for a FOV group's flights, saved to `path`."""
    return DRAW[kind](group, flights, path)
