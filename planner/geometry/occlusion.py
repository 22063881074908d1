"""Line of sight past the polyhedra of a geometric proxy (the ray casting of Eq. 4.1).

A segment is blocked when it passes through the interior of a polyhedron; touching
the surface (ending on a face, grazing an edge, running along a vertical wall seen
edge-on from above it) does not block. VWSGA puts viewpoints exactly above polyhedron
vertices, so such contacts are the rule, not an accident. Implementation: each
polyhedron is shrunk by `eps` (every vertex moved eps inwards along its corner's
bisector, bottom up and top down) and its surface triangulated (two triangles per
side quad, constrained triangulations of the bottom and top polygons, so non-convex
frustums are exact); a segment is blocked when its open interior (end points excluded
by eps) meets one of those triangles. Many rays go to the numba-compiled kernel
(planner.geometry.ray_kernel: every core, an early exit per segment, a bounding-box test per
polyhedron), a few to the same tests in numpy; callers that cast many rays in a small
area pass only the polyhedra there (local_scene).
"""
from __future__ import annotations

import sys

import numpy as np
import triangle

from .proxy import Polyhedron, ProxyError, ProxyMap
from .rings import signed_area2, strictly_convex

PARALLEL_WORK = 20_000_000   # rays x polyhedra boxes above which the rays are cast on every core


def polygon_triangles(xy: np.ndarray, *, what: str = "polygon") -> np.ndarray:
    """(t, 3) vertex indices of a triangulation of the simple polygon `xy` (n, 2), convex
    or not (constrained Delaunay by `triangle`, no added vertices)."""
    n = len(xy)
    if n == 3:
        return np.array([[0, 1, 2]])
    if strictly_convex(xy):   # a fan from vertex 0 (most crowns): no triangulator call
        k = np.arange(1, n - 1)
        return np.column_stack([np.zeros(n - 2, np.int64), k, k + 1])
    seg = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    out = triangle.triangulate({"vertices": np.asarray(xy, float), "segments": seg}, "pQ")
    if len(out["vertices"]) != n or "triangles" not in out:
        raise ProxyError(f"{what}: polygon is self-intersecting or degenerate")
    return out["triangles"]


def _inset_ring(xy: np.ndarray, d: float) -> np.ndarray:
    """Move every vertex of a simple ring d inwards along its corner's bisector (a miter
    offset: the same vertex count, each edge moved d inwards)."""
    n = len(xy)
    nxt, prv = np.arange(1, n + 1) % n, np.arange(-1, n - 1) % n   # np.roll's neighbours, as indices (cheaper)
    area2 = signed_area2(xy)
    e_next = xy[nxt] - xy
    e_next /= np.sqrt(e_next[:, 0] ** 2 + e_next[:, 1] ** 2)[:, None]
    left = np.empty_like(e_next)   # inward edge normals
    left[:, 0], left[:, 1] = -e_next[:, 1] * np.sign(area2), e_next[:, 0] * np.sign(area2)
    miter = left[prv] + left
    miter /= np.sqrt(miter[:, 0] ** 2 + miter[:, 1] ** 2)[:, None]
    return xy + miter * (d / (miter[:, 0] * left[:, 0] + miter[:, 1] * left[:, 1]))[:, None]


def polyhedron_triangles(poly: Polyhedron, *, shrink: float = 0.0) -> np.ndarray:
    """(t, 3, 3) surface triangles of one frustum (side quads, bottom and top faces),
    optionally shrunk by `shrink` metres towards its interior."""
    n = poly.n
    b, t = np.array(poly.bottom, float), np.array(poly.top, float)
    if shrink > 0:
        b[:, :2], b[:, 2] = _inset_ring(b[:, :2], shrink), b[:, 2] + shrink
        t[:, :2], t[:, 2] = _inset_ring(t[:, :2], shrink), t[:, 2] - shrink
    name = poly.name or "polyhedron"
    return frustum_triangles(b, t, polygon_triangles(b[:, :2], what=f"{name} bottom"),
                             polygon_triangles(t[:, :2], what=f"{name} top"))


def frustum_triangles(b: np.ndarray, t: np.ndarray, bottom: np.ndarray, top: np.ndarray) -> np.ndarray:
    """(t, 3, 3) the side quads of rings b and t (n, 3) as triangles, then the bottom and
    top faces by their triangulations (vertex indices (., 3) into b and t)."""
    n = len(b)
    i, j = np.arange(n), (np.arange(n) + 1) % n
    sides = np.concatenate([np.stack([b[i], b[j], t[j]], 1), np.stack([b[i], t[j], t[i]], 1)])
    return np.concatenate([sides, b[bottom], t[top]])


def _scene(proxy: ProxyMap, shrink: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All surface triangles, per-polyhedron start offsets and axis-aligned boxes, the
    polyhedra in order of their boxes' west edges (not map order); cached
    on the proxy per `shrink` (maps are immutable, and every coverage figure of a plan
    casts against the same scene)."""
    return _ordered_scene(proxy, shrink)[0]


def scene_order(proxy: ProxyMap, shrink: float) -> np.ndarray:
    """(P,) the map index of each of _scene's polyhedra, in the scene's order."""
    return _ordered_scene(proxy, shrink)[1]


def _ordered_scene(proxy: ProxyMap, shrink: float):
    """(_scene's tuple, scene_order's array), built once per proxy and shrink."""
    cache = scene_cache(proxy)
    if shrink not in cache:
        tris = [polyhedron_triangles(p, shrink=shrink) for p in proxy.polyhedra]
        if not tris:
            cache[shrink] = (np.zeros((0, 3, 3)), np.zeros(1, np.int64), np.zeros((0, 6))), np.zeros(0, np.int64)
        else:
            boxes = np.array([np.concatenate([t.reshape(-1, 3).min(0), t.reshape(-1, 3).max(0)]) for t in tris])
            # In order of the boxes' west edges: a segment needs only the run of them
            # its x extent can meet (ray_kernel.clear finds it by bisection).
            west = np.argsort(boxes[:, 0], kind="stable")
            tris, boxes = [tris[i] for i in west], boxes[west]
            starts = np.concatenate([[0], np.cumsum([len(t) for t in tris])]).astype(np.int64)
            cache[shrink] = (np.concatenate(tris), starts, boxes), west
    return cache[shrink]


def scene_cache(proxy: ProxyMap) -> dict:
    """What is built once per proxy for its ray casting (maps are immutable), kept on it."""
    cache = getattr(proxy, "_ray_scenes", None)
    if cache is None:
        cache = {}
        try:
            object.__setattr__(proxy, "_ray_scenes", cache)
        except (AttributeError, TypeError):
            pass   # not cached: each call builds its scene anew
    return cache


def polyhedra_near(boxes: np.ndarray, lo, hi, margin: float) -> np.ndarray:
    """Indices of the boxes that meet the xy rectangle [lo, hi] widened by `margin`: the
    polyhedra a segment with both ends inside it can meet."""
    return np.flatnonzero((boxes[:, 0] <= hi[0] + margin) & (boxes[:, 3] >= lo[0] - margin) &
                          (boxes[:, 1] <= hi[1] + margin) & (boxes[:, 4] >= lo[1] - margin))


def local_scene(scene, lo, hi, margin: float):
    """The part of a scene (tris, starts, boxes) of polyhedra_near(lo, hi, margin)."""
    tris, starts, boxes = scene
    inside = polyhedra_near(boxes, lo, hi, margin)
    faces = np.concatenate([np.arange(starts[p], starts[p + 1]) for p in inside] + [np.zeros(0, np.int64)])
    local_starts = np.concatenate([[0], np.cumsum(starts[inside + 1] - starts[inside])]).astype(np.int64)
    return np.ascontiguousarray(tris[faces]), local_starts, np.ascontiguousarray(boxes[inside])


# Ray x polyhedron-box tests below which numpy casts a batch: it is ~8x slower per ray
# than the kernel, but the kernel's start (numba's import and code load) is ~1 s.
SMALL_WORK = 500_000


def _visible(origins, targets, mask, tris, starts, boxes, eps):
    """(k, m) bool line of sight for the pairs in `mask` (False elsewhere): a few rays
    in numpy, many by the compiled kernel, on every core for very many (each pair on its
    own, so the answer does not depend on how)."""
    pi, pj = np.nonzero(mask)
    out = np.zeros(mask.shape, dtype=np.bool_)
    work = len(pi) * len(boxes)
    if work < SMALL_WORK and "planner.geometry.ray_kernel" not in sys.modules:   # once started, the kernel is cheaper
        out[pi, pj] = clear_segments(origins[pi], targets[pj], tris, starts, boxes, eps)
        return out
    from . import ray_kernel

    # Threads pay for many rays only: a parallel call waits for every thread, and on a busy
    # machine a small one waits a scheduler slice for nothing.
    cast = ray_kernel.clear_pairs_parallel if work >= PARALLEL_WORK else ray_kernel.clear_pairs
    out[pi, pj] = cast(origins, targets, pi, pj, tris, starts, boxes, eps)
    return out


def _dot(x, y):
    return x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1] + x[:, 2] * y[:, 2]


def _cross(x, y):
    return np.column_stack([x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1], x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2],
                            x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]])


def _hits(o, d, tri, t_lo, t_hi) -> np.ndarray:
    """Row-wise ray_kernel.segment_hits_triangle: the same Moller-Trumbore tests and
    tolerances, in the same arithmetic order."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = _cross(d, e2)
    det = _dot(e1, p)
    scale = np.sqrt(_dot(e1, e1) * _dot(e2, e2))
    solid = np.abs(det) > 1e-12 * scale * np.sqrt(_dot(d, d))   # else parallel or degenerate: no hit
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - tri[:, 0]
        u = _dot(s, p) * inv
        q = _cross(s, e1)
        v = _dot(d, q) * inv
        t = _dot(e2, q) * inv
        return solid & (u >= -1e-12) & (u <= 1.0 + 1e-12) & (v >= -1e-12) & (u + v <= 1.0 + 1e-12) & \
            (t > t_lo) & (t < t_hi)


def _runs(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, k) of every k in first[row] <= k < last[row]."""
    counts = np.maximum(last - first, 0)
    row = np.repeat(np.arange(len(first)), counts)
    return row, np.repeat(first, counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)


def clear_segments(o, q, tris, starts, boxes, eps, *, batch: int = 500_000) -> np.ndarray:
    """(n,) whether each segment o[i] -> q[i] (ends excluded by eps) meets no triangle of
    the scene: ray_kernel.clear_pairs in numpy, the same box and triangle tests, for
    batches too small to be worth numba's start. In a west-ordered scene (_scene) each
    segment is paired only with the run of boxes its x extent can meet, as the kernel does."""
    o, q = np.asarray(o, float).reshape(-1, 3), np.asarray(q, float).reshape(-1, 3)
    clear = np.ones(len(o), dtype=bool)
    d = q - o
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    live = np.flatnonzero(length > 2 * eps)
    if not len(live) or not len(boxes):
        return clear
    lo, hi = np.minimum(o, q), np.maximum(o, q)
    t_lo, t_hi = eps / length, 1.0 - eps / length
    west = boxes[:, 0]
    ordered = bool(np.all(west[1:] >= west[:-1]))
    widest = float((boxes[:, 3] - boxes[:, 0]).max())
    for rows in np.array_split(live, len(live) * (1 if ordered else len(boxes)) // batch + 1):
        if ordered:
            at, poly = _runs(np.searchsorted(west, lo[rows, 0] - widest - 2 * eps),
                             np.searchsorted(west, hi[rows, 0] + 2 * eps, side="right"))
        else:
            at, poly = (a.ravel() for a in np.meshgrid(np.arange(len(rows)), np.arange(len(boxes)), indexing="ij"))
        ray = rows[at]
        near = ((hi[ray] >= boxes[poly, :3] - eps) & (lo[ray] <= boxes[poly, 3:] + eps)).all(1)
        ray, poly = ray[near], poly[near]
        pair, face = _runs(starts[poly], starts[poly + 1])
        ray = ray[pair]
        hit = _hits(o[ray], d[ray], tris[face], t_lo[ray], t_hi[ray])
        clear[ray[hit]] = False
    return clear


def line_of_sight(
    proxy: ProxyMap,
    origins: np.ndarray,
    targets: np.ndarray,
    *,
    eps: float = 1e-6,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """(k, m) bool: True where the segment origins[i] -> targets[j] passes through the
    interior of no polyhedron (contacts within `eps` of a surface do not block). `mask` (k, m) restricts the work to the pairs that matter (e.g. those in
    the FOV cone); pairs outside it are returned False."""
    origins = np.ascontiguousarray(np.atleast_2d(origins), dtype=float)
    targets = np.ascontiguousarray(np.atleast_2d(targets), dtype=float)
    if origins.shape[-1] != 3 or targets.shape[-1] != 3:
        raise ValueError("origins and targets must be (n, 3) arrays")
    if mask is None:
        mask = np.ones((len(origins), len(targets)), dtype=bool)
    tris, starts, boxes = _scene(proxy, float(eps))
    return _visible(origins, targets, np.ascontiguousarray(mask, dtype=bool), tris, starts, boxes, float(eps))

