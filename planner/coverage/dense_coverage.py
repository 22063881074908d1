"""Dense coverage: the fraction of side-face area and of open ground a plan sees.

Eq. 4.1 checks only face vertices, so a face whose corners are seen can still hide a
gap in between, and fewer viewpoints can hide more of them. This module samples the
surfaces instead: every side face of every polyhedron on a grid of about `spacing_m`
(each sample weighted by the area it stands for and lifted `offset_m` outward along
the face normal, so its own face does not hide it), and the open ground (the
boundary polygon less the polyhedra's bottom footprints) on a square grid of the
same spacing. A sample is seen when some viewpoint has it inside the conic FOV of
Eq. 4.1 (horizontal distance <= (z_view - z) tan(alpha/2)), in front of its face, and
in line of sight past every polyhedron (planner.geometry.occlusion, the ray caster Eq. 4.1 uses).
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numba
import numpy as np
import shapely
from scipy.spatial import cKDTree

from ..geometry.occlusion import _scene  # the scene of Eq. 4.1's ray caster, built once
from ..geometry.proxy import ProxyError, ProxyMap
from ..geometry.ray_kernel import clear, clear_among, west_run, west_span
from ..plan import ViewpointPlan
from .coverage import CONE_TOLERANCE_M

DEFAULT_SPACING_M = 0.5
OFFSET_M = 0.05        # outward lift of a sample: far beyond the ray caster's 1e-6 m contact tolerance
# Above this many samples the spacing widens instead (a km-wide area at 0.5 m would be
# hundreds of millions): a million samples put a share's sampling error far below the
# 0.01 % it is printed to. Measured on the 16 ha stand of bench/planner_scaling.py
# (1,700 polyhedra, 2.2 M samples at 0.5 m): 0.72 m, the same side and ground shares to
# four digits, the least per-polyhedron share 0.960 against 0.962, in half the time.
MAX_SAMPLES = 1_000_000
TILE_SAMPLES = 16      # samples are ray cast in xy tiles this many spacings wide (see seen_by_any)
RAY_EPS_M = 1e-6      # the ray caster's contact tolerance, as Eq. 4.1 uses it
FAR_VIEW_M = 40.0     # a viewpoint farther from a tile (xy) has its rays cast against the whole scene


@dataclass(frozen=True)
class DenseCoverage:
    """side_fraction: seen share of all side-face area; ground_fraction: seen share of
    the open ground (both 1.0 when there is none to see). per_polyhedron: each
    polyhedron's seen share of its own side area, in map order."""

    side_fraction: float
    ground_fraction: float
    side_points: int
    side_points_seen: int
    ground_points: int
    ground_points_seen: int
    spacing_m: float
    per_polyhedron: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Sample points (n, 3), outward unit normals (n, 3) (zeros: no facing test), the
    area each stands for (n,) and its polyhedron (n,) (-1 for the ground)."""

    xyz: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    polyhedron: np.ndarray


def side_samples(proxy: ProxyMap, spacing_m: float = DEFAULT_SPACING_M, offset_m: float = OFFSET_M) -> SurfaceSamples:
    """Cell centres of a (u along the edge, v up the face) grid on every side quad
    (b_i, b_j, t_j, t_i), bilinear in u and v, about `spacing_m` apart along both."""
    if not proxy.polyhedra:
        return SurfaceSamples(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64))
    # Every side quad at once: its corners, then its cells (face f has nu[f] x nv[f], v-major).
    bi = np.concatenate([np.asarray(ph.bottom, float) for ph in proxy.polyhedra])
    ti = np.concatenate([np.asarray(ph.top, float) for ph in proxy.polyhedra])
    nxt = np.concatenate([np.roll(np.arange(ph.n), -1) for ph in proxy.polyhedra])
    first = np.repeat(np.cumsum([0] + [ph.n for ph in proxy.polyhedra])[:-1], [ph.n for ph in proxy.polyhedra])
    bj, tj = bi[first + nxt], ti[first + nxt]
    owner = np.repeat(np.arange(len(proxy.polyhedra)), [ph.n for ph in proxy.polyhedra])
    nu = np.maximum(1, np.ceil(np.maximum(np.linalg.norm(bj - bi, axis=1), np.linalg.norm(tj - ti, axis=1))
                               / spacing_m)).astype(np.int64)
    nv = np.maximum(1, np.ceil(np.maximum(np.linalg.norm(ti - bi, axis=1), np.linalg.norm(tj - bj, axis=1))
                               / spacing_m)).astype(np.int64)
    first_cell = np.concatenate([[0], np.cumsum(nu * nv)]).astype(np.int64)
    xyz, unit, area = _side_cells(bi, bj, ti, tj, nu, nv, first_cell, offset_m)
    return SurfaceSamples(xyz, unit, area, np.repeat(owner, nu * nv).astype(np.int64))


@numba.njit(cache=True)
def _side_cells(bi, bj, ti, tj, nu, nv, first_cell, offset_m):
    """Each side quad's cell centres (bilinear in u along the edge, v up the face), lifted
    offset_m along the outward unit normal du x dv (outward for a counter-clockwise
    ring; |du x dv| / (nu nv) is the cell's area), in one pass with no temporaries."""
    n = first_cell[-1]
    xyz, unit, area = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    du, dv, cross = np.empty(3), np.empty(3), np.empty(3)
    for f in range(len(nu)):
        for c in range(nu[f] * nv[f]):
            u = (c % nu[f] + 0.5) / nu[f]
            v = (c // nu[f] + 0.5) / nv[f]
            k = first_cell[f] + c
            for a in range(3):
                du[a] = (1 - v) * (bj[f, a] - bi[f, a]) + v * (tj[f, a] - ti[f, a])
                dv[a] = (1 - u) * (ti[f, a] - bi[f, a]) + u * (tj[f, a] - bj[f, a])
            cross[0] = du[1] * dv[2] - du[2] * dv[1]
            cross[1] = du[2] * dv[0] - du[0] * dv[2]
            cross[2] = du[0] * dv[1] - du[1] * dv[0]
            size = np.sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2])
            area[k] = size / (nu[f] * nv[f])
            for a in range(3):
                unit[k, a] = cross[a] / max(size, 1e-300)
                point = (1 - v) * ((1 - u) * bi[f, a] + u * bj[f, a]) + v * ((1 - u) * ti[f, a] + u * tj[f, a])
                xyz[k, a] = point + offset_m * unit[k, a]
    return xyz, unit, area


def ground_samples(proxy: ProxyMap, spacing_m: float = DEFAULT_SPACING_M, offset_m: float = OFFSET_M) -> SurfaceSamples:
    """Centres of a square grid of `spacing_m` over the boundary's bounding box that lie
    inside the boundary and under no polyhedron's bottom footprint, `offset_m` up."""
    boundary = np.asarray(proxy.boundary, float)[:, :2]
    (x0, y0), (x1, y1) = boundary.min(0), boundary.max(0)
    xs = np.arange(x0 + spacing_m / 2, x1, spacing_m)
    ys = np.arange(y0 + spacing_m / 2, y1, spacing_m)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    inside = shapely.contains_xy(shapely.Polygon(boundary), gx, gy)
    if proxy.polyhedra:
        footprints = shapely.union_all([shapely.Polygon(np.asarray(p.bottom, float)[:, :2]) for p in proxy.polyhedra])
        inside &= ~shapely.contains_xy(footprints, gx, gy)
    n = int(inside.sum())
    xyz = np.column_stack([gx[inside], gy[inside], np.full(n, offset_m)])
    return SurfaceSamples(xyz, np.zeros((n, 3)), np.full(n, spacing_m**2), np.full(n, -1, np.int64))


def seen_by_any(proxy: ProxyMap, viewpoints: np.ndarray, samples: SurfaceSamples, alpha_deg: float, *,
                tile_m: float = TILE_SAMPLES * DEFAULT_SPACING_M) -> np.ndarray:
    """(n,) bool: some viewpoint has the sample in its FOV cone, in front of its face
    (when it has a normal) and in line of sight.

    One scene of the ray caster serves every ray, each tile casting against the
    polyhedra within its rays' reach. Samples are taken tile by tile
    (squares `tile_m` wide in xy) with only the viewpoints whose cone can reach the
    tile (a KD-tree), each sample trying first its most nearly overhead candidate
    viewpoint, then the rest until one sees it, so a sample seen by its first candidate
    costs one ray, not one per viewpoint in reach (compiled, _seen_in_tiles)."""
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(viewpoints, float)).reshape(-1, 3))
    seen = np.zeros(len(samples.xyz), dtype=bool)
    if not len(views) or not len(seen):
        return seen
    tan_half = np.tan(np.radians(alpha_deg) / 2)
    scene = _scene(proxy, RAY_EPS_M)

    cell = np.floor((samples.xyz[:, :2] - samples.xyz[:, :2].min(0)) / tile_m).astype(np.int64)
    tile = cell[:, 0] * (cell[:, 1].max() + 1) + cell[:, 1]
    order = np.argsort(tile, kind="stable")
    xyz = np.ascontiguousarray(samples.xyz[order])
    tile_start = np.concatenate([[0], np.flatnonzero(np.diff(tile[order])) + 1, [len(order)]]).astype(np.int64)
    near_start, near, far, poly_start, polys = _tile_candidates(xyz, tile_start, views, tan_half, scene[2])
    widest = west_run(scene[2])
    seen[order] = _seen_in_tiles(views, xyz, np.ascontiguousarray(samples.normal[order]), tan_half, tile_start,
                                 near_start, near, far, poly_start, polys, np.ascontiguousarray(scene[2][polys, 0]),
                                 widest, *scene)
    return seen


def _tile_candidates(xyz, tile_start, views, tan_half, boxes):
    """Per tile of samples (xyz[tile_start[t]:tile_start[t + 1]]), in CSR form: the
    viewpoints whose own cone can reach its rectangle, whether each is far from it
    (over FAR_VIEW_M), and the polyhedra whose boxes meet the rectangle its rays to the
    near ones span — all tiles at once. Viewpoints are searched in altitude bands (a KD-tree each, the ball as wide
    as the band's highest cone): a few high viewpoints do not widen every tile's search."""
    starts = tile_start[:-1]
    lo, hi = np.minimum.reduceat(xyz[:, :2], starts), np.maximum.reduceat(xyz[:, :2], starts)
    z_low = np.minimum.reduceat(xyz[:, 2], starts)
    centre, half_diagonal = (lo + hi) / 2, np.hypot(*(hi - lo).T) / 2
    of, ball = [], []
    # Bands of altitudes within a factor 2^(1/4) of each other: a band's ball fetches few
    # viewpoints its members' own cones would not reach.
    band_of = np.floor(4 * np.log2(np.maximum(views[:, 2] - z_low.min(), 1.0))).astype(np.int64)
    by_band = np.argsort(band_of, kind="stable")
    for band in np.split(by_band, np.flatnonzero(np.diff(band_of[by_band])) + 1):
        reach = np.maximum(0.0, views[band, 2].max() - z_low) * tan_half + CONE_TOLERANCE_M + 1e-6
        found = cKDTree(views[band, :2]).query_ball_point(centre, half_diagonal + reach)
        counts = np.fromiter(map(len, found), np.int64, len(found))
        of.append(np.repeat(np.arange(len(found)), counts))
        ball.append(band[np.fromiter(chain.from_iterable(found), np.int64, int(counts.sum()))])
    of, ball = np.concatenate(of), np.concatenate(ball)
    gap = np.linalg.norm(np.maximum(0, np.maximum(lo[of] - views[ball, :2], views[ball, :2] - hi[of])), axis=1)
    keep = gap <= (views[ball, 2] - z_low[of]) * tan_half + CONE_TOLERANCE_M
    of, ball, gap = of[keep], ball[keep], gap[keep]
    ranked = np.lexsort((ball, of))          # by tile, then viewpoint index
    of, ball, far = of[ranked], ball[ranked], gap[ranked] > FAR_VIEW_M
    near_start = np.searchsorted(of, np.arange(len(starts) + 1)).astype(np.int64)
    # The rays' rectangle: the tile's and its near viewpoints' (a tile without any casts
    # nothing; rays to far viewpoints are cast against the whole scene instead).
    has = np.diff(near_start) > 0
    r_lo, r_hi = lo.copy(), hi.copy()
    if len(ball):
        first = near_start[:-1][has]
        r_lo[has] = np.minimum(lo[has], np.minimum.reduceat(np.where(far[:, None], lo[of], views[ball, :2]), first))
        r_hi[has] = np.maximum(hi[has], np.maximum.reduceat(np.where(far[:, None], hi[of], views[ball, :2]), first))
    margin = 1e-3
    poly_tree = shapely.STRtree(shapely.box(boxes[:, 0], boxes[:, 1], boxes[:, 3], boxes[:, 4]))
    which = np.flatnonzero(has)
    rows, polys = poly_tree.query(shapely.box(r_lo[which, 0] - margin, r_lo[which, 1] - margin,
                                              r_hi[which, 0] + margin, r_hi[which, 1] + margin))
    rows = which[rows]
    ranked = np.lexsort((boxes[polys, 0], rows))   # by tile, then west edge: a ray needs only a run of them
    rows, polys = rows[ranked], polys[ranked]
    poly_start = np.searchsorted(rows, np.arange(len(starts) + 1)).astype(np.int64)
    return near_start, ball.astype(np.int64), far, poly_start, polys.astype(np.int64)


@numba.njit(cache=True, parallel=True)
def _seen_in_tiles(views, xyz, normal, tan_half, tile_start, near_start, near, far, poly_start, polys, west, widest,
                   tris, starts, boxes):
    """Per sample (grouped by tile: tile t holds xyz[tile_start[t]:tile_start[t + 1]],
    its candidate viewpoints near[near_start[t]:...] (far[...]: far from the tile), the
    polyhedra its rays to the near ones can meet polys[poly_start[t]:...] in order of
    their boxes' west edges `west`, none wider than `widest`): does a viewpoint with it
    in its cone and in front of its face see it? The nearest in xy (the most nearly
    overhead, likeliest clear) is cast first; a ray to a far viewpoint against the whole
    scene (in west-edge order too). Tiles run on every core; each sample's answer is its own."""
    out = np.zeros(len(xyz), dtype=np.bool_)
    for t in numba.prange(len(tile_start) - 1):
        blockers = polys[poly_start[t]:poly_start[t + 1]]
        edges = west[poly_start[t]:poly_start[t + 1]]
        for j in range(tile_start[t], tile_start[t + 1]):
            first, first_reach = -1, np.inf
            for k in range(near_start[t], near_start[t + 1]):
                reach = _candidate_reach(views[near[k]], xyz[j], normal[j], tan_half)
                if reach < first_reach:
                    first, first_reach = k, reach
            if first < 0:
                continue
            if _sees(views[near[first]], xyz[j], far[first], blockers, edges, widest, tris, starts, boxes):
                out[j] = True
                continue
            for k in range(near_start[t], near_start[t + 1]):
                if k != first and _candidate_reach(views[near[k]], xyz[j], normal[j], tan_half) < np.inf \
                        and _sees(views[near[k]], xyz[j], far[k], blockers, edges, widest, tris, starts, boxes):
                    out[j] = True
                    break
    return out


@numba.njit(cache=True)
def _sees(view, point, far, blockers, edges, widest, tris, starts, boxes):
    """Line of sight from view to point: against the tile's blockers the segment's x
    extent can meet, or, for a far viewpoint, against the whole scene."""
    if far:
        return clear(view, point, tris, starts, boxes, RAY_EPS_M, widest)
    return clear_among(view, point, tris, starts, boxes, _spanned(blockers, edges, view, point, widest), RAY_EPS_M)


@numba.njit(cache=True)
def _spanned(blockers, west, a, b, widest):
    """The run of `blockers` (sorted by their boxes' west edges `west`) whose boxes can
    meet segment a-b in x (ray_kernel.west_span)."""
    lo, hi = west_span(west, a, b, widest, RAY_EPS_M)
    return blockers[lo:hi]


@numba.njit(cache=True)
def _candidate_reach(view, point, normal, tan_half):
    """The xy distance from view to point if the point is inside the view's FOV cone
    (Eq. 4.1's rule) and in front of its face, else inf."""
    dx, dy, dz = view[0] - point[0], view[1] - point[1], view[2] - point[2]
    reach = np.sqrt(dx * dx + dy * dy)
    if reach <= dz * tan_half + CONE_TOLERANCE_M and dx * normal[0] + dy * normal[1] + dz * normal[2] >= 0:
        return reach
    return np.inf


def _surface_area(proxy: ProxyMap) -> float:
    """The boundary's bounding-box area plus every side face's (bounds on what is sampled)."""
    extent = np.ptp(np.asarray(proxy.boundary, float)[:, :2], axis=0)
    sides = 0.0
    for ph in proxy.polyhedra:
        b, t = np.asarray(ph.bottom, float), np.asarray(ph.top, float)
        b1, t1 = np.roll(b, -1, axis=0), np.roll(t, -1, axis=0)
        edge = np.maximum(np.linalg.norm(b1 - b, axis=1), np.linalg.norm(t1 - t, axis=1))
        rise = np.maximum(np.linalg.norm(t - b, axis=1), np.linalg.norm(t1 - b1, axis=1))
        sides += float(np.sum(edge * rise))
    return float(extent[0] * extent[1]) + sides


def dense_coverage(proxy: ProxyMap, viewpoints: np.ndarray, alpha_deg: float, *,
                   spacing_m: float = DEFAULT_SPACING_M) -> DenseCoverage:
    """Seen shares of side-face area and open ground from `viewpoints` (k, 3), sampled
    every `spacing_m`, or more widely where that would take over about MAX_SAMPLES samples
    (the result's spacing_m is the one used)."""
    if not np.isfinite(spacing_m) or spacing_m <= 0:
        raise ProxyError(f"dense coverage spacing must be a positive number of metres, got {spacing_m!r}")
    spacing_m = max(spacing_m, np.sqrt(_surface_area(proxy) / MAX_SAMPLES))
    side, ground = side_samples(proxy, spacing_m), ground_samples(proxy, spacing_m)
    tile_m = TILE_SAMPLES * spacing_m
    side_seen = seen_by_any(proxy, viewpoints, side, alpha_deg, tile_m=tile_m)
    ground_seen = seen_by_any(proxy, viewpoints, ground, alpha_deg, tile_m=tile_m)
    total = np.bincount(side.polyhedron, weights=side.area, minlength=len(proxy.polyhedra))
    got = np.bincount(side.polyhedron, weights=side.area * side_seen, minlength=len(proxy.polyhedra))
    return DenseCoverage(
        side_fraction=float(got.sum() / total.sum()) if total.sum() > 0 else 1.0,
        ground_fraction=float(ground_seen.mean()) if len(ground_seen) else 1.0,
        side_points=len(side_seen), side_points_seen=int(side_seen.sum()),
        ground_points=len(ground_seen), ground_points_seen=int(ground_seen.sum()),
        spacing_m=float(spacing_m),
        per_polyhedron=tuple(float(g / a) if a > 0 else 1.0 for g, a in zip(got, total)),
    )


def plan_dense_coverage(proxy: ProxyMap, plan: ViewpointPlan, alpha_deg: float, *,
                        spacing_m: float = DEFAULT_SPACING_M) -> DenseCoverage:
    """Dense coverage of a plan from its camera positions (its viewpoints unless it
    photographs along a path). The solids are the map's own: VWSGA+'s subdivided
    coverage proxy has the same faces, cut into pieces."""
    views = plan.points if plan.camera_points is None else plan.camera_points
    return dense_coverage(proxy, views, alpha_deg, spacing_m=spacing_m)
