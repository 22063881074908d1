"""A map's no-fly zones in the planner (issue 23.1): viewpoints inside one are dropped
before the route is made (what only they saw is then reported missed, as any
uncovered element is), and the route's region is the geofence with the zones cut out,
so a leg that would cross one is flown round it on the shortest way (planner/route/detour.py,
as round a concave notch of the fence), keeping FENCE_INSET_M from its edge.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import unary_union

from ..geometry.proxy import ProxyMap
from ..plan import ViewpointPlan

# A viewpoint or detour keeps this far from a zone's edge: the autopilot's cross-track
# error before the exclusion fence (planner.route.detour.FENCE_INSET_M likewise).
ZONE_MARGIN_M = 1.0


def zone_union(proxy: ProxyMap, grow_m: float = 0.0):
    """The union of the map's no-fly zones grown by `grow_m`, None without any."""
    if not proxy.no_fly:
        return None
    return unary_union([Polygon(z.ring).buffer(grow_m, join_style="mitre") if grow_m else Polygon(z.ring)
                        for z in proxy.no_fly])


def without_no_fly(plan: ViewpointPlan, proxy: ProxyMap) -> ViewpointPlan:
    """`plan` without the viewpoints within ZONE_MARGIN_M of a no-fly zone; stats
    `no_fly_dropped` says how many went (0: the plan itself)."""
    zones = zone_union(proxy, ZONE_MARGIN_M)
    if zones is None or not len(plan.points):
        return plan
    pts = np.asarray(plan.points, float)
    inside = shapely.intersects_xy(zones, pts[:, 0], pts[:, 1])
    if not inside.any():
        return plan
    stats = {**plan.stats, "no_fly_dropped": plan.stats.get("no_fly_dropped", 0) + int(inside.sum())}
    return dataclasses.replace(plan, points=pts[~inside], stats=stats)


def zone_crossed(proxy: ProxyMap, xy: np.ndarray) -> str | None:
    """The name of the first no-fly zone the polyline `xy` ((m, 2)) enters, else None."""
    if not proxy.no_fly or len(xy) < 2:
        return None
    line = shapely.linestrings(np.asarray(xy, float)[:, :2])
    return next((z.name for z in proxy.no_fly if Polygon(z.ring).intersects(line)), None)
