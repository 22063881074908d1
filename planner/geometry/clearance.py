"""Clearance between a flown path and the solid polyhedra of a proxy (exact 3D distance).

A polyhedron of the terrain model (Sec. 3.1.1) is a solid bounded by its bottom face on
the ground, its planar top face and its side quadrilaterals (b_i, b_i+1, t_i+1, t_i).
Its boundary is triangulated once (each quad split along b_i t_i+1; top and bottom by
a constrained Delaunay triangulation of their xy rings, which uses only the rings'
vertices), and the distance of a segment to the solid is the distance to that surface,
or 0 when the segment crosses it. For one segment and one triangle that distance is
exact: 0 if the segment pierces the triangle, else the least of (a) each segment end's
distance to the triangle's plane where it projects inside the triangle and (b) the
segment's distance to each of the triangle's three edges (closest points between two
segments). A segment that never crosses a surface lies wholly inside or wholly outside
a solid; the first vertex of a path is tested for inside-ness by ray parity, and a
connected path that starts outside can only enter a solid by crossing its surface.

Every (segment, polyhedron) pair is first bounded below by the distance between their
axis-aligned boxes (the pairs near enough found with an STRtree of the polyhedra's
boxes); exact distances are computed only where that bound is under the horizon (the
clearance margin), and then, within a growing reach, until the least exact distance
found is below every remaining bound — so the reported minimum is exact while
the work stays proportional to the pairs that are near each other. All of it is numpy
over pairs: hundreds of legs by hundreds of polyhedra cost milliseconds.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points, unary_union

from ..constraints import DEFAULT_CLEARANCE_M
from .proxy import ProxyMap
from .rings import strictly_convex

_EPS = 1e-12
# Ray for the inside test: nearly vertical, skewed so that it misses shared edges.
_RAY = np.array([0.0123456789, 0.0314159265, 1.0])
_CHUNK = 200_000   # (segment, triangle) pairs evaluated at once


@dataclass(frozen=True, eq=False)
class Solids:
    """A proxy's polyhedra as boundary triangles: `tri` (T, 3, 3), `owner` (T,) the
    polyhedron index of each, `start` (P + 1,) offsets of each polyhedron's triangles,
    `box` (P, 6) xmin, ymin, zmin, xmax, ymax, zmax, `top` (P,) highest vertex z,
    `footprint` the xy projection of each solid (bottom, top and side faces' hulls)."""

    tri: np.ndarray
    owner: np.ndarray
    start: np.ndarray
    box: np.ndarray
    top: np.ndarray
    footprint: tuple

    @property
    def n(self) -> int:
        return len(self.box)

    @functools.cached_property
    def tree(self) -> shapely.STRtree:
        """STRtree of the xy boxes (the spatial index every pair search starts from)."""
        return shapely.STRtree(shapely.box(self.box[:, 0], self.box[:, 1], self.box[:, 3], self.box[:, 4]))


@dataclass(frozen=True, eq=False)
class ClearanceReport:
    """Clearance of a polyline (n vertices, n - 1 legs) from a proxy's polyhedra.

    min_m: least 3D distance of any leg to any polyhedron (exact; inf without
    polyhedra; 0 where a leg touches or enters one). leg / polyhedron: where it is
    (None without polyhedra). depth_m: for that leg, how far below the polyhedron's
    highest vertex the leg runs where it passes over the polyhedron's footprint (0
    unless it enters it). per_leg_m (n - 1,): each leg's least distance to any
    polyhedron within `horizon` (inf where none is nearer), per_leg_poly its
    polyhedron (-1 where none). pairs: (leg, polyhedron, distance) of every pair
    closer than the horizon, as three arrays."""

    min_m: float
    leg: int | None
    polyhedron: int | None
    depth_m: float
    per_leg_m: np.ndarray
    per_leg_poly: np.ndarray
    horizon: float
    pairs: tuple = field(default_factory=lambda: (np.zeros(0, int), np.zeros(0, int), np.zeros(0)))

    def violations(self, margin: float) -> np.ndarray:
        """Indices of legs closer than `margin` to some polyhedron (touching counts
        whatever the margin; a micrometre of rounding does not)."""
        limit = max(float(margin) - 1e-6, 1e-9)
        return np.flatnonzero(self.per_leg_m < limit)


def solids_of(proxy: ProxyMap) -> Solids:
    """Triangulated boundaries and boxes of `proxy`'s (validated) polyhedra; cached on
    the proxy object since maps are immutable."""
    cached = getattr(proxy, "_clearance_solids", None)
    if cached is not None:
        return cached
    tris, owner, start, boxes, tops, feet = [], [], [0], [], [], []
    for p, ph in enumerate(proxy.polyhedra):
        b = np.asarray(ph.bottom, dtype=float)
        t = np.asarray(ph.top, dtype=float)
        n = len(b)
        faces = []
        for i in range(n):
            j = (i + 1) % n
            faces.append((b[i], b[j], t[j]))
            faces.append((b[i], t[j], t[i]))
        convex = strictly_convex(b) and strictly_convex(t)
        faces += _fan_triangles(b) if convex else _cap_triangles(b)
        faces += _fan_triangles(t) if convex else _cap_triangles(t)
        arr = np.array(faces, dtype=float)
        tris.append(arr)
        owner.append(np.full(len(arr), p))
        start.append(start[-1] + len(arr))
        allv = np.vstack([b, t])
        boxes.append(np.concatenate([allv.min(axis=0), allv.max(axis=0)]))
        tops.append(float(allv[:, 2].max()))
        if convex:   # the top stands over the bottom (validated): the shadow is their hull
            feet.append(shapely.convex_hull(shapely.multipoints(allv[:, :2])))
            continue
        hulls = [shapely.convex_hull(shapely.multipoints(np.vstack([b[[i, (i + 1) % n], :2],
                                                                   t[[i, (i + 1) % n], :2]])))
                 for i in range(n)]
        feet.append(unary_union([Polygon(b[:, :2]), Polygon(t[:, :2]), *hulls]))
    solids = Solids(
        tri=np.concatenate(tris) if tris else np.zeros((0, 3, 3)),
        owner=np.concatenate(owner) if owner else np.zeros(0, int),
        start=np.array(start), box=np.array(boxes).reshape(-1, 6), top=np.array(tops), footprint=tuple(feet))
    try:
        object.__setattr__(proxy, "_clearance_solids", solids)
    except (AttributeError, TypeError):
        pass
    return solids


def _fan_triangles(ring: np.ndarray) -> list:
    """Triangles of a convex planar face: a fan from its first vertex (any triangulation
    of a planar face is the same surface; a crown's faces mostly are convex)."""
    return [(ring[0], ring[k], ring[k + 1]) for k in range(1, len(ring) - 1)]


def _cap_triangles(ring: np.ndarray) -> list:
    """Triangles of a planar face from its xy ring (vertices only, no Steiner points),
    lifted back to the ring's 3D vertices."""
    polys = shapely.constrained_delaunay_triangles(Polygon(ring[:, :2])).geoms
    out = []
    for tri in polys:
        corners = np.asarray(tri.exterior.coords)[:3]
        idx = [int(np.argmin(np.linalg.norm(ring[:, :2] - c, axis=1))) for c in corners]
        out.append(tuple(ring[k] for k in idx))
    return out


# ----------------------------------------------------------------------------- kernels

def _dot(a, b):
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _cross(a, b):
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _seg_seg(p1, q1, p2, q2):
    """Least distance between segments p1q1 and p2q2 (rows), closest-point method
    (clamped parameters); degenerate first segments (points) allowed."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    denom = a * e - b * b
    point = a <= _EPS
    safe_a = np.where(point, 1.0, a)
    safe_e = np.where(e <= _EPS, 1.0, e)
    s = np.where(denom > _EPS * np.maximum(a * e, 1.0), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0),
                                                             0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0, np.clip(-c / safe_a, 0.0, 1.0), np.where(t > 1, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    s = np.where(point, 0.0, s)
    t = np.where(point, np.clip(f / safe_e, 0.0, 1.0), t)
    gap = (p1 + d1 * s[:, None]) - (p2 + d2 * t[:, None])
    return np.sqrt(_dot(gap, gap))


def _plane_inside(x, a, b, c, n, n_len):
    """|distance of x to the triangle's plane| where x projects inside it, else inf."""
    ok = n_len > _EPS
    unit = n / np.where(ok, n_len, 1.0)[:, None]
    h = _dot(x - a, unit)
    proj = x - unit * h[:, None]
    inside = ok.copy()
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= _dot(_cross(v - u, proj - u), n) >= 0.0
    return np.where(inside, np.abs(h), np.inf)


def _pierces(p, q, a, b, c):
    """Whether segment pq crosses triangle abc (Moller-Trumbore, ends included)."""
    d, e1, e2 = q - p, b - a, c - a
    h = _cross(d, e2)
    det = _dot(e1, h)
    ok = np.abs(det) > _EPS
    inv = 1.0 / np.where(ok, det, 1.0)
    s = p - a
    u = inv * _dot(s, h)
    qv = _cross(s, e1)
    v = inv * _dot(d, qv)
    t = inv * _dot(e2, qv)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def segment_triangle_distance(p, q, tri):
    """(m,) exact distances between segments p[i] q[i] and triangles tri[i] ((m, 3, 3))."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = _cross(b - a, c - a)
    n_len = np.sqrt(_dot(n, n))
    best = np.minimum(_plane_inside(p, a, b, c, n, n_len), _plane_inside(q, a, b, c, n, n_len))
    for u, v in ((a, b), (b, c), (c, a)):
        best = np.minimum(best, _seg_seg(p, q, u, v))
    return np.where(_pierces(p, q, a, b, c), 0.0, best)


def _xy_boxes(lo, hi, pad: float = 0.0):
    """Shapely xy boxes of rows lo[i]..hi[i], `pad` wider each way."""
    return shapely.box(lo[:, 0] - pad, lo[:, 1] - pad, hi[:, 0] + pad, hi[:, 1] + pad)


def _box_pairs(lo, hi, solids: "Solids", horizon: float):
    """(rows, polys, bound) of every (box, polyhedron) pair whose axis-aligned boxes are
    nearer than `horizon` in 3D (rows: boxes lo[i]..hi[i]), bound the gap between them,
    sorted by row then polyhedron. An STRtree of the polyhedra's xy boxes finds the
    candidates, so the work follows the pairs that are near, not rows x polyhedra."""
    if math.isfinite(horizon):
        # Envelopes alone (no GEOS predicate): the boxes widened by the horizon meet a
        # superset of the pairs whose 3D gap is under it; _within keeps those.
        rows, polys = solids.tree.query(_xy_boxes(lo, hi, max(horizon, 0.0)))
    else:
        rows, polys = (a.ravel() for a in np.meshgrid(np.arange(len(lo)), np.arange(solids.n), indexing="ij"))
    return _within(lo, hi, solids, rows, polys, horizon)


def _within(lo, hi, solids: "Solids", rows, polys, horizon: float):
    """The candidate pairs (rows, polys) whose 3D box gap is under `horizon`, with that
    gap, sorted by row then polyhedron."""
    box = solids.box
    gap = np.maximum(0.0, np.maximum(box[polys, :3] - hi[rows], lo[rows] - box[polys, 3:]))
    bound = np.sqrt((gap ** 2).sum(axis=1))
    keep = bound < horizon
    rows, polys, bound = rows[keep], polys[keep], bound[keep]
    order = np.lexsort((polys, rows))
    return rows[order].astype(np.int64), polys[order].astype(np.int64), bound[order]


def _pair_distances(p, q, solids: Solids, legs: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """Exact distance of leg legs[i] to polyhedron polys[i]."""
    counts = solids.start[polys + 1] - solids.start[polys]
    out = np.full(len(legs), np.inf)
    pair_of_tri = np.repeat(np.arange(len(legs)), counts)
    tri_index = np.concatenate([np.arange(solids.start[k], solids.start[k + 1]) for k in polys]) \
        if len(polys) else np.zeros(0, int)
    for lo in range(0, len(tri_index), _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        pairs, tris = pair_of_tri[sl], tri_index[sl]
        d = segment_triangle_distance(p[legs[pairs]], q[legs[pairs]], solids.tri[tris])
        np.minimum.at(out, pairs, d)
    return out


def inside(points: np.ndarray, proxy: ProxyMap) -> np.ndarray:
    """(n,) index of the polyhedron each point lies inside (strictly or on its
    surface), -1 for none: surface contact by distance, interior by ray parity."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    solids = solids_of(proxy)
    result = np.full(len(points), -1)
    if not solids.n or not len(points):
        return result
    length = float(np.abs(solids.box).max() + np.abs(points).max() + 10.0)
    rows, polys, _ = _box_pairs(points, points, solids, 1e-12)   # points in (or on) a polyhedron's box
    for poly in np.unique(polys):
        which = rows[polys == poly]
        which = which[result[which] < 0]
        if not len(which):
            continue
        tris = solids.tri[solids.start[poly]:solids.start[poly + 1]]
        m = len(tris)
        p = np.repeat(points[which], m, axis=0)
        t = np.tile(tris, (len(which), 1, 1))
        far = p + _RAY / np.linalg.norm(_RAY) * 2.0 * length
        touch = segment_triangle_distance(p, p, t).reshape(len(which), m).min(axis=1) <= 1e-9
        odd = _pierces(p, far, t[:, 0], t[:, 1], t[:, 2]).reshape(len(which), m).sum(axis=1) % 2 == 1
        result[which[touch | odd]] = poly
    return result


# How PX4 runs a leg's horizontal and vertical parts (see as_flown), each at its own
# acceleration and speed limit. Vertical: the fastest descent and slowest climb of the
# vehicle profiles flown here (the Mavic 2's 3 m/s down, the x500-like quad's 2.5 m/s up);
# horizontal: PX4's MPC_ACC_HOR of 3 m/s^2 up to the mission's cruise speed.
FLOWN_DESCENT_MS = 3.0
FLOWN_CLIMB_MS = 2.5
FLOWN_ACCEL_MS2 = 3.0
_FLOWN_SAMPLES = 6        # points on the curve while both parts are under way


def _travelled(t: np.ndarray, total: float, speed: float, accel: float) -> np.ndarray:
    """Distance covered by time t from a stop, accelerating at `accel` up to `speed`,
    never past `total` (the braking at the end is left out: it only delays arriving)."""
    ramp = speed / accel
    s = np.where(t < ramp, 0.5 * accel * t * t, 0.5 * accel * ramp * ramp + speed * (t - ramp))
    return np.minimum(s, total)


def as_flown(path_xyz: np.ndarray, *, cruise_ms: float, climb_ms: float = FLOWN_CLIMB_MS,
             descent_ms: float = FLOWN_DESCENT_MS, accel_ms2: float = FLOWN_ACCEL_MS2
             ) -> tuple[np.ndarray, np.ndarray]:
    """The polyline a multirotor may fly along the planned one when, as PX4 does, it runs
    each leg's horizontal part (up to `cruise_ms`) and vertical part (up to `climb_ms` or
    `descent_ms`) at their own speeds: the part that needs less time ends first, so a
    descending leg reaches its lower height early and a climbing one climbs on after
    arriving over its end — below the planned line, where the trees are. Taken at its
    worst: the part that lowers the path (the descent; the level flight of a climb) at
    full speed from the start, the other from a stop at `accel_ms2` (the vehicle came
    out of the last waypoint's turn, or was descending already within its acceptance
    radius). Returns the vertices and, for each of its legs, the planned leg it is part of."""
    xyz = np.asarray(path_xyz, dtype=float).reshape(-1, 3)
    if len(xyz) < 2:
        return xyz, np.zeros(max(len(xyz) - 1, 0), dtype=int)
    vertices, legs = [xyz[:1]], []
    for i, (a, b) in enumerate(zip(xyz[:-1], xyz[1:])):
        flat, rise = float(np.hypot(*(b[:2] - a[:2]))), float(b[2] - a[2])
        inner = np.zeros((0, 3))
        if flat > 1e-6 and abs(rise) > 1e-6:
            v_z = climb_ms if rise > 0 else descent_ms
            if rise < 0:   # the descent at once, the horizontal part from a stop
                t = np.linspace(0.0, abs(rise) / v_z, _FLOWN_SAMPLES + 1)[1:]
                h = _travelled(t, flat, cruise_ms, accel_ms2) / flat
                z = a[2] - np.minimum(v_z * t, abs(rise))
            else:          # level at once, the climb from a stop
                t = np.linspace(0.0, flat / cruise_ms, _FLOWN_SAMPLES + 1)[1:]
                h = np.minimum(cruise_ms * t, flat) / flat
                z = a[2] + _travelled(t, rise, v_z, accel_ms2)
            inner = np.column_stack([a[0] + (b[0] - a[0]) * h, a[1] + (b[1] - a[1]) * h, z])
            inner = inner[np.linalg.norm(inner - b, axis=1) > 1e-6]
        vertices += [inner, b[None, :]]
        legs += [i] * (len(inner) + 1)
    return np.vstack(vertices), np.array(legs, dtype=int)


def path_clearance(path_xyz: np.ndarray, proxy: ProxyMap, *, horizon: float = DEFAULT_CLEARANCE_M,
                   flown_at_ms: float | None = None) -> ClearanceReport:
    """Clearance of the polyline `path_xyz` ((n, 3) local x, y, z; n >= 1, a single
    vertex counts as one zero-length leg) from every polyhedron of `proxy`.

    Pairs whose exact distance is under `horizon` are all reported (per leg and in
    `pairs`); the overall minimum is exact whatever its size. With `flown_at_ms` (a
    cruise speed) each leg is measured as PX4 flies it (as_flown), still reported per
    planned leg."""
    if flown_at_ms is not None:
        return _per_planned_leg(path_xyz, proxy, horizon, flown_at_ms)
    xyz = np.asarray(path_xyz, dtype=float).reshape(-1, 3)
    if len(xyz) == 1:
        xyz = np.vstack([xyz, xyz])
    p, q = xyz[:-1], xyz[1:]
    n_legs = len(p)
    solids = solids_of(proxy)
    per_leg = np.full(n_legs, np.inf)
    per_poly = np.full(n_legs, -1)
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    if not solids.n:
        return ClearanceReport(math.inf, None, None, 0.0, per_leg, per_poly, horizon, empty)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    legs, polys, _ = _box_pairs(lo, hi, solids, horizon) if horizon > 0 else empty
    dist = _pair_distances(p, q, solids, legs, polys)
    best = float(dist.min()) if len(dist) else math.inf
    best_pair = (int(legs[np.argmin(dist)]), int(polys[np.argmin(dist)])) if len(dist) else None
    if best >= horizon:
        best, best_pair = _nearest_pair(p, q, lo, hi, solids, horizon)
    keep = dist < horizon
    legs, polys, dist = legs[keep], polys[keep], dist[keep]
    for leg, poly, d in zip(legs, polys, dist):
        if d < per_leg[leg]:
            per_leg[leg], per_poly[leg] = d, poly
    if best_pair is not None and best < per_leg[best_pair[0]]:
        per_leg[best_pair[0]], per_poly[best_pair[0]] = best, best_pair[1]
    first_in = inside(xyz[:1], proxy)[0]
    if first_in >= 0:
        best, best_pair = 0.0, (0, int(first_in))
        per_leg[0], per_poly[0] = 0.0, first_in
    depth = 0.0
    if best_pair is not None and best <= 1e-9:
        depth = penetration_depth(xyz[best_pair[0]], xyz[best_pair[0] + 1], solids, best_pair[1])
    return ClearanceReport(best, None if best_pair is None else best_pair[0],
                           None if best_pair is None else best_pair[1], depth, per_leg, per_poly, horizon,
                           (legs, polys, dist))


def _nearest_pair(p, q, lo, hi, solids: Solids, horizon: float) -> tuple[float, tuple[int, int]]:
    """The least exact distance over all (leg, polyhedron) pairs when none is under
    `horizon`, and its pair (of those as near, the one with the least box gap, then the
    lowest leg and polyhedron). Pairs are searched within a reach that grows fourfold
    until it holds one, then every pair whose box gap is under the best distance found
    is measured: a pair farther in box gap cannot be nearer."""
    # The fewer side asks the other's tree, its boxes widened by the reach: a leg or two
    # (the harness's collision check, every fix) the polyhedra's tree; a flown track of
    # thousands of legs a tree of its legs, so a growing reach re-asks the polyhedra.
    leg_tree = shapely.STRtree(_xy_boxes(lo, hi)) if len(lo) > solids.n else None

    def pairs(reach: float):
        if leg_tree is None:
            legs, polys = solids.tree.query(_xy_boxes(lo, hi, reach))
        else:
            polys, legs = leg_tree.query(_xy_boxes(solids.box[:, :3], solids.box[:, 3:], reach))
        return _within(lo, hi, solids, legs, polys, reach)

    reach = max(2.0 * horizon, 1.0)
    while True:
        legs, polys, bound = pairs(reach)
        if len(legs):
            break
        reach *= 4.0
    dist = _pair_distances(p, q, solids, legs, polys)
    if dist.min() >= reach:
        legs, polys, bound = pairs(float(dist.min()) * (1 + 1e-12) + 1e-12)
        dist = _pair_distances(p, q, solids, legs, polys)
    best = float(dist.min())
    tied = np.flatnonzero(dist == best)
    k = tied[np.lexsort((polys[tied], legs[tied], bound[tied]))[0]]
    return best, (int(legs[k]), int(polys[k]))


def _per_planned_leg(path_xyz, proxy: ProxyMap, horizon: float, cruise_ms: float) -> ClearanceReport:
    """path_clearance of the path as flown, its per-leg figures folded back onto the
    planned legs (the depth is the flown part's: the climb that part lacks)."""
    planned = np.asarray(path_xyz, dtype=float).reshape(-1, 3)
    if len(planned) < 2:
        return path_clearance(planned, proxy, horizon=horizon)
    flown, leg_of = as_flown(planned, cruise_ms=cruise_ms)
    r = path_clearance(flown, proxy, horizon=horizon)
    n = len(planned) - 1
    per_leg, per_poly = np.full(n, np.inf), np.full(n, -1)
    for k in np.argsort(-r.per_leg_m, kind="stable"):   # nearest last: it wins
        if r.per_leg_m[k] <= per_leg[leg_of[k]]:
            per_leg[leg_of[k]], per_poly[leg_of[k]] = r.per_leg_m[k], r.per_leg_poly[k]
    legs, polys, dist = r.pairs
    return dataclasses.replace(r, leg=None if r.leg is None else int(leg_of[r.leg]), per_leg_m=per_leg,
                               per_leg_poly=per_poly, pairs=(leg_of[legs], polys, dist))


def penetration_depth(a: np.ndarray, b: np.ndarray, solids: Solids, poly: int) -> float:
    """How far below polyhedron `poly`'s highest vertex the segment ab runs where its
    xy passes over the polyhedron's footprint (0 if it never does): the climb the leg
    lacks to pass over the top."""
    foot = solids.footprint[poly]
    top = solids.top[poly]
    a, b = np.asarray(a, float), np.asarray(b, float)
    flat = np.hypot(*(b[:2] - a[:2]))
    if flat < 1e-9:
        return max(0.0, top - min(a[2], b[2])) if foot.covers(Point(a[:2])) else 0.0
    over = LineString([a[:2], b[:2]]).intersection(foot)
    if over.is_empty:
        return 0.0
    ts = [np.hypot(*(np.asarray(c) - a[:2])) / flat for g in getattr(over, "geoms", [over])
          for c in np.asarray(g.coords if hasattr(g, "coords") else g.exterior.coords)]
    low = min(a[2] + t * (b[2] - a[2]) for t in ts)
    return max(0.0, top - low)


def point_clearance(points: np.ndarray, proxy: ProxyMap, *, horizon: float = DEFAULT_CLEARANCE_M
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(distance, polyhedron) of each point to its nearest polyhedron where closer than
    `horizon` (inf, -1 otherwise); 0 inside one."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    solids = solids_of(proxy)
    dist, poly = np.full(len(pts), np.inf), np.full(len(pts), -1)
    if not solids.n or not len(pts):
        return dist, poly
    legs, polys, _ = _box_pairs(pts, pts, solids, horizon)
    d = _pair_distances(pts, pts, solids, legs, polys)
    for leg, p, v in zip(legs, polys, d):
        if v < dist[leg]:
            dist[leg], poly[leg] = v, p
    within = inside(pts, proxy)
    dist = np.where(within >= 0, 0.0, dist)
    poly = np.where(within >= 0, within, poly)
    return dist, poly


def clear_region(proxy: ProxyMap, margin: float, *, within_boundary: bool = True):
    """The xy points at least `margin` from every polyhedron's footprint (a vertical
    line through them stays `margin` clear), inside the boundary unless told not to;
    a shapely geometry, possibly empty. Buffers are widened by their chord error."""
    solids = solids_of(proxy)
    quad = 16
    widen = margin / math.cos(math.pi / (4 * quad)) + 1e-3
    blocked = unary_union([f.buffer(widen, quad_segs=quad) for f in solids.footprint]) if solids.n else None
    area = Polygon(np.asarray(proxy.boundary, float)[:, :2])
    if not within_boundary:
        area = area.buffer(max(10_000.0, margin * 4), quad_segs=1)
    return area if blocked is None else area.difference(blocked)


def nearest_clear_xy(proxy: ProxyMap, xy, margin: float, *, within_boundary: bool = True
                     ) -> tuple[float, float] | None:
    """The point nearest `xy` from which a vertical climb or descent stays `margin`
    clear of every polyhedron (None if there is none)."""
    region = clear_region(proxy, margin, within_boundary=within_boundary)
    if region.is_empty:
        return None
    target = Point(float(xy[0]), float(xy[1]))
    if region.covers(target):
        return float(xy[0]), float(xy[1])
    near = nearest_points(region, target)[0]
    return float(near.x), float(near.y)
