"""The picture of a plan before it flies: a top view (trees shaded by height, the area,
the geofence, the route from the launch point, waypoints numbered and coloured by
altitude) beside the altitude profile along the route with z_min, z_max and the
ceiling — what `flighttest plan --figure` writes."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..constraints import Constraints
from ..geometry.geodesy import geodetic_to_enu
from ..geometry.proxy import GeoOrigin, ProxyMap
from ..geometry.terrain import height_at
from ..outfile import save_figure
from .geozones import outline
from .mission import Mission

MAX_LABELS = 60     # waypoint numbers beyond this many would hide the route: label every k-th


def route_xyz(mission: Mission, origin: GeoOrigin) -> np.ndarray:
    """The flown route as local (x, y, height above ground) vertices about `origin` (the
    frame of the waypoints' x, y): the launch, the takeoff climb, every waypoint, then
    the return and descent (RTL) or the landing."""
    launch = geodetic_to_enu(origin, [[mission.launch_lat_deg, mission.launch_lon_deg, origin.ground_amsl_m]])[0]
    lx, ly = float(launch[0]), float(launch[1])
    points = [[lx, ly, 0.0], [lx, ly, mission.takeoff_alt_agl]] + [[w.x, w.y, w.z] for w in mission.waypoints]
    last = points[-1]
    points += [[lx, ly, last[2]], [lx, ly, 0.0]] if mission.end == "rtl" else [[last[0], last[1], 0.0]]
    return np.array(points, dtype=float)


def route_amsl(mission: Mission) -> np.ndarray:
    """The altitude AMSL at each of route_xyz's vertices, as the autopilot flies them:
    the launch's ground, the takeoff, every waypoint, then an RTL's return at the last
    altitude and the launch's ground, or the ground under the last waypoint."""
    launch = mission.launch_amsl_m
    amsl = [launch, launch + mission.takeoff_alt_agl] + [w.alt_amsl_m for w in mission.waypoints]
    last = mission.waypoints[-1] if mission.waypoints else None
    if mission.end == "rtl":
        return np.array(amsl + [amsl[-1], launch])
    return np.array(amsl + [launch if last is None else last.alt_amsl_m - last.z])


def plot_plan(proxy: ProxyMap, mission: Mission, constraints: Constraints, path: str | Path, *,
              title: str = "") -> Path:
    """Write the two-panel PNG of `mission` over `proxy` to `path`."""
    # matplotlib here, not at import: the Rerun plan view shares route_xyz without it.
    from matplotlib import colormaps
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure  # no pyplot: leaves the caller's backend alone

    route = route_xyz(mission, proxy.origin)
    wps = np.array([[w.x, w.y, w.z] for w in mission.waypoints]).reshape(-1, 3)
    fig = Figure(figsize=(15, 6.2), layout="constrained")
    top, side = fig.subplots(1, 2, width_ratios=(1.1, 1))

    heights = [p.z_max for p in proxy.polyhedra]
    trees = Normalize(0.0, max(heights, default=1.0))
    greens = colormaps["Greens"]
    for p in proxy.polyhedra:
        ring = np.vstack([p.bottom[:, :2], p.bottom[:1, :2]])
        top.fill(ring[:, 0], ring[:, 1], color=greens(0.25 + 0.6 * trees(p.z_max)), ec="darkgreen", lw=0.6, zorder=1)
    ring = np.vstack([proxy.boundary, proxy.boundary[:1]])
    top.plot(ring[:, 0], ring[:, 1], color="tab:red", lw=1.6, label="area", zorder=2)
    if mission.fence:
        fence = geodetic_to_enu(proxy.origin, [[lat, lon, proxy.origin.ground_amsl_m] for lat, lon in mission.fence])
        fence = np.vstack([fence[:, :2], fence[:1, :2]])
        top.plot(fence[:, 0], fence[:, 1], color="tab:red", lw=1.0, ls="--", label="geofence", zorder=2)
    for i, zone in enumerate(mission.zones):   # no-fly zones hatched, further inclusions dashed
        ring = outline(zone, proxy.origin)
        if zone.inclusion:
            top.plot(ring[:, 0], ring[:, 1], color="tab:red", lw=1.0, ls="--", zorder=2)
        else:
            top.fill(ring[:, 0], ring[:, 1], facecolor=(0.85, 0.1, 0.1, 0.18), edgecolor="tab:red", hatch="//",
                     lw=1.2, zorder=2, label="no-fly zone" if not any(not z.inclusion for z in mission.zones[:i]) else None)
    top.plot(route[:, 0], route[:, 1], color="0.25", lw=1.0, label="route", zorder=3)
    # The scale spans the altitude window at least: a plan flown at one altitude gets no
    # degenerate colour bar.
    low = min([constraints.z_min, *wps[:, 2]])
    high = max([min(constraints.z_max, constraints.ceiling_agl), *wps[:, 2]])
    altitude = Normalize(low, max(high, low + 1.0))
    dots = top.scatter(wps[:, 0], wps[:, 1], c=wps[:, 2], cmap="viridis", norm=altitude, s=22, zorder=4,
                       edgecolors="k", linewidths=0.3)
    step = max(1, math.ceil(len(wps) / MAX_LABELS))
    for i in range(0, len(wps), step):
        top.annotate(str(i + 1), wps[i, :2], textcoords="offset points", xytext=(3, 3), fontsize=7, zorder=5)
    top.plot(route[0, 0], route[0, 1], marker="^", ms=11, color="tab:orange", mec="k", ls="", label="launch",
             zorder=6)
    top.set_aspect("equal")
    top.set_xlabel("x east (m)")
    top.set_ylabel("y north (m)")
    top.grid(alpha=0.3)
    top.legend(loc="upper left", bbox_to_anchor=(0.0, -0.08), ncols=4, fontsize=8, frameon=False)
    fig.colorbar(dots, ax=top, shrink=0.8, label="waypoint altitude (m AGL)")
    top.set_title(f"{len(wps)} waypoints, trees shaded by height (up to {max(heights, default=0.0):.1f} m)")

    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route[:, :2], axis=0).T))])
    # The route's length as `plan` prints it (3-D, as flown in AMSL), and the horizontal
    # distance the profile's axis runs along: both named, so they are not taken for one.
    flown = np.column_stack([route[:, :2], route_amsl(mission)])
    length = f"route {np.linalg.norm(np.diff(flown, axis=0), axis=1).sum():.1f} m (3-D), {along[-1]:.0f} m horizontal"
    if proxy.terrain is not None:
        _terrain_profile(side, proxy, mission, constraints, route, along)
        side.set_title(f"altitude profile over the terrain: {length}")
        return _save(fig, title or f"{mission.algorithm} plan: {mission.name}", path)
    side.plot(along, route[:, 2], color="0.25", lw=1.2, label="route")
    side.scatter(along[2:2 + len(wps)], wps[:, 2], c=wps[:, 2], cmap="viridis", norm=altitude, s=14, zorder=3)
    levels = [("z_min", constraints.z_min, "tab:blue"), ("z_max", constraints.z_max, "tab:purple"),
              ("ceiling", constraints.ceiling_agl, "tab:red")]
    shown = max(route[:, 2].max(), constraints.z_max if math.isfinite(constraints.z_max) else 0.0) * 1.15 + 1.0
    for name, z, colour in levels:
        if math.isfinite(z) and z <= shown * 1.5:
            side.axhline(z, color=colour, ls="--", lw=1.0, label=f"{name} {z:g} m")
        elif math.isfinite(z):   # far above the route: named, not drawn (it would flatten the profile)
            side.plot([], [], color=colour, ls="--", lw=1.0, label=f"{name} {z:g} m (above the chart)")
    if heights:
        side.axhline(max(heights), color="darkgreen", ls=":", lw=1.0, label=f"tallest tree {max(heights):.1f} m")
    side.set_xlabel("distance along the route (m, horizontal)")
    side.set_ylabel("altitude (m AGL)")
    side.set_ylim(0.0, None)
    side.grid(alpha=0.3)
    side.legend(fontsize=8, loc="lower right")
    side.set_title(f"altitude profile: {length}")
    return _save(fig, title or f"{mission.algorithm} plan: {mission.name}", path)


def _save(fig, title: str, path: str | Path) -> Path:
    fig.suptitle(title)
    path = Path(path)
    return save_figure(fig, path, dpi=110)


def _terrain_profile(side, proxy: ProxyMap, mission: Mission, constraints: Constraints, route: np.ndarray,
                     along: np.ndarray) -> None:
    """The profile in true altitudes: the terrain under the route, the route as flown
    (straight in AMSL between its vertices; an RTL's return at the last altitude AMSL),
    and z_min and the ceiling above the terrain."""
    amsl = route_amsl(mission)
    d = np.linspace(0.0, along[-1], max(2, min(4000, int(along[-1] / proxy.terrain.cell_m) + 2)))
    xy = np.column_stack([np.interp(d, along, route[:, 0]), np.interp(d, along, route[:, 1])])
    ground = height_at(proxy.terrain, xy)
    base = float(ground.min()) - 10.0
    side.fill_between(d, base, ground, color="tan", alpha=0.8, label="terrain under the route", zorder=1)
    side.plot(along, amsl, color="0.25", lw=1.2, label="route", zorder=3)
    side.plot(d, ground + constraints.z_min, color="tab:blue", ls="--", lw=1.0, label=f"z_min {constraints.z_min:g} m")
    if math.isfinite(constraints.ceiling_agl):
        side.plot(d, ground + constraints.ceiling_agl, color="tab:red", ls="--", lw=1.0,
                  label=f"ceiling {constraints.ceiling_agl:g} m")
    side.set_xlabel("distance along the route (m, horizontal)")
    side.set_ylabel("altitude (m AMSL)")
    side.set_ylim(base, None)
    side.grid(alpha=0.3)
    side.legend(fontsize=8, loc="best")
