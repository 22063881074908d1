"""Line of sight past the polyhedra of a geometric proxy (the ray casting of Eq. 4.1).

A segment is blocked when it passes through the interior of a polyhedron; touching
the surface (ending on a face, grazing an edge, running along a vertical wall seen
edge-on from above it) does not block. VWSGA puts viewpoints exactly above polyhedron
vertices, so such contacts are the rule, not an accident. Implementation: each
polyhedron is shrunk by `eps` (every vertex moved eps inwards along its corner's
bisector, bottom up and top down) and its surface triangulated (two triangles per
side quad, constrained triangulations of the bottom and top polygons, so non-convex
frustums are exact); a segment is blocked when its open interior (end points excluded
by eps) meets one of those triangles. The kernel is numba-compiled, casts the pairs on every core, with an early exit
per segment and a bounding-box test per polyhedron; callers that cast many rays in a
small area pass it only the polyhedra there (local_scene).
"""
from __future__ import annotations

import numba
import numpy as np
import triangle

from .proxy import Polyhedron, ProxyError, ProxyMap

PARALLEL_WORK = 20_000_000   # rays x polyhedra boxes above which the rays are cast on every core


def polygon_triangles(xy: np.ndarray, *, what: str = "polygon") -> np.ndarray:
    """(t, 3) vertex indices of a triangulation of the simple polygon `xy` (n, 2), convex
    or not (constrained Delaunay by `triangle`, no added vertices)."""
    n = len(xy)
    if n == 3:
        return np.array([[0, 1, 2]])
    seg = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    out = triangle.triangulate({"vertices": np.asarray(xy, float), "segments": seg}, "pQ")
    if len(out["vertices"]) != n or "triangles" not in out:
        raise ProxyError(f"{what}: polygon is self-intersecting or degenerate")
    return out["triangles"]


def _inset_ring(xy: np.ndarray, d: float) -> np.ndarray:
    """Move every vertex of a simple ring d inwards along its corner's bisector (a miter
    offset: the same vertex count, each edge moved d inwards)."""
    area2 = np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    e_next = np.roll(xy, -1, 0) - xy
    e_next /= np.linalg.norm(e_next, axis=1, keepdims=True)
    left = np.column_stack([-e_next[:, 1], e_next[:, 0]]) * np.sign(area2)  # inward edge normals
    n_prev, n_next = np.roll(left, 1, 0), left
    miter = n_prev + n_next
    miter /= np.linalg.norm(miter, axis=1, keepdims=True)
    return xy + miter * (d / np.sum(miter * n_next, axis=1))[:, None]


def polyhedron_triangles(poly: Polyhedron, *, shrink: float = 0.0) -> np.ndarray:
    """(t, 3, 3) surface triangles of one frustum (side quads, bottom and top faces),
    optionally shrunk by `shrink` metres towards its interior."""
    n = poly.n
    b, t = np.array(poly.bottom, float), np.array(poly.top, float)
    if shrink > 0:
        b[:, :2], b[:, 2] = _inset_ring(b[:, :2], shrink), b[:, 2] + shrink
        t[:, :2], t[:, 2] = _inset_ring(t[:, :2], shrink), t[:, 2] - shrink
    i, j = np.arange(n), (np.arange(n) + 1) % n
    sides = np.concatenate([np.stack([b[i], b[j], t[j]], 1), np.stack([b[i], t[j], t[i]], 1)])
    name = poly.name or "polyhedron"
    bottom = b[polygon_triangles(b[:, :2], what=f"{name} bottom")]
    top = t[polygon_triangles(t[:, :2], what=f"{name} top")]
    return np.concatenate([sides, bottom, top])


def _scene(proxy: ProxyMap, shrink: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All surface triangles, per-polyhedron start offsets and axis-aligned boxes; cached
    on the proxy per `shrink` (maps are immutable, and every coverage figure of a plan
    casts against the same scene)."""
    cache = getattr(proxy, "_ray_scenes", None)
    if cache is None:
        cache = {}
        try:
            object.__setattr__(proxy, "_ray_scenes", cache)
        except (AttributeError, TypeError):
            pass
    if shrink not in cache:
        tris = [polyhedron_triangles(p, shrink=shrink) for p in proxy.polyhedra]
        if not tris:
            cache[shrink] = np.zeros((0, 3, 3)), np.zeros(1, np.int64), np.zeros((0, 6))
        else:
            starts = np.concatenate([[0], np.cumsum([len(t) for t in tris])]).astype(np.int64)
            boxes = np.array([np.concatenate([t.reshape(-1, 3).min(0), t.reshape(-1, 3).max(0)]) for t in tris])
            cache[shrink] = np.concatenate(tris), starts, boxes
    return cache[shrink]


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


@numba.njit(cache=True, nogil=True)
def _segment_hits_triangle(o, d, a, b, c, t_lo, t_hi) -> bool:
    """Moller-Trumbore: does o + t d, t in (t_lo, t_hi), touch triangle abc (edges included)?"""
    e1x, e1y, e1z = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    e2x, e2y, e2z = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    px, py, pz = d[1] * e2z - d[2] * e2y, d[2] * e2x - d[0] * e2z, d[0] * e2y - d[1] * e2x
    det = e1x * px + e1y * py + e1z * pz
    scale = np.sqrt((e1x * e1x + e1y * e1y + e1z * e1z) * (e2x * e2x + e2y * e2y + e2z * e2z))
    if abs(det) <= 1e-12 * scale * np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]):
        return False  # parallel or degenerate: a grazing segment does not hide the target
    inv = 1.0 / det
    sx, sy, sz = o[0] - a[0], o[1] - a[1], o[2] - a[2]
    u = (sx * px + sy * py + sz * pz) * inv
    if u < -1e-12 or u > 1.0 + 1e-12:
        return False
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
    if v < -1e-12 or u + v > 1.0 + 1e-12:
        return False
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t_lo < t < t_hi


def _visible(origins, targets, mask, tris, starts, boxes, eps):
    """(k, m) bool line of sight for the pairs in `mask` (False elsewhere); many pairs
    are cast on every core (each on its own, so the answer does not depend on how)."""
    pi, pj = np.nonzero(mask)
    out = np.zeros(mask.shape, dtype=np.bool_)
    # Threads pay for many rays only: a parallel call waits for every thread, and on a busy
    # machine a small one waits a scheduler slice for nothing.
    cast = _clear_pairs_parallel if len(pi) * len(boxes) >= PARALLEL_WORK else _clear_pairs
    out[pi, pj] = cast(origins, targets, pi, pj, tris, starts, boxes, eps)
    return out


@numba.njit(cache=True, nogil=True)
def _clear(o, q, tris, starts, boxes, eps) -> bool:
    """Whether segment o -> q (ends excluded by eps) meets no triangle of the scene."""
    return _clear_among(o, q, tris, starts, boxes, np.arange(len(boxes)), eps)


@numba.njit(cache=True, nogil=True)
def _clear_among(o, q, tris, starts, boxes, polys, eps) -> bool:
    """_clear against the polyhedra `polys` of the scene only."""
    d = np.empty(3)
    for a in range(3):
        d[a] = q[a] - o[a]
    length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length <= 2 * eps:
        return True
    t_lo, t_hi = eps / length, 1.0 - eps / length
    for p in polys:
        box = boxes[p]
        outside = False
        for a in range(3):
            lo, hi = min(o[a], q[a]), max(o[a], q[a])
            if hi < box[a] - eps or lo > box[a + 3] + eps:
                outside = True
                break
        if outside:
            continue
        for f in range(starts[p], starts[p + 1]):
            if _segment_hits_triangle(o, d, tris[f, 0], tris[f, 1], tris[f, 2], t_lo, t_hi):
                return False
    return True


@numba.njit(cache=True, nogil=True)   # callers may cast tiles from several threads at once
def _clear_pairs(origins, targets, pi, pj, tris, starts, boxes, eps):
    out = np.zeros(len(pi), dtype=np.bool_)
    for n in range(len(pi)):
        out[n] = _clear(origins[pi[n]], targets[pj[n]], tris, starts, boxes, eps)
    return out


@numba.njit(cache=True, parallel=True)
def _clear_pairs_parallel(origins, targets, pi, pj, tris, starts, boxes, eps):
    out = np.zeros(len(pi), dtype=np.bool_)
    for n in numba.prange(len(pi)):
        out[n] = _clear(origins[pi[n]], targets[pj[n]], tris, starts, boxes, eps)
    return out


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

