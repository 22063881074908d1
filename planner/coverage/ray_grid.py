"""Which viewpoint sees which target, for many of both at once (Eq. 4.1's pairs).

One compiled pass over a uniform xy grid: the targets are bucketed by cell, so each
viewpoint visits only the cells its FOV cone can reach, and the polyhedra's boxes
(widened by a margin beyond the ray caster's contact tolerance) are bucketed too, so a
ray tests only the polyhedra registered in the cells its xy projection crosses. Any
polyhedron a segment touches has its widened box over a cell the segment crosses, and
each of those is judged by planner.geometry.ray_kernel's own box, slab and triangle tests: the
answer is exactly what casting every pair against every polyhedron gives, in a
fraction of the tests (a forest ray's x-run of boxes holds tens of them; its cells,
a handful).

Most targets are polyhedron vertices, and a ray to one always passes its own
polyhedron's box, whose triangles were half the work. Where that polyhedron is convex
with planar faces and its shrunk copy (the ray caster's) lies inside it, a ray leaving
the vertex outward through one of the faces meeting there (by a margin) cannot meet the
shrunk copy, so its triangles are not tested (own_faces); the answer is the same.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from ..geometry.ray_kernel import blocks

CELL_M = 4.0          # grid cells: about half a crown wide, so a ray crosses few of them
CHUNK = 64            # viewpoints per parallel work item (each keeps one scratch array)
OUTWARD_MARGIN = 1e-5  # cosine by which a ray must leave its own vertex outward to skip its polyhedron
PLANAR_TOLERANCE_M = 1e-7


@numba.njit(cache=True)
def _bucket(lo, hi, x0, y0, cell, nx, ny):
    """CSR lists (starts, items) of the rectangles [lo_i, hi_i] (xy) meeting each cell
    of the nx x ny grid at (x0, y0), cells `cell` wide, row-major (ix * ny + iy)."""
    counts = np.zeros(nx * ny + 1, np.int64)
    for i in range(len(lo)):
        ax, bx = _span(lo[i, 0], hi[i, 0], x0, cell, nx)
        ay, by = _span(lo[i, 1], hi[i, 1], y0, cell, ny)
        for ix in range(ax, bx + 1):
            for iy in range(ay, by + 1):
                counts[ix * ny + iy + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    items = np.empty(starts[-1], np.int64)
    for i in range(len(lo)):
        ax, bx = _span(lo[i, 0], hi[i, 0], x0, cell, nx)
        ay, by = _span(lo[i, 1], hi[i, 1], y0, cell, ny)
        for ix in range(ax, bx + 1):
            for iy in range(ay, by + 1):
                items[fill[ix * ny + iy]] = i
                fill[ix * ny + iy] += 1
    return starts, items


@numba.njit(cache=True)
def _span(a, b, origin, cell, n):
    """The cells (first, last) along one axis that [a, b] meets, clamped to the grid."""
    first = int(math.floor((a - origin) / cell))
    last = int(math.floor((b - origin) / cell))
    return max(first, 0), min(last, n - 1)


@numba.njit(cache=True)
def _in_cone(v, t, tan_half, tol):
    dx, dy = v[0] - t[0], v[1] - t[1]
    return math.sqrt(dx * dx + dy * dy) <= (v[2] - t[2]) * tan_half + tol


@numba.njit(cache=True)
def _cone_cells(v, radius, x0, y0, cell, nx, ny):
    ax, bx = _span(v[0] - radius, v[0] + radius, x0, cell, nx)
    ay, by = _span(v[1] - radius, v[1] + radius, y0, cell, ny)
    return ax, bx, ay, by


@numba.njit(cache=True)
def _clear(o, q, tris, starts, boxes, p_starts, p_items, x0, y0, cell, nx, ny, margin, eps, stamp, ray, skip):
    """Whether segment o -> q meets no triangle of the polyhedra in the cells its xy
    projection crosses (a column at a time: the segment's y extent within each column,
    widened by `margin`) but polyhedron `skip`; each tested once per ray (stamp)."""
    d = q - o
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length <= 2 * eps:
        return True
    t_lo, t_hi = eps / length, 1.0 - eps / length
    xa, xb = min(o[0], q[0]) - margin, max(o[0], q[0]) + margin
    ax, bx = _span(xa, xb, x0, cell, nx)
    for ix in range(ax, bx + 1):
        # The segment's y extent over this column's x interval (clamped to the segment's).
        ca, cb = max(xa, x0 + ix * cell), min(xb, x0 + (ix + 1) * cell)
        if d[0] != 0.0:
            ya = o[1] + d[1] * (min(max((ca - o[0]) / d[0], 0.0), 1.0))
            yb = o[1] + d[1] * (min(max((cb - o[0]) / d[0], 0.0), 1.0))
        else:
            ya, yb = o[1], q[1]
        ay, by = _span(min(ya, yb) - margin, max(ya, yb) + margin, y0, cell, ny)
        for iy in range(ay, by + 1):
            c = ix * ny + iy
            for k in range(p_starts[c], p_starts[c + 1]):
                p = p_items[k]
                if stamp[p] == ray or p == skip:
                    continue
                stamp[p] = ray
                if blocks(o, q, d, tris, starts, boxes[p], p, t_lo, t_hi, eps):
                    return False
    return True


@numba.njit(cache=True)
def _leaves_outward(v, t, normals) -> bool:
    """Whether v - t points out of one of the faces (outward unit normals) meeting at t."""
    ux, uy, uz = v[0] - t[0], v[1] - t[1], v[2] - t[2]
    length = math.sqrt(ux * ux + uy * uy + uz * uz)
    for k in range(len(normals)):
        if ux * normals[k, 0] + uy * normals[k, 1] + uz * normals[k, 2] > OUTWARD_MARGIN * length:
            return True
    return False


@numba.njit(cache=True, parallel=True)
def _cone_counts(views, targets, radius, t_starts, t_items, x0, y0, cell, nx, ny, tan_half, tol):
    counts = np.zeros(len(views), np.int64)
    for i in numba.prange(len(views)):
        v = views[i]
        ax, bx, ay, by = _cone_cells(v, radius[i], x0, y0, cell, nx, ny)
        n = 0
        for ix in range(ax, bx + 1):
            for iy in range(ay, by + 1):
                c = ix * ny + iy
                for k in range(t_starts[c], t_starts[c + 1]):
                    n += _in_cone(v, targets[t_items[k]], tan_half, tol)
        counts[i] = n
    return counts


@numba.njit(cache=True, parallel=True)
def _cone_pairs(views, targets, radius, offsets, t_starts, t_items, tris, starts, boxes, p_starts, p_items,
                x0, y0, cell, nx, ny, tan_half, tol, margin, eps, own, normals):
    cols = np.empty(offsets[-1], np.int64)
    seen = np.zeros(offsets[-1], np.bool_)
    n_chunks = (len(views) + CHUNK - 1) // CHUNK
    for chunk in numba.prange(n_chunks):
        stamp = np.full(len(boxes), -1, np.int64)
        ray = 0
        for i in range(chunk * CHUNK, min(len(views), (chunk + 1) * CHUNK)):
            v = views[i]
            at = offsets[i]
            ax, bx, ay, by = _cone_cells(v, radius[i], x0, y0, cell, nx, ny)
            for ix in range(ax, bx + 1):
                for iy in range(ay, by + 1):
                    c = ix * ny + iy
                    for k in range(t_starts[c], t_starts[c + 1]):
                        j = t_items[k]
                        if not _in_cone(v, targets[j], tan_half, tol):
                            continue
                        cols[at] = j
                        skip = own[j] if own[j] >= 0 and _leaves_outward(v, targets[j], normals[j]) else -1
                        seen[at] = _clear(v, targets[j], tris, starts, boxes, p_starts, p_items,
                                          x0, y0, cell, nx, ny, margin, eps, stamp, ray, skip)
                        ray += 1
                        at += 1
    return cols, seen


def cone_counts(views: np.ndarray, targets: np.ndarray, tan_half: float, *, tolerance: float,
                cell_m: float = CELL_M) -> np.ndarray:
    """(k,) how many targets lie inside each viewpoint's FOV cone (cone_pairs' cone), no
    ray cast: what a call of cone_pairs on those viewpoints enumerates."""
    views = np.ascontiguousarray(views, dtype=float)
    targets = np.ascontiguousarray(targets, dtype=float)
    if not len(views) or not len(targets):
        return np.zeros(len(views), np.int64)
    radius = np.maximum((views[:, 2] - targets[:, 2].min()) * tan_half + tolerance, 0.0) * (1 + 1e-9) + 1e-9
    lo, hi = targets[:, :2].min(0) - cell_m, targets[:, :2].max(0) + cell_m
    nx, ny = (int(v) for v in np.ceil((hi - lo) / cell_m).astype(np.int64) + 1)
    t_starts, t_items = _bucket(targets[:, :2], targets[:, :2], float(lo[0]), float(lo[1]), cell_m, nx, ny)
    return _cone_counts(views, targets, radius, t_starts, t_items, float(lo[0]), float(lo[1]), cell_m, nx, ny,
                        tan_half, tolerance)


def cone_pairs(views: np.ndarray, targets: np.ndarray, tan_half: float, scene, *, tolerance: float,
               eps: float, margin: float, cell_m: float = CELL_M, own=None) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): every viewpoint i and target j with j inside i's FOV cone (horizontal
    distance <= (z_i - z_j) tan_half + tolerance) and the segment between them clear of
    the scene (tris, starts, boxes) as planner.geometry.ray_kernel.clear judges it (ends excluded
    by eps); rows ascending. own: own_faces(...) of the targets, or None."""
    views = np.ascontiguousarray(views, dtype=float)
    targets = np.ascontiguousarray(targets, dtype=float)
    tris, starts, boxes = scene
    radius = np.maximum((views[:, 2] - targets[:, 2].min()) * tan_half + tolerance, 0.0) * (1 + 1e-9) + 1e-9
    # The grid spans the targets and the polyhedra only: a cone or a ray beyond it meets
    # neither (a VWSGA viewpoint kilometres up must not make it kilometres wide).
    lo = np.min(np.concatenate([targets[:, :2], boxes[:, :2]]), axis=0) - margin - cell_m
    hi = np.max(np.concatenate([targets[:, :2], boxes[:, 3:5]]), axis=0) + margin + cell_m
    nx, ny = (int(v) for v in np.ceil((hi - lo) / cell_m).astype(np.int64) + 1)
    x0, y0 = float(lo[0]), float(lo[1])
    t_starts, t_items = _bucket(targets[:, :2], targets[:, :2], x0, y0, cell_m, nx, ny)
    p_starts, p_items = _bucket(np.ascontiguousarray(boxes[:, :2]) - margin, np.ascontiguousarray(boxes[:, 3:5]) + margin,
                                x0, y0, cell_m, nx, ny)
    owner, normals = own if own is not None else (np.full(len(targets), -1, np.int64), np.zeros((len(targets), 3, 3)))
    counts = _cone_counts(views, targets, radius, t_starts, t_items, x0, y0, cell_m, nx, ny, tan_half, tolerance)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    cols, seen = _cone_pairs(views, targets, radius, offsets, t_starts, t_items, tris, starts, boxes,
                             p_starts, p_items, x0, y0, cell_m, nx, ny, tan_half, tolerance, margin, eps,
                             np.ascontiguousarray(owner, dtype=np.int64), np.ascontiguousarray(normals, dtype=float))
    rows = np.repeat(np.arange(len(views), dtype=np.int64), counts)
    return rows[seen], cols[seen]


@numba.njit(cache=True, parallel=True)
def _pairs_clear(views, targets, rows, cols, tris, starts, boxes, p_starts, p_items, x0, y0, cell, nx, ny,
                 margin, eps, own, normals):
    seen = np.zeros(len(rows), np.bool_)
    n_chunks = (len(rows) + CHUNK * 16 - 1) // (CHUNK * 16)
    for chunk in numba.prange(n_chunks):
        stamp = np.full(len(boxes), -1, np.int64)
        ray = 0
        for n in range(chunk * CHUNK * 16, min(len(rows), (chunk + 1) * CHUNK * 16)):
            v, j = views[rows[n]], cols[n]
            skip = own[j] if own[j] >= 0 and _leaves_outward(v, targets[j], normals[j]) else -1
            seen[n] = _clear(v, targets[j], tris, starts, boxes, p_starts, p_items, x0, y0, cell, nx, ny, margin, eps,
                             stamp, ray, skip)
            ray += 1
    return seen


def pairs_clear(views: np.ndarray, targets: np.ndarray, rows: np.ndarray, cols: np.ndarray, scene, *, eps: float,
                margin: float, cell_m: float = CELL_M, own=None) -> np.ndarray:
    """(q,) for given pairs (viewpoint rows[q], target cols[q]): the segment between them
    clear of the scene, exactly as cone_pairs judges the pairs it enumerates (no cone
    test here)."""
    views = np.ascontiguousarray(views, dtype=float)
    targets = np.ascontiguousarray(targets, dtype=float)
    if not len(rows):
        return np.zeros(0, bool)
    tris, starts, boxes = scene
    lo = np.min(np.concatenate([targets[:, :2], boxes[:, :2]]), axis=0) - margin - cell_m   # as cone_pairs'
    hi = np.max(np.concatenate([targets[:, :2], boxes[:, 3:5]]), axis=0) + margin + cell_m
    nx, ny = (int(v) for v in np.ceil((hi - lo) / cell_m).astype(np.int64) + 1)
    p_starts, p_items = _bucket(np.ascontiguousarray(boxes[:, :2]) - margin, np.ascontiguousarray(boxes[:, 3:5]) + margin,
                                float(lo[0]), float(lo[1]), cell_m, nx, ny)
    owner, normals = own if own is not None else (np.full(len(targets), -1, np.int64), np.zeros((len(targets), 3, 3)))
    return _pairs_clear(views, targets, np.ascontiguousarray(rows, np.int64), np.ascontiguousarray(cols, np.int64),
                        tris, starts, boxes, p_starts, p_items, float(lo[0]), float(lo[1]), cell_m, nx, ny, margin, eps,
                        np.ascontiguousarray(owner, dtype=np.int64), np.ascontiguousarray(normals, dtype=float))


def own_faces(polyhedra, scene, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each polyhedron's bottom and top vertices in map order (as Eq. 4.1's targets
    list them after the flat ones): (m,) the scene index of the polyhedron each is a
    vertex of, -1 where the shortcut does not hold (not convex with
    planar faces, or its shrunk copy in `scene` not inside it), and (m, 3, 3) the outward
    unit normals of the three faces meeting at each (two sides, the bottom or top).
    `order`: the map index of each scene polyhedron (planner.geometry.occlusion.scene_order)."""
    tris, starts, _ = scene
    where = np.empty(len(order), np.int64)
    where[order] = np.arange(len(order))
    sizes = np.array([ph.n for ph in polyhedra], dtype=np.int64)
    ring_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    bottom = np.concatenate([np.asarray(ph.bottom, float) for ph in polyhedra] + [np.zeros((0, 3))])
    top = np.concatenate([np.asarray(ph.top, float) for ph in polyhedra] + [np.zeros((0, 3))])
    return _vertex_faces(bottom, top, ring_start, tris, starts, where, PLANAR_TOLERANCE_M)


@numba.njit(cache=True)
def _vertex_faces(bottom, top, ring_start, tris, starts, where, tol):
    """own_faces for every polyhedron p (rings bottom/top[ring_start[p]:ring_start[p + 1]]):
    the face planes (sides, bottom, top; outward unit normals, anchored at a corner),
    eligible when every corner lies within tol of each face it belongs to and on or
    inside every plane, and every shrunk triangle corner strictly inside."""
    owner = np.full(2 * ring_start[-1], -1, np.int64)
    normals = np.zeros((2 * ring_start[-1], 3, 3))
    for p in range(len(ring_start) - 1):
        a, n = ring_start[p], ring_start[p + 1] - ring_start[p]
        if n < 3:
            continue
        b, t = bottom[a:a + n], top[a:a + n]
        planes, anchor = np.zeros((n + 2, 3)), np.zeros((n + 2, 3))
        up_b, up_t = _newell(b), _newell(t)
        ccw = 1.0 if up_b[2] > 0 else -1.0
        for i in range(n):
            j = (i + 1) % n
            planes[i] = ccw * np.cross(b[j] - b[i], t[i] - b[i])
            anchor[i] = b[i]
        planes[n], anchor[n] = -ccw * up_b, b[0]
        planes[n + 1], anchor[n + 1] = ccw * up_t, t[0]
        ok = True
        for f in range(n + 2):
            size = np.sqrt(np.sum(planes[f] ** 2))
            if size <= 1e-12:
                ok = False
                break
            planes[f] /= size
        if not ok:
            continue
        for f in range(n + 2):   # corners: on their faces, inside the others
            for v in range(2 * n):
                c = b[v] if v < n else t[v - n]
                d = np.sum(planes[f] * (c - anchor[f]))
                if f < n:
                    mine = v == f or v == (f + 1) % n or v == n + f or v == n + (f + 1) % n
                else:
                    mine = (v < n) == (f == n)
                if d > tol or (mine and d < -tol):
                    ok = False
            q = where[p]
            for k in range(starts[q], starts[q + 1]):
                for c in range(3):
                    if np.sum(planes[f] * (tris[k, c] - anchor[f])) >= 0.0:
                        ok = False
        if not ok:
            continue
        q = where[p]
        for i in range(n):
            prev = (i - 1) % n
            for row, cap in ((2 * a + i, n), (2 * a + n + i, n + 1)):
                owner[row] = q
                normals[row, 0], normals[row, 1], normals[row, 2] = planes[prev], planes[i], planes[cap]
    return owner, normals


@numba.njit(cache=True)
def _newell(ring):
    """Twice the vector area of a closed 3D ring (its normal, by the right hand)."""
    out = np.zeros(3)
    for i in range(len(ring)):
        out += np.cross(ring[i], ring[(i + 1) % len(ring)])
    return out
