"""Does a map belong to a mission? A mission flown with a map from another site would
be watched against trees that are not there (every clearance kilometres long), so a
map whose area does not hold the mission is refused before anything flies or is drawn.

The mission fits when its home lies within `MAX_HOME_DISTANCE_M` of the area and every
waypoint lies inside the geofence the planner draws for that home (the area
`FENCE_BUFFER_M` outside its boundary, with a corridor out to the launch point), give
or take `tolerance_m` for the coordinates' rounding in the mission file."""
from __future__ import annotations

import numpy as np
from shapely.geometry import Point, Polygon

from ..geometry.geodesy import geodetic_to_enu
from ..geometry.proxy import ProxyMap
from .mission import Mission
from .missionbuild import fence_polygon

MAX_HOME_DISTANCE_M = 10_000.0   # the pre-flight check's own limit between home and any item


def map_mismatch(mission: Mission, proxy: ProxyMap, *, tolerance_m: float = 2.0) -> str | None:
    """Why `proxy` is not the map of `mission` (naming both and the distance), or None."""
    origin = proxy.origin
    home = geodetic_to_enu(origin, np.array([[mission.launch_lat_deg, mission.launch_lon_deg,
                                              mission.launch_amsl_m]]))[0]
    area = Polygon(proxy.boundary)
    where = (f"map '{proxy.name or 'unnamed'}' (origin {origin.lat_deg:.6f}, {origin.lon_deg:.6f}) and mission "
             f"'{mission.name}' (home {mission.launch_lat_deg:.6f}, {mission.launch_lon_deg:.6f})")
    home_off = area.distance(Point(home[:2]))
    if not np.isfinite(home_off) or home_off > MAX_HOME_DISTANCE_M:
        return (f"the map does not hold the mission: {where}: the mission's home is {_km(home_off)} from the "
                "map's area (is this the map the mission was planned on?)")
    if not mission.waypoints:
        return None
    fence = Polygon(fence_polygon(proxy, (float(home[0]), float(home[1]))))
    xyz = geodetic_to_enu(origin, np.array([[w.lat_deg, w.lon_deg, w.alt_amsl_m] for w in mission.waypoints]))
    off = np.array([fence.distance(Point(p[:2])) for p in xyz])
    worst = int(np.argmax(off))
    if off[worst] > tolerance_m:
        return (f"the map does not hold the mission: {where}: waypoint {worst + 1} of {len(off)} lies "
                f"{_km(off[worst])} outside the map's area and its fence ({int((off > tolerance_m).sum())} "
                "waypoint(s) outside; is this the map the mission was planned on?)")
    return None


def _km(metres: float) -> str:
    return f"{metres / 1000:,.1f} km" if metres >= 1000 else f"{metres:.1f} m"
