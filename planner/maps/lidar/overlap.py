"""Make detected crowns a valid polyhedron layout: inside the area with a margin,
pairwise disjoint with a gap. Boxes that mostly overlap are merged (bounding box of
both, the taller height); boxes that overlap a little are separated by cutting both at
the middle of the overlap along the shallower axis, so they stay boxes. Outlines
("contour" shape) keep the taller crown whole and cut the gap out of the shorter one."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon, box as shapely_box


def separate_boxes(boxes: np.ndarray, heights: np.ndarray, *, extent: tuple[float, float, float, float],
                   gap: float, merge_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """`boxes` (n, 4) as (x0, y0, x1, y1), x0 < x1, y0 < y1, with `heights` (n,) ->
    the same kind of arrays, clipped `gap` inside `extent` and at least `gap` apart."""
    b = np.asarray(boxes, float).copy()
    h = np.asarray(heights, float).copy()
    ex0, ey0, ex1, ey1 = extent
    b[:, [0, 1]] = np.maximum(b[:, [0, 1]], [ex0 + gap, ey0 + gap])
    b[:, [2, 3]] = np.minimum(b[:, [2, 3]], [ex1 - gap, ey1 - gap])
    alive = (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
    queue = list(np.flatnonzero(alive)[::-1])
    while queue:
        i = queue.pop()
        if not alive[i]:
            continue
        for j in _touching(b, alive, i, gap):
            if not _overlap_area(b[i], b[j], gap) > 0:
                continue  # an earlier cut already moved them apart
            inter = _overlap_area(b[i], b[j], 0.0)
            smaller = min(_area(b[i]), _area(b[j]))
            if inter > merge_fraction * smaller or not _cut(b, i, j, gap):
                b[i] = [min(b[i, 0], b[j, 0]), min(b[i, 1], b[j, 1]),
                        max(b[i, 2], b[j, 2]), max(b[i, 3], b[j, 3])]
                h[i] = max(h[i], h[j])
                alive[j] = False
                queue.append(i)  # i grew: check it against everyone again
                break
    return b[alive], h[alive]


def _touching(b: np.ndarray, alive: np.ndarray, i: int, gap: float) -> np.ndarray:
    """Indices of live boxes closer than `gap` to box i (overlapping included)."""
    near = ((b[:, 0] < b[i, 2] + gap) & (b[:, 2] > b[i, 0] - gap)
            & (b[:, 1] < b[i, 3] + gap) & (b[:, 3] > b[i, 1] - gap) & alive)
    near[i] = False
    return np.flatnonzero(near)


def _overlap_area(a: np.ndarray, c: np.ndarray, gap: float) -> float:
    w = min(a[2], c[2]) - max(a[0], c[0]) + gap
    h = min(a[3], c[3]) - max(a[1], c[1]) + gap
    return max(w, 0.0) * max(h, 0.0)


def _area(a: np.ndarray) -> float:
    return float((a[2] - a[0]) * (a[3] - a[1]))


def _cut(b: np.ndarray, i: int, j: int, gap: float) -> bool:
    """Cut boxes i and j apart at the middle of their overlap, along the axis where the
    overlap is shallower; False (nothing changed) if a box would vanish."""
    depth = [min(b[i, 2], b[j, 2]) - max(b[i, 0], b[j, 0]),
             min(b[i, 3], b[j, 3]) - max(b[i, 1], b[j, 1])]
    axis = int(np.argmin(depth))
    lo, hi = axis, axis + 2
    first, second = (i, j) if b[i, lo] + b[i, hi] <= b[j, lo] + b[j, hi] else (j, i)
    middle = 0.5 * (max(b[i, lo], b[j, lo]) + min(b[i, hi], b[j, hi]))
    new_first_hi, new_second_lo = middle - gap / 2, middle + gap / 2
    if new_first_hi <= b[first, lo] or new_second_lo >= b[second, hi]:
        return False
    b[first, hi], b[second, lo] = new_first_hi, new_second_lo
    return True


def separate_outlines(outlines: list[np.ndarray], heights: np.ndarray, *, area: Polygon,
                      gap: float, min_area: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Outline polygons (k, 2) with `heights` -> valid, CCW, disjoint outlines `gap`
    apart and `gap` inside the `area` polygon; the taller crown wins contested ground,
    pieces smaller than `min_area` are dropped."""
    frame = area.buffer(-gap, join_style="mitre")
    kept: list[Polygon] = []
    kept_heights = []
    for k in np.argsort(-np.asarray(heights), kind="stable"):
        shape = shapely.make_valid(Polygon(outlines[k])).intersection(frame)
        for other in kept:
            if shape.distance(other) < gap:
                shape = shape.difference(other.buffer(gap, join_style="mitre"))
        piece = _largest_polygon(shape)
        if piece is not None and piece.area >= max(min_area, 1e-9) \
                and all(piece.distance(other) >= gap * 0.999 for other in kept):
            kept.append(piece)
            kept_heights.append(heights[k])
    outlines_out = [np.asarray(shapely.geometry.polygon.orient(p, 1.0).exterior.coords)[:-1]
                    for p in kept]
    return outlines_out, np.asarray(kept_heights, float)


def clip_boxes(boxes: np.ndarray, heights: np.ndarray, *, area: Polygon, gap: float,
               min_area: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Disjoint boxes (n, 4) -> outlines (k, 2) kept `gap` inside a non-rectangular
    `area`: a box inside stays a box, one across the edge becomes its part inside."""
    frame = area.buffer(-gap, join_style="mitre")
    outlines, kept = [], []
    for (x0, y0, x1, y1), height in zip(boxes, heights):
        piece = _largest_polygon(shapely_box(x0, y0, x1, y1).intersection(frame))
        if piece is not None and piece.area >= max(min_area, 1e-9):
            outlines.append(np.asarray(shapely.geometry.polygon.orient(piece, 1.0).exterior.coords)[:-1])
            kept.append(height)
    return outlines, np.asarray(kept, float)


def _largest_polygon(shape) -> Polygon | None:
    """The largest polygon part of a geometry, without holes (a hole in a crown is
    still occluded from most viewpoints, so it is filled)."""
    parts = [g for g in getattr(shape, "geoms", [shape]) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return None
    return Polygon(max(parts, key=lambda g: g.area).exterior).simplify(0.0)  # drop collinear
