"""Lateral detours: the shortest way between two points inside a region of the plane
(the area or the geofence, less the trees a leg flies too low to pass over), lifted to
3D.

The shortest path between two points of a polygon with holes is a polyline whose
inner vertices are reflex vertices of the polygon (corners that point into the free
space), so it is found exactly on the visibility graph: nodes are the two ends and
those vertices, edges the straight segments the region covers, weighted by length;
scipy's Dijkstra picks the path. Its altitudes run linearly with the distance flown
from the leg's start altitude to its end altitude.

A tree is an obstacle for a leg when the leg's lower end is below its top plus the
clearance; its footprint (the xy projection of the solid) buffered by the clearance
is then cut out of the region, so any path outside the cut keeps the clearance
horizontally and hence in 3D. An end inside a cut (a waypoint above a frustum's
sloping side is clear in 3D yet over its buffered footprint) leaves it by the
shortest way out.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import nearest_points, unary_union

from ..geometry.clearance import solids_of
from ..geometry.proxy import ProxyMap

# Detours keep this far inside the fence: room for the autopilot's cross-track error
# (it cuts each corner within the waypoint's 1 m acceptance radius) before the fence.
FENCE_INSET_M = 1.0
_QUAD = 2      # buffer arcs: quarter circles in 2 chords (few waypoints), widened by the chord error
_TOL = 1e-6    # a segment along the region's edge is inside it


def inner_fence(fence_xy: np.ndarray, inset: float = FENCE_INSET_M):
    """The fence polygon ((m, 2) vertices) shrunk by `inset` (mitred: its corners stay
    corners); a shapely geometry."""
    return Polygon(without_spikes(fence_xy)).buffer(-inset, join_style=2)


def without_spikes(ring_xy: np.ndarray) -> np.ndarray:
    """The (m, 2) ring without vertices its neighbours are in line with. A ring that
    runs back along itself (a union of the area and the launch corridor can, where the
    two meet edge to edge) is the same set of points, but a negative buffer treats the
    doubled edge as a wall and cuts the polygon in two there."""
    v = np.asarray(ring_xy, float)[:, :2]
    while len(v) > 3:
        e1, e2 = v - np.roll(v, 1, axis=0), np.roll(v, -1, axis=0) - v
        cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        scale = np.hypot(*e1.T) * np.hypot(*e2.T)
        inline = np.abs(cross) <= 1e-9 * np.maximum(scale, 1e-12)
        if not inline.any():
            break
        v = np.delete(v, np.flatnonzero(inline)[0], axis=0)   # one at a time: its neighbours change
    return v


def obstacles(proxy: ProxyMap, margin: float, z_low: float) -> list[int]:
    """Polyhedra that a path no lower than `z_low` may come within `margin` of: those
    whose top plus the margin stands above it."""
    solids = solids_of(proxy)
    return [int(i) for i in np.flatnonzero(solids.top + margin > z_low + _TOL)]


def free_space(region, proxy: ProxyMap, which, margin: float):
    """`region` less the footprints of polyhedra `which`, each buffered by `margin`
    (widened by the chord error of the arcs, so every point left is `margin` clear)."""
    feet = solids_of(proxy).footprint
    widen = margin / math.cos(math.pi / (4 * _QUAD)) + 1e-2
    cut = [feet[i].buffer(widen, quad_segs=_QUAD) for i in which]
    return region.difference(unary_union(cut)) if cut else region


def shortest_path(region, a, b) -> np.ndarray | None:
    """The shortest polyline ((m, 2), from `a` to `b`) inside `region`, None if the two
    lie in parts of it that do not connect. An end outside the region first goes to
    the nearest point of it.

    Only corners within an ellipse about the two ends (foci) join the graph: a path
    through a corner outside it is longer than the ellipse's string, so a path found
    no longer than that is the shortest; else the ellipse grows to that path's length
    (or doubles, when none was found)."""
    a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    if region.is_empty:
        return None
    part_a, start = _entry(region, a)
    part_b, goal = _entry(region, b)
    if not part_a.equals(part_b):
        return None
    part = orient(part_a, sign=1.0)
    room = part.buffer(_TOL, join_style=2)
    shapely.prepare(room)
    corners, before, after = _reflex_vertices(part)
    reach = np.hypot(*(corners - start).T) + np.hypot(*(corners - goal).T)
    string = 1.5 * float(np.hypot(*(goal - start))) + 10.0
    while True:
        near = reach <= string
        found = _graph_path(room, start, goal, corners[near], before[near], after[near])
        if found is not None and found[1] <= string or near.all():
            break
        # A path found is no shorter than the shortest: its length bounds the next ellipse.
        string = found[1] if found is not None else 2.0 * string
    if found is None:
        return None
    route = [a, *found[0], b]
    keep = [route[0]]
    for p in route[1:]:
        if np.hypot(*(p - keep[-1])) > 1e-9:
            keep.append(p)
    return np.array(keep if len(keep) > 1 else [a, b])


def _graph_path(room, start: np.ndarray, goal: np.ndarray, corners: np.ndarray, before: np.ndarray,
                after: np.ndarray):
    """(polyline from start to goal, its length) on the visibility graph of `corners`
    (with their neighbours on their rings, `before` and `after`) within the prepared
    polygon `room`; None if the graph does not join them.

    A shortest path only bends round a corner it is tangent to (both neighbours on
    one side of the line), so edges that are not are dropped before the costlier
    test that the room covers them."""
    nodes = np.vstack([start, goal, corners])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    ok = _tangent(nodes, i, j, before, after) & _tangent(nodes, j, i, before, after)
    i, j = i[ok], j[ok]
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    ok = shapely.covers(room, lines)
    i, j = i[ok], j[ok]
    # Zero-length edges would vanish from a sparse matrix; a tiny weight keeps them.
    w = np.maximum(np.hypot(*(nodes[j] - nodes[i]).T), 1e-12)
    graph = coo_matrix((w, (i, j)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return None
    order = [1]
    while order[-1] != 0:
        order.append(int(pred[order[-1]]))
    return nodes[order[::-1]], float(dist[1])


def lift(xy: np.ndarray, z_from: float, z_to: float) -> np.ndarray:
    """The (m, 2) polyline with altitudes running linearly with the distance flown
    from `z_from` to `z_to`."""
    xy = np.asarray(xy, float)
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    t = run / run[-1] if run[-1] > 0 else np.zeros(len(xy))
    return np.column_stack([xy, z_from + t * (z_to - z_from)])


def farthest_outside(polygon, path_xy: np.ndarray, step: float = 0.05) -> float:
    """How far (m) the polyline `path_xy` gets outside `polygon` (0 if never): its legs
    sampled every `step` metres, ends included."""
    pts = np.asarray(path_xy, float)[:, :2]
    p, q = pts[:-1], pts[1:]
    # A leg the polygon covers is 0 m outside all along: only the others are sampled.
    covered = np.zeros(len(p), dtype=bool)
    still = np.all(p == q, axis=1)
    covered[still] = shapely.covers(polygon, shapely.points(q[still]))
    covered[~still] = shapely.covers(polygon, shapely.linestrings(np.stack([p[~still], q[~still]], axis=1)))
    samples = [pts[:1]]
    for a, b in zip(p[~covered], q[~covered]):
        k = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
        samples.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    d = shapely.distance(polygon, shapely.points(np.vstack(samples)))
    return float(d.max()) if len(d) else 0.0


def _entry(region, p: np.ndarray):
    """The polygon of `region` that `p` is in, or the nearest one, and the point of it
    the path starts from (p itself, or the nearest point of that polygon)."""
    parts = list(getattr(region, "geoms", [region]))
    point = Point(p)
    part = min(parts, key=point.distance)
    if part.covers(point):
        return part, p
    near = nearest_points(part, point)[0]
    return part, np.array([near.x, near.y])


def _tangent(nodes: np.ndarray, at: np.ndarray, to: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Whether the line from nodes[at] towards nodes[to] leaves both ring neighbours of
    corner nodes[at] on one side (always true at the two ends, nodes 0 and 1)."""
    corner = at >= 2
    if not corner.any():
        return np.ones(len(at), bool)
    k = np.where(corner, at - 2, 0)
    d = nodes[to] - nodes[at]
    p, q = before[k] - nodes[at], after[k] - nodes[at]
    side_p = d[:, 0] * p[:, 1] - d[:, 1] * p[:, 0]
    side_q = d[:, 0] * q[:, 1] - d[:, 1] * q[:, 0]
    scale = 1e-9 * (np.hypot(*d.T) * np.maximum(np.hypot(*p.T), np.hypot(*q.T)) + 1.0)
    return ~corner | (side_p * side_q >= -scale ** 2) | (np.abs(side_p) <= scale) | (np.abs(side_q) <= scale)


def _reflex_vertices(part: Polygon) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices of an oriented polygon (exterior counter-clockwise, holes clockwise:
    the inside on the left) where its boundary turns right — the only corners a
    shortest path bends at — and their neighbours before and after on the ring."""
    out = ([], [], [])
    for ring in [part.exterior, *part.interiors]:
        v = np.asarray(ring.coords)[:-1]
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        e1, e2 = v - prev, nxt - v
        reflex = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < -1e-12
        for acc, arr in zip(out, (v, prev, nxt)):
            acc.append(arr[reflex])
    return tuple(np.vstack(acc) if acc else np.zeros((0, 2)) for acc in out)
