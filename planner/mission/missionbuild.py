"""From a sequenced viewpoint plan to a flyable Mission (Sec. 4.1.3): geodetic
waypoints at absolute altitudes, yaw along the direction of travel, takeoff above the
launch point and RTL or landing at the end."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from ..constraints import Constraints
from ..geometry.geodesy import enu_to_geodetic
from ..geometry.proxy import ProxyMap
from ..geometry.terrain import ground_amsl
from ..plan import ViewpointPlan
from ..route.route import travel_yaw_deg
from .geozones import Zone
from .mission import Mission, Waypoint
from .missionfile import MissionError

ENDS = ("rtl", "land")
# The geofence stands this far outside the area: a lawnmower's turns and a launch point
# at the area's edge stay inside it (QGroundControl's survey leaves a margin too).
FENCE_BUFFER_M = 5.0


def build_mission(plan: ViewpointPlan, order: np.ndarray, proxy: ProxyMap, constraints: Constraints, *,
                  launch_xy: tuple[float, float] = (0.0, 0.0), takeoff_alt_agl: float | None = None,
                  cruise_speed_ms: float = 5.0, end: str = "rtl", acceptance_m: float = 1.0,
                  name: str | None = None) -> Mission:
    """The Mission visiting `plan.points[order]` from a launch at local `launch_xy`.

    Altitudes AMSL are the ground altitude below plus the local z: the map's flat
    ground (Sec. 3.1.1) or its terrain grid at the waypoint (planner/geometry/terrain.py);
    takeoff climbs vertically to `takeoff_alt_agl` (default z_min, the lowest altitude
    the constraints allow) above the ground at the launch point; each waypoint's yaw
    is the heading of the leg flown into it. meta records the algorithm, map, constraints and map origin, so
    the mission file says how it was made."""
    if end not in ENDS:
        raise MissionError(f"end must be one of {', '.join(ENDS)}, got {end!r}")
    if not cruise_speed_ms > 0:
        raise MissionError(f"cruise speed must be positive, got {cruise_speed_ms} m/s")
    order = np.asarray(order, dtype=int)
    if sorted(order.tolist()) != list(range(len(plan.points))):
        raise MissionError(f"order must visit each of the {len(plan.points)} viewpoints once")
    points = np.asarray(plan.points, dtype=float).reshape(-1, 3)[order]
    return mission_from_waypoints(points, plan, proxy, constraints, launch_xy=launch_xy,
                                  takeoff_alt_agl=takeoff_alt_agl, cruise_speed_ms=cruise_speed_ms, end=end,
                                  acceptance_m=acceptance_m, name=name)


def mission_from_waypoints(points: np.ndarray, plan: ViewpointPlan, proxy: ProxyMap, constraints: Constraints, *,
                           launch_xy: tuple[float, float] = (0.0, 0.0), takeoff_alt_agl: float | None = None,
                           cruise_speed_ms: float = 5.0, end: str = "rtl", acceptance_m: float = 1.0,
                           name: str | None = None) -> Mission:
    """The Mission flying the local (k, 3) `points` in this order (build_mission's
    second half; the points may include transit waypoints besides `plan`'s viewpoints)."""
    if end not in ENDS:
        raise MissionError(f"end must be one of {', '.join(ENDS)}, got {end!r}")
    if not cruise_speed_ms > 0:
        raise MissionError(f"cruise speed must be positive, got {cruise_speed_ms} m/s")
    takeoff = constraints.z_min if takeoff_alt_agl is None else float(takeoff_alt_agl)
    if not takeoff > 0:
        raise MissionError(f"takeoff altitude must be positive, got {takeoff} m AGL")
    origin = proxy.origin
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    start = np.array([launch_xy[0], launch_xy[1], takeoff], dtype=float)
    yaw = travel_yaw_deg(points, start)
    # z is a height above the ground below (flat, or the map's terrain there); the
    # geodetic position is that of the point at its altitude AMSL
    ground = ground_amsl(proxy.terrain, origin.ground_amsl_m, points[:, :2])
    launch_amsl = float(ground_amsl(proxy.terrain, origin.ground_amsl_m, [launch_xy])[0])
    up = ground - origin.ground_amsl_m
    lla = enu_to_geodetic(origin, points + np.column_stack([np.zeros((len(points), 2)), up]))
    launch = enu_to_geodetic(origin, np.array([[launch_xy[0], launch_xy[1], launch_amsl - origin.ground_amsl_m]]))[0]
    waypoints = tuple(
        Waypoint(x=float(p[0]), y=float(p[1]), z=float(p[2]), lat_deg=float(g[0]), lon_deg=float(g[1]),
                 alt_amsl_m=float(below) + float(p[2]), yaw_deg=float(h), acceptance_m=acceptance_m)
        for p, g, h, below in zip(points, lla, yaw, ground))
    meta = {
        "algorithm": plan.algorithm,
        "method": plan.method,
        "map": proxy.name,
        "origin": [origin.lat_deg, origin.lon_deg, origin.ground_amsl_m],
        "launch_xy": [float(launch_xy[0]), float(launch_xy[1])],
        # JSON has no infinity: an unlimited ceiling is recorded as null.
        "constraints": {k: float(v) if math.isfinite(v) else None
                        for k, v in dataclasses.asdict(constraints).items()},
        "epsilon_m": float(proxy.epsilon),
        "terrain": _terrain_meta(proxy),
    }
    fence = fence_polygon(proxy, launch_xy)
    fence_lla = enu_to_geodetic(origin, np.column_stack([fence, np.zeros(len(fence))]))
    return Mission(
        name=name or f"{plan.algorithm}-{proxy.name or 'map'}", algorithm=plan.algorithm,
        launch_lat_deg=float(launch[0]), launch_lon_deg=float(launch[1]), launch_amsl_m=launch_amsl,
        takeoff_alt_agl=takeoff, waypoints=waypoints, cruise_speed_ms=float(cruise_speed_ms), end=end, meta=meta,
        fence=tuple((float(g[0]), float(g[1])) for g in fence_lla), zones=no_fly_zones(proxy))


def no_fly_zones(proxy: ProxyMap) -> tuple[Zone, ...]:
    """The map's no-fly zones as the mission's exclusion zones (uploaded with the fence,
    checked before flight, watched in the air: planner.mission.geozones)."""
    zones = []
    for z in proxy.no_fly:
        label = f"no_fly {z.name!r}"
        if z.circle is not None:
            (lat, lon, _), = enu_to_geodetic(proxy.origin, np.array([[z.circle[0], z.circle[1], 0.0]]))
            zones.append(Zone(False, circle=(float(lat), float(lon), float(z.circle[2])), label=label))
        else:
            lla = enu_to_geodetic(proxy.origin, np.column_stack([z.ring, np.zeros(len(z.ring))]))
            zones.append(Zone(False, polygon=tuple((float(a), float(b)) for a, b, _ in lla), label=label))
    return tuple(zones)


def _terrain_meta(proxy: ProxyMap) -> dict:
    """How the mission's altitudes AMSL were made: over flat ground, or over the map's
    terrain grid (z above the terrain below each waypoint)."""
    t = proxy.terrain
    if t is None:
        return {"used": False, "model": "flat", "ground_amsl_m": proxy.origin.ground_amsl_m}
    return {"used": True, "model": "grid", "cell_m": float(t.cell_m), "nodes": [int(n) for n in t.shape],
            "ground_amsl_range_m": [float(t.heights_amsl.min()), float(t.heights_amsl.max())]}


def fence_polygon(proxy: ProxyMap, launch_xy: tuple[float, float], *,
                  buffer_m: float = FENCE_BUFFER_M) -> np.ndarray:
    """The inclusion geofence, local (m, 2) vertices counter-clockwise, not closed: the
    area's boundary `buffer_m` outside it (mitred corners keep its shape), joined by a
    corridor of that width to a launch point that stands farther out."""
    boundary = Polygon(proxy.boundary)
    area = boundary.buffer(buffer_m, join_style=2)
    launch = Point(launch_xy)
    if not area.covers(launch.buffer(buffer_m / 2)):
        # To the area's own edge, not the buffered fence's: off a corner the fence's
        # nearest point is its mitred tip, which a corridor would meet in a point only.
        nearest = boundary.exterior.interpolate(boundary.exterior.project(launch))
        corridor = LineString([launch, nearest]).buffer(buffer_m, join_style=2, cap_style=2)
        area = unary_union([area, corridor, launch.buffer(buffer_m, join_style=2, cap_style=3)])
    area = orient((area if area.geom_type == "Polygon" else area.convex_hull).simplify(0.01), sign=1.0)
    return np.asarray(area.exterior.coords)[:-1]


# MAVLink's MISSION_ITEM_INT carries latitude and longitude as int32 1e-7 degrees (about
# 1.1 cm) and the altitude as a float32: what a vehicle flies is what survives that.
LATLON_QUANTUM_DEG = 1e-7


def written_points(mission: Mission, origin) -> np.ndarray:
    """(k, 3) local x, y and height above the ground of each waypoint as written and
    uploaded: lat/lon rounded to LATLON_QUANTUM_DEG, the altitude to float32, taken back
    to the local frame (planner.geometry.geodesy), so a coverage figure is that of the file."""
    from ..geometry.geodesy import geodetic_to_enu

    if not mission.waypoints:
        return np.zeros((0, 3))
    lla = np.array([[w.lat_deg, w.lon_deg, w.alt_amsl_m] for w in mission.waypoints], float)
    q = np.column_stack([np.round(lla[:, :2] / LATLON_QUANTUM_DEG) * LATLON_QUANTUM_DEG,
                         lla[:, 2].astype(np.float32).astype(float)])
    enu = geodetic_to_enu(origin, q)
    # z AGL: the ENU height less the ground's rise above the origin's at the waypoint
    rise = np.array([w.alt_amsl_m - w.z - origin.ground_amsl_m for w in mission.waypoints])
    return np.column_stack([enu[:, :2], enu[:, 2] - rise])
