"""The numba-compiled ray caster behind planner.geometry.occlusion: segment against triangle
(Moller-Trumbore) and segments against a scene of shrunk polyhedra, with a bounding-box
test per polyhedron and an early exit per segment. In a module of its own so that
numba is imported (and its compiled code loaded, about a second) only by work big enough
to need it; planner.geometry.occlusion casts small batches in numpy with the same tests."""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def segment_hits_triangle(o, d, a, b, c, t_lo, t_hi) -> bool:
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


@numba.njit(cache=True, nogil=True)
def west_run(boxes) -> float:
    """The widest box (x extent) when the boxes are in order of their west edges, as
    planner.geometry.occlusion builds its scenes; -1 when they are not (then every box is tested)."""
    widest = 0.0
    for p in range(len(boxes)):
        if p and boxes[p, 0] < boxes[p - 1, 0]:
            return -1.0
        widest = max(widest, boxes[p, 3] - boxes[p, 0])
    return widest


@numba.njit(cache=True, nogil=True)
def clear(o, q, tris, starts, boxes, eps, widest) -> bool:
    """Whether segment o -> q (ends excluded by eps) meets no triangle of the scene. With
    the boxes in order of their west edges and `widest` (west_run) >= 0, only the run of
    them whose x extent can meet the segment's is tested."""
    if widest < 0:
        return clear_among(o, q, tris, starts, boxes, np.arange(len(boxes)), eps)
    lo, hi = west_span(boxes[:, 0], o, q, widest, eps)
    return clear_among(o, q, tris, starts, boxes, np.arange(lo, hi), eps)


@numba.njit(cache=True, nogil=True)
def west_span(west, a, b, widest, eps):
    """(lo, hi): the run west[lo:hi] of boxes (sorted by their west edges, none wider than
    `widest`) whose x extent can meet segment a-b's, widened by eps each way."""
    lo = np.searchsorted(west, min(a[0], b[0]) - widest - 2 * eps)
    hi = np.searchsorted(west, max(a[0], b[0]) + 2 * eps, side="right")
    return lo, hi


@numba.njit(cache=True, nogil=True)
def clear_among(o, q, tris, starts, boxes, polys, eps) -> bool:
    """clear against the polyhedra `polys` of the scene only."""
    d = np.empty(3)
    for a in range(3):
        d[a] = q[a] - o[a]
    length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length <= 2 * eps:
        return True
    t_lo, t_hi = eps / length, 1.0 - eps / length
    for p in polys:
        if blocks(o, q, d, tris, starts, boxes[p], p, t_lo, t_hi, eps):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def blocks(o, q, d, tris, starts, box, p, t_lo, t_hi, eps) -> bool:
    """Whether segment o -> q (d = q - o; t_lo < t < t_hi) meets a triangle of
    polyhedron p, whose box is `box`: the box overlap and slab tests first."""
    for a in range(3):
        lo, hi = min(o[a], q[a]), max(o[a], q[a])
        if hi < box[a] - eps or lo > box[a + 3] + eps:
            return False
    if not _passes_through(o, d, box, eps):
        return False
    for f in range(starts[p], starts[p + 1]):
        if segment_hits_triangle(o, d, tris[f, 0], tris[f, 1], tris[f, 2], t_lo, t_hi):
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _passes_through(o, d, box, eps) -> bool:
    """Whether segment o + t d, t in [0, 1], passes through the box widened by eps (the
    slab test): a long oblique ray's bounding box meets many boxes its line misses, and
    each would cost its triangles. Conservative: the box holds every triangle of its
    polyhedron, so a segment that meets one of them passes."""
    t0, t1 = 0.0, 1.0
    for a in range(3):
        if d[a] == 0.0:   # parallel to this slab: the overlap test already put it inside
            continue
        inv = 1.0 / d[a]
        ta, tb = (box[a] - eps - o[a]) * inv, (box[a + 3] + eps - o[a]) * inv
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1 + 1e-12:
            return False
    return True


@numba.njit(cache=True, nogil=True)   # callers may cast tiles from several threads at once
def clear_pairs(origins, targets, pi, pj, tris, starts, boxes, eps):
    out = np.zeros(len(pi), dtype=np.bool_)
    widest = west_run(boxes)
    for n in range(len(pi)):
        out[n] = clear(origins[pi[n]], targets[pj[n]], tris, starts, boxes, eps, widest)
    return out


@numba.njit(cache=True, parallel=True)
def clear_pairs_parallel(origins, targets, pi, pj, tris, starts, boxes, eps):
    out = np.zeros(len(pi), dtype=np.bool_)
    widest = west_run(boxes)
    for n in numba.prange(len(pi)):
        out[n] = clear(origins[pi[n]], targets[pj[n]], tris, starts, boxes, eps, widest)
    return out
