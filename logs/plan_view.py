"""A plan in Rerun before it flies (`flighttest show PLAN`): the map, the route from the
launch point with its waypoints numbered and coloured by altitude, the geofence, the same
on the map view, and the altitude profile along the route with z_min, z_max and the
ceiling — the 3D counterpart of `flighttest plan --figure`."""
from __future__ import annotations

import math

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from planner.geometry.geodesy import enu_to_geodetic, geodetic_to_enu
from planner.geometry.proxy import GeoOrigin, ProxyMap
from planner.mission.geozones import outline, outline_lat_lon
from planner.mission.mission import Mission
from planner.mission.missionfile import mission_origin
from planner.mission.plan_figure import MAX_LABELS, route_amsl, route_xyz

from .terrain_frame import draped

ROUTE_RGB, LAUNCH_RGB, FENCE_RGB, NOFLY_RGB = (70, 70, 70), (255, 140, 0), (220, 30, 30), (150, 0, 60)
SHOWN_LABELS = 20   # waypoint labels drawn in 3D; a bigger plan's show on hover, where they do not overlap
LIMITS = (("z_min", (31, 119, 180)), ("z_max", (148, 103, 189)), ("ceiling_agl", (214, 39, 40)))


def altitude_colours(z: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours from low (dark blue) to high (yellow) over z's own range."""
    z = np.asarray(z, dtype=float)
    low, high = (float(z.min()), float(z.max())) if len(z) else (0.0, 1.0)
    f = (z - low) / max(high - low, 1e-6)
    stops = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float)
    k = np.clip(f * (len(stops) - 1), 0.0, len(stops) - 1 - 1e-9)
    i = k.astype(int)
    return (stops[i] + (stops[i + 1] - stops[i]) * (k - i)[:, None]).astype(np.uint8)


def limits(mission: Mission) -> dict[str, float]:
    """The constraints the planner recorded in the mission's meta (finite ones only)."""
    recorded = mission.meta.get("constraints", {}) if isinstance(mission.meta, dict) else {}
    return {name: float(recorded[name]) for name, _ in LIMITS
            if isinstance(recorded.get(name), (int, float)) and math.isfinite(recorded[name])}


def log_plan(rec: rr.RecordingStream, mission: Mission, proxy: ProxyMap | None) -> None:
    """Log `mission` (and `proxy`'s trees, when given) as static entities under
    /world/plan, /geo/plan and the profile under /profile on the `route_m` timeline."""
    origin: GeoOrigin = proxy.origin if proxy is not None else mission_origin(mission)
    route = route_xyz(mission, origin)
    wps = np.array([[w.x, w.y, w.z] for w in mission.waypoints], dtype=float).reshape(-1, 3)
    heights = wps[:, 2].copy()   # labels, colours and the profile: above the ground
    seen = route
    if proxy is not None and proxy.terrain is not None:   # 3D in true altitudes, over the terrain it is drawn on
        seen = np.column_stack([route[:, :2], route_amsl(mission) - origin.ground_amsl_m])
        wps[:, 2] = [w.alt_amsl_m - origin.ground_amsl_m for w in mission.waypoints]
    segments = np.stack([seen[:-1], seen[1:]], axis=1)
    above = (route[:-1, 2] + route[1:, 2]) / 2
    rec.log("world/plan/route", rr.LineStrips3D(list(segments), colors=altitude_colours(above), radii=[0.12]),
            static=True)
    step = max(1, math.ceil(len(wps) / MAX_LABELS))
    rec.log("world/plan/waypoints", rr.Points3D(
        wps, colors=altitude_colours(heights), radii=[0.5] * len(wps),
        labels=[f"{i + 1}: {z:.1f} m" if i % step == 0 else "" for i, z in enumerate(heights)],
        show_labels=len(wps) <= SHOWN_LABELS), static=True)   # more would overlap: on hover then
    rec.log("world/plan/launch", rr.Points3D([seen[0]], colors=[LAUNCH_RGB], radii=[1.2], labels=["launch"],
                                             show_labels=True), static=True)
    if mission.fence:
        fence = geodetic_to_enu(origin, [[lat, lon, origin.ground_amsl_m] for lat, lon in mission.fence])
        fence[:, 2] = 0.0
        ring = np.vstack([fence, fence[:1]])
        rec.log("world/plan/geofence", rr.LineStrips3D([ring if proxy is None else draped(proxy, ring)],
                                                       colors=[FENCE_RGB], radii=[0.2]), static=True)
        rec.log("geo/plan/geofence", rr.GeoLineStrings(lat_lon=[[(lat, lon) for lat, lon in
                                                                 (*mission.fence, mission.fence[0])]],
                                                       colors=[FENCE_RGB], radii=rr.Radius.ui_points(2.0)),
                static=True)
    for i, zone in enumerate(mission.zones):   # no-fly zones (and further inclusion zones)
        kind = "inclusion" if zone.inclusion else "nofly"
        flat = outline(zone, origin)
        ring = np.column_stack([flat, np.zeros(len(flat))])
        colour = FENCE_RGB if zone.inclusion else NOFLY_RGB
        rec.log(f"world/plan/{kind}/{i}", rr.LineStrips3D([ring if proxy is None else draped(proxy, ring)],
                                                          colors=[colour], radii=[0.3], labels=[zone.describe()]),
                static=True)
        rec.log(f"geo/plan/{kind}/{i}", rr.GeoLineStrings(lat_lon=[outline_lat_lon(zone)], colors=[colour],
                                                          radii=rr.Radius.ui_points(3.0)), static=True)
    lla = enu_to_geodetic(origin, route)
    rec.log("geo/plan/route", rr.GeoLineStrings(lat_lon=[lla[:, :2]], colors=[ROUTE_RGB],
                                                radii=rr.Radius.ui_points(2.0)), static=True)
    rec.log("geo/plan/waypoints", rr.GeoPoints(lat_lon=[(w.lat_deg, w.lon_deg) for w in mission.waypoints],
                                               colors=altitude_colours(heights),
                                               radii=rr.Radius.ui_points(5.0)), static=True)
    _profile(rec, mission, route)


def _profile(rec: rr.RecordingStream, mission: Mission, route: np.ndarray) -> None:
    """Height above ground against metres along the route (horizontal), beside the
    recorded altitude limits, as a 2D drawing with its own axes in metres: a time
    series view would number its x axis as a timeline (#0, #100, ...), not in metres.
    Rerun's 2D y axis points down, so heights are drawn negated, and exaggerated so that
    the profile is about half as tall as it is long (the ticks give true metres)."""
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route[:, :2], axis=0).T))])
    height = route[:, 2]
    bounds = limits(mission)
    near = [z for name, z in bounds.items() if name != "ceiling_agl"]
    top = max([float(height.max()) if len(height) else 1.0, *near]) * 1.15 + 1.0
    if bounds.get("ceiling_agl", math.inf) <= 1.5 * top:   # in sight: drawn; far above: named at the top
        top = max(top, bounds["ceiling_agl"] * 1.05)
    right = max(float(along[-1]), 1.0)
    k = max(1.0, 0.5 * right / top)   # vertical exaggeration
    line = lambda pts: np.column_stack([pts[:, 0], -k * pts[:, 1]])  # noqa: E731  (x, height) -> 2D
    rec.log("profile/height", rr.LineStrips2D([line(np.column_stack([along, height]))], colors=[ROUTE_RGB],
                                              radii=[rr.Radius.ui_points(1.5)], labels=["route (m AGL)"]), static=True)
    rec.log("profile/waypoints", rr.Points2D(line(np.column_stack([along, height]))[2:2 + mission.n],
                                             colors=altitude_colours(height[2:2 + mission.n]),
                                             radii=[rr.Radius.ui_points(3.0)]), static=True)
    for name, colour in LIMITS:
        if name in bounds:
            z = min(bounds[name], top)
            rec.log(f"profile/{name}", rr.LineStrips2D([[(0.0, -k * z), (right, -k * z)]], colors=[colour],
                                                       labels=[f"{name.replace('_agl', '')} {bounds[name]:g} m"
                                                               + (" (above)" if bounds[name] > top else "")],
                                                       radii=[rr.Radius.ui_points(1.0)]), static=True)
    # The axes, in metres: along the route (x) and above the ground (y), with round ticks.
    rec.log("profile/axes", rr.LineStrips2D([[(0.0, 0.0), (right, 0.0)], [(0.0, 0.0), (0.0, -k * top)]],
                                            colors=[(150, 150, 150)], radii=[rr.Radius.ui_points(0.8)]), static=True)
    xt, yt = _ticks(right), _ticks(top)
    marks = [((x, 0.0), f"{x:g} m") for x in xt] + [((0.0, -k * y), f"{y:g} m AGL") for y in yt]
    if k > 1.5:
        marks.append(((right, -k * top), f"heights drawn x{k:.0f}"))
    rec.log("profile/ticks", rr.Points2D([m[0] for m in marks], labels=[m[1] for m in marks],
                                         radii=[rr.Radius.ui_points(2.0)], colors=[(150, 150, 150)],
                                         show_labels=True), static=True)


def _ticks(span: float, most: int = 6) -> list[float]:
    """Round tick values from 0 to `span`: steps of 1, 2 or 5 times a power of ten."""
    raw = span / most
    power = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    step = next(k * power for k in (1, 2, 5, 10) if k * power >= raw)
    return [round(k * step, 6) for k in range(int(span / step) + 1)]


def plan_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(origin="/world", name="plan: map, route, waypoints, geofence"),
                     rrb.MapView(origin="/geo", name="plan on the map"), row_shares=[3, 2]),
        rrb.Spatial2DView(origin="/profile", name="height above the ground (m) along the route (m, horizontal)"),
        column_shares=[3, 2]), rrb.TimePanel(state="collapsed"))
