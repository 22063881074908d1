"""Ground targets for a map nobody surveyed (a generated one), so that a rehearsal on
it has something to judge DRI by (Sec. 5.1: people in the open, at a crown's edge
and under a crown, as Fig. 5.1's targets A-H span the occlusion levels).

The sites are found from the map's own geometry, the same for the same map: the
open site is the point of the area farthest from every polyhedron; the partial one
stands 1 m outside the tallest polyhedron's footprint on the side facing the area's
centre; the heavy one under the widest crown. Each is a person-sized box (0.5 x 1.8
m lying, 0.5 m high), in the targets.json form of docs/mcap-format.md."""
from __future__ import annotations

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from ..geometry.geodesy import enu_to_geodetic
from ..geometry.proxy import ProxyMap

PERSON = {"kind": "person", "width_m": 0.5, "length_m": 1.8, "height_m": 0.5}


def target_sites(proxy: ProxyMap) -> list[dict]:
    """Up to three targets.json entries: T1 in the open, T2 at a crown's edge, T3 under a
    crown (fewer on a map without polyhedra)."""
    area = Polygon(proxy.boundary)
    inner = area.buffer(-1.0) if area.buffer(-1.0).area > 0 else area
    sites = []
    trees = [Polygon(p.bottom[:, :2]) for p in proxy.polyhedra]
    crowns = unary_union(trees) if trees else None
    # the open site: a grid point of the area as far from every footprint as can be
    x0, y0, x1, y1 = inner.bounds
    step = max((x1 - x0), (y1 - y0)) / 60.0 or 1.0
    xs, ys = np.meshgrid(np.arange(x0, x1 + step, step), np.arange(y0, y1 + step, step))
    grid = [Point(x, y) for x, y in zip(xs.ravel(), ys.ravel()) if inner.contains(Point(x, y))]
    if grid:
        best = max(grid, key=lambda q: crowns.distance(q) if crowns is not None else -q.distance(inner.centroid))
        sites.append(("T1", best.x, best.y, "none", "in the open, farthest from every crown"))
    if proxy.polyhedra:
        tall = max(range(len(proxy.polyhedra)), key=lambda i: proxy.polyhedra[i].z_max)
        foot = trees[tall]
        toward = np.asarray(inner.centroid.coords[0]) - np.asarray(foot.centroid.coords[0])
        toward = toward / (np.linalg.norm(toward) or 1.0)
        edge = foot.exterior.interpolate(foot.exterior.project(Point(*(np.asarray(foot.centroid.coords[0])
                                                                       + toward * 1e4))))
        spot = Point(*(np.asarray(edge.coords[0]) + toward * 1.0))
        if inner.contains(spot) and not crowns.contains(spot):
            sites.append(("T2", spot.x, spot.y, "partial", f"1 m outside the tallest crown ({_name(proxy, tall)})"))
        wide = max(range(len(proxy.polyhedra)), key=lambda i: trees[i].area)
        under = trees[wide].representative_point()
        sites.append(("T3", under.x, under.y, "heavy", f"under the widest crown ({_name(proxy, wide)})"))
    out = []
    for name, x, y, occlusion, description in sites:
        lat, lon, _ = enu_to_geodetic(proxy.origin, np.array([[x, y, 0.0]]))[0]
        out.append({"name": name, **PERSON, "x": round(float(x), 2), "y": round(float(y), 2),
                    "lat_deg": float(lat), "lon_deg": float(lon), "occlusion": occlusion,
                    "description": description})
    return out


def _name(proxy: ProxyMap, i: int) -> str:
    return proxy.polyhedra[i].name or f"polyhedron {i}"
