"""The visibility model every planner and every coverage number uses: which Eq. 4.1
element (a counted flat-ground vertex or a face) a viewpoint sees, under a named rule.

- `seed` (SeedRule): Eq. 4.1 exactly as the seed counts it (Sec. 4.2): a vertex is
  seen when it is in the viewpoint's FOV cone (horizontal distance <= (z_v - z) tan(alpha/2))
  and in line of sight; a face when one viewpoint sees all its corners.
- `robust` (RobustRule): the same, from every point of the viewpoint's tolerance
  volume C (a vertical cylinder of radius position_tolerance_m and half-height
  altitude_tolerance_m: where a vehicle that accepts a waypoint within its acceptance
  radius, with its GNSS error, takes the picture), and a side face only from in front
  of it at >= min_incidence_deg from its plane (the ground, a top face, likewise).

The robust rule is conservative, with a stated margin, never optimistic:
- the cone: exact (the worst point of C is its bottom rim's farthest point);
- incidence: exact over the octagonal prism circumscribing C (radius r / cos(22.5 deg)),
  so up to 8 % of r more than C asks (the condition is a convex cone in p - x, so
  holding at the prism's 16 corners minus the face's corners it holds over both hulls);
- line of sight: the union of the segments from C to a target t is conv(C u {t}); its
  slice at s (0 at t, 1 at the centre c) is a cylinder within the ball of radius
  s R, R = sqrt(r^2 + h^2), round t + s (c - t). The centre segment is cut into
  `pieces` pieces, piece k (s in [k/K, (k+1)/K]) cast against every polyhedron grown by
  (k+1) R / K (inflated_scene: a superset of its Minkowski sum with that ball), so a
  clear answer means every segment from C is clear; the margin is at most R / K (0.28 m
  for the defaults) beyond the ball round each slice. A target's own convex polyhedron
  is skipped exactly where every point of C lies outside one of the faces meeting at it.
  The centre of C must keep R from every polyhedron (else nothing is seen from it).
tests/test_visibility.py proves both directions: no element the robust rule credits is
hidden from any of a thousand points of C, and one whose sight cone clears the
obstacles by more than the margin is credited.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np
from scipy import sparse

from ..geometry.occlusion import (_inset_ring, _scene, frustum_triangles, polygon_triangles, polyhedron_triangles,
                                  scene_cache, scene_order)
from ..geometry.proxy import Polyhedron, ProxyError, ProxyMap
from ..geometry.rings import strictly_convex
from .ray_grid import CELL_M, _bucket, _clear, cone_counts, cone_pairs, own_faces, pairs_clear

CONE_TOLERANCE_M = 1e-6  # Eq. 3.1 puts some vertices exactly on the cone's rim
EPS = 1e-6               # line_of_sight's default contact tolerance
BOX_MARGIN_M = 1e-3      # wider than EPS, so no polyhedron the kernel would test is left out
DEFAULT_POSITION_TOLERANCE_M = 2.0   # PX4's NAV_ACC_RAD for a multicopter (REFERENCE.md); GNSS adds 1-3 m
DEFAULT_ALTITUDE_TOLERANCE_M = 1.0   # barometric/GNSS altitude hold of a multicopter
DEFAULT_MIN_INCIDENCE_DEG = 5.0
DEFAULT_PIECES = 8
PRISM_SIDES = 8
PAIR_BUDGET = 2_000_000   # in-cone pairs per call of a rule (a few hundred bytes each at the peak)
CHUNK_TILE_M = 32.0       # viewpoints are chunked in this tile order, so a chunk's cones overlap
SEEN_BUDGET = 250_000     # rule_seen's chunks: smaller, so that what one chunk sees is not cast again


class VisibilityRule(Protocol):
    """What a visibility rule answers: its name (named in every output), a one-line
    description, which (viewpoint, target point) pairs it credits, and which
    (viewpoint, element) pairs pass its incidence test."""

    name: str

    def describe(self) -> str: ...

    def point_pairs(self, proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float,
                    own=None, normals=None) -> tuple[np.ndarray, np.ndarray]: ...

    def incidence_ok(self, views: np.ndarray, rows: np.ndarray, corners: np.ndarray, normal: np.ndarray
                     ) -> np.ndarray: ...


def _own(proxy: ProxyMap, n_flat: int):
    """ray_grid.own_faces of every polyhedron vertex, after n_flat flat targets (cached)."""
    cache = scene_cache(proxy)
    if "own_faces" not in cache:
        cache["own_faces"] = own_faces(proxy.polyhedra, _scene(proxy, EPS), scene_order(proxy, EPS))
    owner, normals = cache["own_faces"]
    return (np.concatenate([np.full(n_flat, -1, np.int64), owner]),
            np.concatenate([np.zeros((n_flat, 3, 3)), normals]))


def layout_own(proxy: ProxyMap, n_flat: int | None):
    """The `own` of targets laid out as Eq. 4.1's (n_flat flat ones, then each
    polyhedron's bottom and top vertices), None without that layout or polyhedra."""
    return _own(proxy, n_flat) if n_flat is not None and proxy.polyhedra else None


def seed_pairs(proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float,
               own=None, *, narrower_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): viewpoint i sees target point j by Eq. 4.1 (cone and line of sight),
    one compiled pass over an xy grid (planner.coverage.ray_grid). own: (owner (m,), normals
    (m, 3, 3)): the seed-scene index of a convex polyhedron each target lies on (-1:
    none) and the outward normals of the faces meeting there (ray_grid.own_faces;
    layout_own for Eq. 4.1's layout); a ray leaving through one may skip that polyhedron.
    narrower_m: the cone's radius is that much smaller (the robust rule's cone)."""
    if not len(views) or not len(targets):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if not proxy.polyhedra:
        own = None
    return cone_pairs(views, targets, tan_half, _scene(proxy, EPS), tolerance=CONE_TOLERANCE_M - narrower_m, eps=EPS,
                      margin=BOX_MARGIN_M, own=own)


def view_chunks(views: np.ndarray, targets: np.ndarray, tan_half: float, *, budget: int = PAIR_BUDGET
                ) -> list[np.ndarray]:
    """The viewpoints' indices in chunks (in CHUNK_TILE_M tiles' order) whose FOV cones
    hold at most `budget` targets together (or one viewpoint): what bounds the memory
    of one call of a rule's point_pairs."""
    if not len(views):
        return []
    if len(views) * len(targets) <= budget:
        return [np.arange(len(views))]
    counts = cone_counts(views, targets, tan_half, tolerance=CONE_TOLERANCE_M)
    order = np.lexsort((views[:, 1], np.floor(views[:, 0] / CHUNK_TILE_M)))
    total = np.cumsum(counts[order])
    cut = np.searchsorted(total, np.arange(budget, int(total[-1]) if len(total) else 0, budget), side="right")
    return [part for part in np.split(order, np.unique(cut)) if len(part)]


def _subset_own(own, idx: np.ndarray):
    return None if own is None else (own[0][idx], own[1][idx])


def rule_pairs(rule: VisibilityRule, proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float,
               own=None, normals=None, *, budget: int = PAIR_BUDGET) -> tuple[np.ndarray, np.ndarray]:
    """rule.point_pairs, a chunk of viewpoints at a time (view_chunks): the same pairs,
    in bounded memory beyond the answer's own."""
    views = np.ascontiguousarray(np.asarray(views, float).reshape(-1, 3))
    targets = np.ascontiguousarray(np.asarray(targets, float).reshape(-1, 3))
    rows, cols = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for idx in view_chunks(views, targets, tan_half, budget=budget) if len(targets) else []:
        r, c = rule.point_pairs(proxy, views[idx], targets, tan_half, own, normals)
        rows.append(idx[r])
        cols.append(c)
    return np.concatenate(rows), np.concatenate(cols)


def rule_seen(rule: VisibilityRule, proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float,
              own=None, normals=None, *, keep=None, budget: int = SEEN_BUDGET) -> np.ndarray:
    """(m,) whether some viewpoint sees each target under `rule`: rule_pairs' answer
    reduced to a mask, lazily (a target seen by one chunk is not cast again).
    keep(view_idx, target_idx, rows, cols) -> bool mask of the pairs to count (e.g. a
    face seen from its front), None: all."""
    views = np.ascontiguousarray(np.asarray(views, float).reshape(-1, 3))
    targets = np.ascontiguousarray(np.asarray(targets, float).reshape(-1, 3))
    seen = np.zeros(len(targets), bool)
    for idx in view_chunks(views, targets, tan_half, budget=budget) if len(targets) else []:
        left = np.flatnonzero(~seen)
        if not len(left):
            break
        r, c = rule.point_pairs(proxy, views[idx], targets[left], tan_half, _subset_own(own, left),
                                None if normals is None else normals[left])
        if keep is not None:
            ok = keep(idx, left, r, c)
            r, c = r[ok], c[ok]
        seen[left[c]] = True
    return seen


def seed_pair_mask(proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                   tan_half: float, own=None, *, narrower_m: float = 0.0) -> np.ndarray:
    """(q,) seed_pairs' answer for given pairs (viewpoint rows[q], target cols[q]): in the
    cone (narrower_m less wide) and in line of sight, as seed_pairs would enumerate them."""
    v, t = views[rows], targets[cols]
    ok = np.hypot(v[:, 0] - t[:, 0], v[:, 1] - t[:, 1]) <= (v[:, 2] - t[:, 2]) * tan_half + CONE_TOLERANCE_M - narrower_m
    if proxy.polyhedra and ok.any():
        q = np.flatnonzero(ok)
        ok[q] = pairs_clear(views, targets, rows[q], cols[q], _scene(proxy, EPS), eps=EPS, margin=BOX_MARGIN_M,
                            own=own)
    return ok


@dataclass(frozen=True)
class SeedRule:
    """Eq. 4.1 as the seed counts it (Sec. 4.2): no tolerance, no incidence."""

    name: str = "seed"

    def describe(self) -> str:
        return "seed (Eq. 4.1 at the exact viewpoints)"

    def point_pairs(self, proxy, views, targets, tan_half, own=None, normals=None):
        return seed_pairs(proxy, views, targets, tan_half, own)

    def pair_mask(self, proxy, views, targets, rows, cols, tan_half, own=None, normals=None):
        """(q,) point_pairs' answer for given pairs."""
        return seed_pair_mask(proxy, views, targets, rows, cols, tan_half, own)

    def incidence_ok(self, views, rows, corners, normal):
        return np.ones(len(rows), bool)


@dataclass(frozen=True)
class RobustRule:
    """Seen from every point of the tolerance volume, faces only from the front at >=
    min_incidence_deg (the module docstring states the margin)."""

    position_tolerance_m: float = DEFAULT_POSITION_TOLERANCE_M
    altitude_tolerance_m: float = DEFAULT_ALTITUDE_TOLERANCE_M
    min_incidence_deg: float = DEFAULT_MIN_INCIDENCE_DEG
    pieces: int = DEFAULT_PIECES
    name: str = "robust"

    def __post_init__(self):
        for field, value in (("--position-tolerance", self.position_tolerance_m),
                             ("--altitude-tolerance", self.altitude_tolerance_m)):
            if not (math.isfinite(value) and 0 <= value <= 50):
                raise ProxyError(f"{field} must be within 0..50 m, got {value!r}")
        if not (math.isfinite(self.min_incidence_deg) and 0 <= self.min_incidence_deg < 90):
            raise ProxyError(f"--min-incidence must be within 0..90 degrees, got {self.min_incidence_deg!r}")
        if not (isinstance(self.pieces, int) and 1 <= self.pieces <= 64):
            raise ProxyError(f"pieces must be an integer 1..64, got {self.pieces!r}")

    @property
    def reach_m(self) -> float:
        """R: the farthest a point of the tolerance volume is from its centre."""
        return math.hypot(self.position_tolerance_m, self.altitude_tolerance_m)

    @property
    def margin_m(self) -> float:
        """How far beyond the ball round each slice of the sight cone an obstacle may be
        and still hide a target (the line-of-sight test's conservatism)."""
        return self.reach_m / self.pieces

    def describe(self) -> str:
        return (f"robust (seen from every point within {self.position_tolerance_m:g} m horizontally and "
                f"{self.altitude_tolerance_m:g} m vertically of the viewpoint; faces from the front at >= "
                f"{self.min_incidence_deg:g} deg)")

    def point_pairs(self, proxy, views, targets, tan_half, own=None, normals=None):
        """normals (m, 3): each target's own facing, tested (incidence_ok) before any
        ray is cast; None: no facing test here (a face's corners are tested as a face)."""
        r, h = self.position_tolerance_m, self.altitude_tolerance_m
        # The centre must see it too, inside the robust cone: the worst point of the
        # volume is its bottom rim's farthest, so the radius is r + h tan(alpha/2) less.
        rows, cols = seed_pairs(proxy, views, targets, tan_half, own, narrower_m=r + h * tan_half)
        keep = self._beyond_seed(proxy, views, targets, rows, cols, tan_half, own, normals)
        return rows[keep], cols[keep]

    def pair_mask(self, proxy, views, targets, rows, cols, tan_half, own=None, normals=None):
        """(q,) point_pairs' answer for given pairs (viewpoint rows[q], target cols[q])."""
        views = np.ascontiguousarray(views, float)
        targets = np.ascontiguousarray(targets, float)
        r, h = self.position_tolerance_m, self.altitude_tolerance_m
        ok = seed_pair_mask(proxy, views, targets, rows, cols, tan_half, own, narrower_m=r + h * tan_half)
        q = np.flatnonzero(ok)
        ok[q] = self._beyond_seed(proxy, views, targets, rows[q], cols[q], tan_half, own, normals)
        return ok

    def _beyond_seed(self, proxy, views, targets, rows, cols, tan_half, own, normals) -> np.ndarray:
        """(q,) the robust tests after the seed's, on pairs the seed's rule credits: the
        incidence, the cone of the whole tolerance volume, the centre's clearance, the
        pieces' line of sight."""
        r, h = self.position_tolerance_m, self.altitude_tolerance_m
        keep = np.ones(len(rows), bool)
        if normals is not None and len(rows):
            keep &= self.incidence_ok(views, rows, targets[cols][:, None, :], normals[cols])
        q = np.flatnonzero(keep)
        if not len(q):
            return keep
        v, t = views[rows[q]], targets[cols[q]]
        reach = np.hypot(v[:, 0] - t[:, 0], v[:, 1] - t[:, 1])
        ok = reach + r <= (v[:, 2] - h - t[:, 2]) * tan_half + CONE_TOLERANCE_M
        if proxy.polyhedra:
            ok &= _clear_of_polyhedra(proxy, views, self.reach_m)[rows[q]]
        keep[q] = ok
        q = np.flatnonzero(keep)
        if not len(q) or not proxy.polyhedra or self.reach_m == 0:   # no volume: the seed's ray is the test
            return keep
        rows, cols = rows[q], cols[q]
        owner, normals = own if own is not None else (np.full(len(targets), -1), None)
        skip = np.full(len(rows), -1, np.int64)
        mine = owner[cols] >= 0
        if mine.any():
            n = normals[cols[mine]]                               # (q, 3, 3): the faces meeting at the target
            gap = np.einsum("qka,qa->qk", n, views[rows[mine]] - targets[cols[mine]])
            low = gap - r * np.hypot(n[..., 0], n[..., 1]) - h * np.abs(n[..., 2])   # min over C of n . (p - t)
            outside = (low > 1e-9).any(axis=1)
            skip[np.flatnonzero(mine)[outside]] = owner[cols[mine]][outside]   # own_faces gives scene indices
        tris, starts, boxes, first, _, position = inflated_scenes(proxy, self.reach_m, self.pieces)
        p_starts, p_items, (x0, y0, nx, ny) = _piece_buckets(proxy, self.reach_m, self.pieces)
        keep[q] = _pieces_clear(np.ascontiguousarray(views, float), np.ascontiguousarray(targets, float), rows, cols,
                                skip, tris, starts, boxes, first, position, p_starts, p_items, x0, y0, CELL_M, nx, ny,
                                BOX_MARGIN_M, self.pieces, EPS)
        return keep

    def incidence_ok(self, views, rows, corners, normal):
        """(q,) for pairs q: viewpoint rows[q] views an element with corners (q, c, 3) and
        outward unit normal (q, 3) at >= min_incidence from its plane, from every corner
        of the prism circumscribing the tolerance volume."""
        if not len(rows):
            return np.zeros(0, bool)
        rad = self.position_tolerance_m / math.cos(math.pi / PRISM_SIDES)
        ang = 2 * math.pi * np.arange(PRISM_SIDES) / PRISM_SIDES
        ring = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        prism = np.concatenate([np.column_stack([ring, np.full(PRISM_SIDES, dz)])
                                for dz in (-self.altitude_tolerance_m, self.altitude_tolerance_m)])
        sin_min = math.sin(math.radians(self.min_incidence_deg))
        ok = np.ones(len(rows), bool)
        base = views[rows][:, None, :] - corners                              # (q, c, 3)
        base_along = np.einsum("qca,qa->qc", base, normal)
        for p in prism:
            u = base + p
            along = base_along + (normal @ p)[:, None]
            # along >= sin_min |u|, without the root: along >= 0 and along^2 >= sin_min^2 |u|^2
            ok &= ((along >= 0) & (along * along >= sin_min * sin_min * np.einsum("qca,qca->qc", u, u)
                                   - 1e-12)).all(axis=1)
        return ok


SEED = SeedRule()
ROBUST = RobustRule()
RULES = ("seed", "robust")


def rule_named(name: str, *, position_tolerance_m: float = DEFAULT_POSITION_TOLERANCE_M,
               altitude_tolerance_m: float = DEFAULT_ALTITUDE_TOLERANCE_M,
               min_incidence_deg: float = DEFAULT_MIN_INCIDENCE_DEG) -> VisibilityRule:
    """The rule `name` ("seed" or "robust", with its tolerances); ProxyError otherwise."""
    if name == "seed":
        return SEED
    if name == "robust":
        return RobustRule(float(position_tolerance_m), float(altitude_tolerance_m), float(min_incidence_deg))
    raise ProxyError(f"--rule must be one of {', '.join(RULES)}, got {name!r}")


def rule_record(rule: VisibilityRule) -> dict:
    """The rule as a JSON record (named in every output)."""
    if isinstance(rule, RobustRule):
        return {"name": rule.name, "position_tolerance_m": rule.position_tolerance_m,
                "altitude_tolerance_m": rule.altitude_tolerance_m, "min_incidence_deg": rule.min_incidence_deg,
                "line_of_sight_margin_m": rule.margin_m}
    return {"name": rule.name}


def _clear_of_polyhedra(proxy: ProxyMap, views: np.ndarray, reach: float) -> np.ndarray:
    """(k,) whether each viewpoint keeps more than `reach` from every polyhedron (the
    chain of inflated pieces needs its centre outside every one of them)."""
    from ..geometry.clearance import point_clearance

    dist, _ = point_clearance(views, proxy, horizon=reach + 1.0)
    return dist > reach + 1e-6


def _growth(poly: Polyhedron) -> tuple[float, float]:
    """(e / d, the largest miter factor of its rings): inflate moves each ring's edges
    out by e = (e / d) d, so a corner moves by up to miter x e."""
    b, t = np.asarray(poly.bottom, float), np.asarray(poly.top, float)
    j = np.roll(np.arange(poly.n), -1)
    normal = np.cross(b[j] - b, t - b)
    horiz = np.hypot(normal[:, 0], normal[:, 1]) / np.maximum(np.linalg.norm(normal, axis=1), 1e-300)
    height = max(float(np.min(t[:, 2] - b[:, 2])), 1e-6)
    lean = float(np.max(np.hypot(*(t[:, :2] - b[:, :2]).T)))
    miter = max(float(np.max(np.linalg.norm(_inset_ring(ring[:, :2], -1.0) - ring[:, :2], axis=1))) for ring in (b, t))
    return 1.0 / max(float(horiz.min()), 1e-3) + lean / height, miter


def growth_factor(proxy: ProxyMap) -> float:
    """The most any inflated polyhedron reaches beyond its original, per metre of d
    (at least 1): the line-of-sight test's conservatism is at most this times
    (s R + R / pieces) round the slice at s of the centre segment."""
    return max([1.0] + [g * m for g, m in map(_growth, proxy.polyhedra)])


def inflate(poly: Polyhedron, d: float, growth: float | None = None) -> np.ndarray:
    """(t, 3, 3) surface triangles of a frustum containing poly's Minkowski sum with a
    ball of radius d (for a convex frustum with planar sides): both rings' edges moved
    out by e = d / min|n_h| + max|dw| d / H (so every side plane moves out by >= d over
    the stretched height; dw the horizontal lean of a side over the height H), the
    bottom d lower and the top d higher."""
    b, t = np.array(poly.bottom, float), np.array(poly.top, float)
    e = (_growth(poly)[0] if growth is None else growth) * d + 1e-9   # growth: _growth(poly)[0], if known
    out = Polyhedron(np.column_stack([_inset_ring(b[:, :2], -e), b[:, 2] - d]),
                     np.column_stack([_inset_ring(t[:, :2], -e), t[:, 2] + d]), poly.name)
    return polyhedron_triangles(out)


def inflated(poly: Polyhedron, ds) -> list[np.ndarray]:
    """[inflate(poly, d) for d in ds], for a frustum with strictly convex rings without
    a triangulation or a miter per d: a convex ring's miter offset is linear in its
    distance, and any triangulation of it stays one."""
    g = _growth(poly)[0]
    b, t = np.array(poly.bottom, float), np.array(poly.top, float)
    if not (strictly_convex(b) and strictly_convex(t)):
        return [inflate(poly, d, g) for d in ds]
    tri_b, tri_t = polygon_triangles(b[:, :2]), polygon_triangles(t[:, :2])
    mb, mt = _inset_ring(b[:, :2], -1.0) - b[:, :2], _inset_ring(t[:, :2], -1.0) - t[:, :2]
    out = []
    for d in ds:
        e = g * d + 1e-9
        out.append(frustum_triangles(np.column_stack([b[:, :2] + e * mb, b[:, 2] - d]),
                                     np.column_stack([t[:, :2] + e * mt, t[:, 2] + d]), tri_b, tri_t))
    return out


def inflated_scenes(proxy: ProxyMap, reach: float, pieces: int):
    """The scenes of the pieces, concatenated (cached per proxy): piece k's polyhedra
    grown by (k + 1) reach / pieces, in order of their west edges; (tris, starts,
    boxes, first (K + 1,) the first box of each piece's scene, widest (K,), position
    (K, P): the place of map polyhedron p... given as its scene_order index) ."""
    cache = scene_cache(proxy)
    key = ("inflated", round(reach, 9), pieces)
    if key in cache:
        return cache[key]
    order = scene_order(proxy, EPS)           # scene index -> map index (the seed scene's)
    tris, sizes, boxes, first, widest = [], [], [], [0], []
    position = np.zeros((pieces, len(proxy.polyhedra)), np.int64)
    every = [inflated(proxy.polyhedra[m], [(k + 1) * reach / pieces for k in range(pieces)]) for m in order]
    for k in range(pieces):
        grown = [g[k] for g in every]
        box = np.array([np.concatenate([g.reshape(-1, 3).min(0), g.reshape(-1, 3).max(0)]) for g in grown])
        west = np.argsort(box[:, 0], kind="stable")
        position[k, west] = np.arange(len(west))     # seed-scene index -> place in this piece's scene
        tris += [grown[i] for i in west]
        sizes += [len(grown[i]) for i in west]
        boxes.append(box[west])
        first.append(first[-1] + len(west))
        widest.append(float((box[:, 3] - box[:, 0]).max()))
    out = (np.ascontiguousarray(np.concatenate(tris)), np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
           np.ascontiguousarray(np.concatenate(boxes)), np.array(first, np.int64), np.array(widest), position)
    cache[key] = out
    return out


PIECES_CHUNK = 256   # pairs per parallel work item (each keeps its own scratch arrays)


def _piece_buckets(proxy: ProxyMap, reach: float, pieces: int):
    """Each piece's inflated polyhedra bucketed on one xy grid (planner.coverage.ray_grid's
    cells): (starts (K, cells + 1), items: indices into the concatenated scenes, the
    grid (x0, y0, nx, ny)); cached with the scenes."""
    cache = scene_cache(proxy)
    key = ("inflated-buckets", round(reach, 9), pieces)
    if key not in cache:
        _, _, boxes, first, _, _ = inflated_scenes(proxy, reach, pieces)
        lo = boxes[:, :2].min(0) - BOX_MARGIN_M - CELL_M
        hi = boxes[:, 3:5].max(0) + BOX_MARGIN_M + CELL_M
        nx, ny = (int(v) for v in np.ceil((hi - lo) / CELL_M).astype(np.int64) + 1)
        rows, items, offset = [], [], 0
        for k in range(pieces):
            box = np.ascontiguousarray(boxes[first[k]:first[k + 1]])
            st, it = _bucket(np.ascontiguousarray(box[:, :2]) - BOX_MARGIN_M,
                             np.ascontiguousarray(box[:, 3:5]) + BOX_MARGIN_M, float(lo[0]), float(lo[1]), CELL_M, nx, ny)
            rows.append(st + offset)
            items.append(it + first[k])
            offset += len(it)
        cache[key] = (np.ascontiguousarray(np.stack(rows)), np.concatenate(items).astype(np.int64),
                      (float(lo[0]), float(lo[1]), nx, ny))
    return cache[key]


@numba.njit(cache=True, parallel=True)
def _pieces_clear(views, targets, rows, cols, skip, tris, starts, boxes, first, position, p_starts, p_items,
                  x0, y0, cell, nx, ny, margin, pieces, eps):
    """(q,) for each pair: every piece of the centre segment target -> viewpoint clear
    of its piece's inflated scene, each ray testing only the polyhedra bucketed in the
    cells it crosses (ray_grid._clear), the target's own polyhedron skipped where
    skip >= 0 (its seed-scene index)."""
    out = np.ones(len(rows), np.bool_)
    n_chunks = (len(rows) + PIECES_CHUNK - 1) // PIECES_CHUNK
    for chunk in numba.prange(n_chunks):
        a, b = np.empty(3), np.empty(3)
        stamp = np.full(len(boxes), -1, np.int64)
        ray = 0
        for n in range(chunk * PIECES_CHUNK, min(len(rows), (chunk + 1) * PIECES_CHUNK)):
            c, t = views[rows[n]], targets[cols[n]]
            for k in range(pieces):
                for ax in range(3):
                    a[ax] = t[ax] + (c[ax] - t[ax]) * k / pieces
                    b[ax] = t[ax] + (c[ax] - t[ax]) * (k + 1) / pieces
                own = first[k] + position[k, skip[n]] if skip[n] >= 0 else -1
                clear = _clear(a, b, tris, starts, boxes, p_starts[k], p_items, x0, y0, cell, nx, ny, margin, eps,
                               stamp, ray, own)
                ray += 1
                if not clear:
                    out[n] = False
                    break
    return out


def element_pairs(proxy: ProxyMap, views: np.ndarray, tan_half: float, rule: VisibilityRule, *,
                  extra_vertices: np.ndarray | None = None, include_top_faces: bool = False,
                  elements: np.ndarray | None = None):
    """Eq. 4.1's elements under `rule`: (matrix (k viewpoints x E elements) sparse bool
    CSR, elements' names, n_flat, eq41 layout (counted, targets, faces, face_poly,
    face_side)). Elements: the counted flat vertices, then the faces; a face is seen
    from a viewpoint that sees all its corners and passes the rule's incidence test,
    a flat vertex likewise (its normal up). elements: the indices of the elements to
    answer (only their targets are cast; another element's column is right or empty);
    None: all. The pairs are cast a chunk of viewpoints at a time (rule_pairs)."""
    from .eq41_elements import eq41_targets

    counted, targets, faces, face_poly, face_side = eq41_targets(proxy, extra_vertices=extra_vertices,
                                                                 include_top_faces=include_top_faces)
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(views, float)).reshape(-1, 3))
    k, n_flat = len(views), len(counted)
    own = layout_own(proxy, n_flat)
    if elements is None:
        rows, cols = rule_pairs(rule, proxy, views, targets, tan_half, own)
    else:
        elements = np.asarray(elements, np.int64)
        wanted = np.zeros(len(targets), bool)
        wanted[elements[elements < n_flat]] = True
        picked = elements[elements >= n_flat] - n_flat
        if len(picked):
            wanted[np.concatenate([np.asarray(faces[f], np.int64) for f in picked])] = True
        tidx = np.flatnonzero(wanted)
        rows, cols = rule_pairs(rule, proxy, views, targets[tidx], tan_half, _subset_own(own, tidx))
        cols = tidx[cols]
    seen = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(k, len(targets)))
    # Flat vertices: seen, and (robust) from above at >= the incidence.
    flat = seen[:, :n_flat].tocoo()
    up = np.tile([0.0, 0.0, 1.0], (len(flat.row), 1))
    ok = rule.incidence_ok(views, flat.row, counted[flat.col][:, None, :], up)
    f_rows, f_cols = [flat.row[ok]], [flat.col[ok]]
    if faces:
        sizes = np.array([len(f) for f in faces], dtype=np.int64)
        corners = np.concatenate([np.asarray(f, np.int64) for f in faces])
        incidence = sparse.csr_matrix((np.ones(len(corners)), (corners, np.repeat(np.arange(len(faces)), sizes))),
                                      shape=(len(targets), len(faces)))
        counts = (seen @ incidence).tocoo()
        whole = counts.data >= sizes[counts.col]
        fr, fc = counts.row[whole], counts.col[whole]
        for size in np.unique(sizes[fc]) if len(fc) else []:
            sel = sizes[fc] == size
            idx = np.array([faces[f] for f in fc[sel]], np.int64)          # (q, size)
            pts = targets[idx]
            normal = _face_normals(pts)
            keep = rule.incidence_ok(views, fr[sel], pts, normal)
            f_rows.append(fr[sel][keep])
            f_cols.append(n_flat + fc[sel][keep])
    r, c = np.concatenate(f_rows), np.concatenate(f_cols)
    matrix = sparse.csr_matrix((np.ones(len(r), bool), (r, c)), shape=(k, n_flat + len(faces)), dtype=bool)
    labels = [ph.name or f"polyhedron {p}" for p, ph in enumerate(proxy.polyhedra)]
    names = [f"ground vertex ({x:.2f}, {y:.2f})" for x, y, _ in counted] + \
        [f"{labels[p]} top" if s < 0 else f"{labels[p]} side {s}" for p, s in zip(face_poly, face_side)]
    return matrix, names, n_flat, (counted, targets, faces, face_poly, face_side)


def elements_seen(proxy: ProxyMap, views: np.ndarray, tan_half: float, rule: VisibilityRule, *,
                  extra_vertices: np.ndarray | None = None, include_top_faces: bool = False,
                  budget: int = SEEN_BUDGET) -> np.ndarray:
    """(E,) whether some viewpoint sees each of Eq. 4.1's elements under `rule`
    (element_pairs' answer reduced to a mask), lazily: a chunk of viewpoints at a time,
    each casting only the elements no earlier chunk saw."""
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(views, float)).reshape(-1, 3))
    kw = dict(extra_vertices=extra_vertices, include_top_faces=include_top_faces)
    first, _, _, (_, targets, _, _, _) = element_pairs(proxy, views[:0], tan_half, rule, **kw)
    seen = np.zeros(first.shape[1], bool)
    for idx in view_chunks(views, targets, tan_half, budget=budget) if len(targets) else []:
        left = np.flatnonzero(~seen)
        if not len(left):
            break
        m = element_pairs(proxy, views[idx], tan_half, rule, elements=left, **kw)[0]
        seen[left[np.diff(m.tocsc()[:, left].indptr) > 0]] = True
    return seen


def _face_normals(pts: np.ndarray) -> np.ndarray:
    """(q, 3) outward unit normals of faces (q, c, 3) by Newell's method (a side quad
    b_i b_j t_j t_i of a counter-clockwise ring faces out; a top ring faces up)."""
    n = np.cross(pts, np.roll(pts, -1, axis=1)).sum(axis=1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
