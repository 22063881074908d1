"""Steiner points of VWSGA+ (Sec. 3.2, Eq. 3.3, Algorithm 3).

With every xy distance that Eq. 3.1 uses bounded by d_hat, every altitude is at most
z_sm + z_P + d_hat / tan(a/2) = z_max. The seed bounds segments and the grid spacing;
that alone leaves two gaps, closed here:
- the diagonal of a side quad is longer than its edges, so each side is subdivided
  (bottom and top edge into the same number of pieces, which keeps the sub-quads
  planar) until every pair of corners of every sub-quad is within d_hat;
- a Delaunay triangle of a d_hat grid has a sqrt(2) d_hat diagonal, so after
  triangulating, any edge longer than d_hat is split at its midpoint and the
  triangulation redone until none is.
Segments are subdivided before cut and merge (Algorithm 3 does it after), so the
bridges join subdivided rings; they are then cut into pieces like every other segment.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..constraints import Constraints
from ..construction.graph import STEINER, ProxyGraph
from ..construction.triangulation import Triangulation, constrained_delaunay
from ..geometry.proxy import PlanError, Polyhedron, ProxyError, ProxyMap

MAX_PIECES = 1000  # per polyhedron side; more means the top is inset by about d_hat or more


def checked_d_hat(proxy: ProxyMap, constraints: Constraints) -> float:
    """Eq. 3.3, refusing constraints under which no altitude window exists."""
    z_p = proxy.z_top
    d = constraints.d_hat(z_p)
    if not d > 0:
        raise ProxyError(
            f"d_hat = (z_max {constraints.z_max:g} - z_sm {constraints.z_sm:g} - z_P {z_p:g}) "
            f"* tan(alpha {constraints.alpha_deg:g} / 2) = {d:.3g} m <= 0: z_max must exceed "
            f"z_sm + z_P = {constraints.z_sm + z_p:g} m (the highest polyhedron vertex plus the safety margin)")
    return d


def _pieces(b0, b1, t0, t1, d_hat: float, what: str) -> int:
    """Fewest equal pieces of one side so that every sub-quad's corners are within d_hat."""
    inset = max(np.linalg.norm(b0 - t0), np.linalg.norm(b1 - t1))
    if inset >= d_hat:
        raise ProxyError(f"{what}: top vertex inset {inset:.2f} m from its bottom vertex is not below "
                         f"d_hat = {d_hat:.2f} m, so no vantage point under z_max sees the side face; "
                         f"raise z_max (d_hat grows with z_max - z_sm - z_P, Eq. 3.3)")
    m = max(1, math.ceil(max(np.linalg.norm(b1 - b0), np.linalg.norm(t1 - t0)) / d_hat))
    (bx, by), (dbx, dby), (tx, ty), (dtx, dty) = b0, b1 - b0, t0, t1 - t0
    while m <= MAX_PIECES:
        # Every corner-to-corner vector of sub-quad k is linear in k, so the longest is
        # in the first or the last sub-quad: only those two are measured.
        widest = 0.0
        for k in {0, m - 1}:
            s0, s1 = k / m, (k + 1) / m
            corners = ((bx + s0 * dbx, by + s0 * dby), (bx + s1 * dbx, by + s1 * dby),
                       (tx + s1 * dtx, ty + s1 * dty), (tx + s0 * dtx, ty + s0 * dty))
            for i in range(4):
                for j in range(i + 1, 4):
                    widest = max(widest, math.hypot(corners[i][0] - corners[j][0], corners[i][1] - corners[j][1]))
        if widest <= d_hat:
            return m
        m += 1
    raise ProxyError(f"{what}: side face needs more than {MAX_PIECES} pieces to meet d_hat = {d_hat:.2f} m")


def _split(a: np.ndarray, b: np.ndarray, m: int) -> np.ndarray:
    """m points a, ..., up to but excluding b."""
    return a + (np.arange(m)[:, None] / m) * (b - a)


def subdivide_proxy(proxy: ProxyMap, d_hat: float) -> ProxyMap:
    """Segment subdivision: the same solids, with boundary edges and side faces cut so
    that no edge and no sub-quad corner pair is farther apart than d_hat (xy)."""
    polys = []
    for p, ph in enumerate(proxy.polyhedra):
        b, t = np.asarray(ph.bottom, float), np.asarray(ph.top, float)
        new_b, new_t = [], []
        for i in range(ph.n):
            j = (i + 1) % ph.n
            m = _pieces(b[i, :2], b[j, :2], t[i, :2], t[j, :2], d_hat, f"{ph.name or f'polyhedron {p}'} side {i}")
            new_b.append(_split(b[i], b[j], m))
            new_t.append(_split(t[i], t[j], m))
        polys.append(Polyhedron(np.concatenate(new_b), np.concatenate(new_t), ph.name))
    ring = np.asarray(proxy.boundary, float)[:, :2]
    boundary = np.concatenate([_split(ring[i], ring[(i + 1) % len(ring)],
                                      max(1, math.ceil(np.linalg.norm(ring[(i + 1) % len(ring)] - ring[i]) / d_hat)))
                               for i in range(len(ring))])
    return ProxyMap(boundary, tuple(polys), proxy.origin, proxy.epsilon, proxy.name, dict(proxy.meta))


def _with_points(graph: ProxyGraph, pts: np.ndarray, bridges: np.ndarray | None = None) -> ProxyGraph:
    k = len(pts)
    return ProxyGraph(
        np.concatenate([graph.xy, pts.reshape(-1, 2)]), np.concatenate([graph.kind, np.full(k, STEINER)]),
        np.concatenate([graph.poly, np.full(k, -1)]), np.concatenate([graph.corner, np.full(k, -1)]),
        graph.segments, graph.bridges if bridges is None else bridges, graph.holes)


def add_steiner_points(graph: ProxyGraph, d_hat: float) -> ProxyGraph:
    """Bridges cut into pieces no longer than d_hat, then a d_hat grid over the area
    without the points inside bottom polygons (or within d_hat / 4 of any edge, which
    would only make slivers)."""
    pts, bridges, n = [], [], len(graph.xy)
    for a, b in graph.bridges.tolist():
        m = max(1, math.ceil(np.linalg.norm(graph.xy[b] - graph.xy[a]) / d_hat))
        inner = _split(graph.xy[a], graph.xy[b], m)[1:]
        chain = [a] + list(range(n, n + len(inner))) + [b]
        n += len(inner)
        pts.append(inner)
        bridges += list(zip(chain[:-1], chain[1:]))
    graph = _with_points(graph, np.concatenate(pts) if pts else np.zeros((0, 2)),
                         np.array(bridges, dtype=np.int64).reshape(-1, 2))
    area = graph.xy[graph.kind == 0]
    lo, hi = area.min(0), area.max(0)
    gx = np.arange(lo[0], hi[0] + 1e-9, d_hat)
    gy = np.arange(lo[1], hi[1] + 1e-9, d_hat)
    grid = np.array(np.meshgrid(gx, gy)).reshape(2, -1).T
    keep = shapely.contains_xy(Polygon(area), grid[:, 0], grid[:, 1])
    # Per polygon and per edge through STRtrees: one union of thousands of crowns, or one
    # MultiLineString of every edge, is tested whole against each grid point.
    points = shapely.points(grid[keep])
    holes = shapely.STRtree([Polygon(graph.xy[graph.poly == p]) for p in range(graph.poly.max() + 1)])
    ends = graph.xy[np.concatenate([graph.segments, graph.bridges])]
    edges = shapely.STRtree(shapely.linestrings(ends))
    inside = holes.query(points, predicate="within")[0]    # in a polygon's interior, as contains_xy
    near = edges.query(points, predicate="dwithin", distance=d_hat / 4)[0]
    kept = np.flatnonzero(keep)
    keep[kept[np.concatenate([inside, near])]] = False
    return _with_points(graph, grid[keep])


def refine_long_edges(graph: ProxyGraph, proxy: ProxyMap, d_hat: float, *, max_rounds: int = 30) -> tuple[ProxyGraph, Triangulation]:
    """Triangulate; split every edge longer than d_hat at its midpoint; repeat."""
    for _ in range(max_rounds):
        tri = constrained_delaunay(graph, proxy)
        e = tri.edges()
        long = np.linalg.norm(tri.xyz[e[:, 0], :2] - tri.xyz[e[:, 1], :2], axis=1) > d_hat
        if not long.any():
            return graph, tri
        graph = _with_points(graph, (tri.xyz[e[long, 0], :2] + tri.xyz[e[long, 1], :2]) / 2)
    raise PlanError(f"VWSGA+: triangulation still has edges over d_hat = {d_hat:.2f} m after {max_rounds} rounds")
