"""Seeded random geometric proxies: the Monte Carlo maps of Sec. 4.2 and the Voronoi
maps of Appendix A. Both give convex frustums, non-overlapping and inside a square
boundary, whose top is a shrunken copy of the bottom lifted to a random height."""
from __future__ import annotations

import numpy as np
import shapely
from scipy.spatial import Voronoi
from shapely.geometry import Polygon

from ..geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap

DEFAULT_ORIGIN = GeoOrigin(47.4815, -121.8253, 130.0)  # a wooded slope in King County, WA
CLEARANCE_M = 1.0  # free ground kept between polyhedra and to the boundary
# A launch point 2 m outside the south-west corner: every polyhedron of a generated map
# keeps CLEARANCE_M from the boundary, so this one is >= 3 sqrt(2) = 4.24 m from all of
# them, clear of the planner's default 3 m clearance on every seed (the corner (0, 0)
# itself can be 1.4 m from a polyhedron).
CLEAR_LAUNCH_XY = (-2.0, -2.0)


def _square(size: float) -> np.ndarray:
    return np.array([[0.0, 0.0], [size, 0.0], [size, size], [0.0, size]])


def _frustum(bottom_xy: np.ndarray, height: float, top_scale: float, name: str) -> Polyhedron:
    """Bottom polygon on the ground; the top is the bottom shrunk about its centroid."""
    c = bottom_xy.mean(0)
    top_xy = c + top_scale * (bottom_xy - c)
    n = len(bottom_xy)
    return Polyhedron(np.column_stack([bottom_xy, np.zeros(n)]), np.column_stack([top_xy, np.full(n, height)]), name)


def _fits(poly: Polygon, placed: list[Polygon], area: Polygon) -> bool:
    return (shapely.buffer(area, -CLEARANCE_M).contains(poly)
            and all(poly.distance(q) > CLEARANCE_M for q in placed))


def monte_carlo_map(
    seed: int,
    *,
    size: float = 40.0,
    n_poly: tuple[int, int] = (4, 10),
    sides: tuple[int, int] = (3, 6),
    height: tuple[float, float] = (10.0, 25.0),
    radius: tuple[float, float] = (2.0, 5.0),
    top_scale: tuple[float, float] = (0.75, 0.95),
    origin: GeoOrigin = DEFAULT_ORIGIN,
) -> ProxyMap:
    """Sec. 4.2: a size x size m area with n_poly (inclusive range) convex frustums of
    `sides` sides and `height` m, placed by rejection so that none overlap or leave the
    boundary. The seed leaves footprint size and top shrink unstated; `radius` and
    `top_scale` set them. Raises ProxyError if the polyhedra cannot be placed."""
    rng = np.random.default_rng(seed)
    area = Polygon(_square(size))
    target = int(rng.integers(n_poly[0], n_poly[1] + 1))
    placed: list[Polygon] = []
    polys: list[Polyhedron] = []
    for _ in range(200 * target):
        if len(polys) == target:
            break
        n = int(rng.integers(sides[0], sides[1] + 1))
        # convex: n sorted angles on a circle, jittered around a regular n-gon
        angles = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n + rng.uniform(0, 2 * np.pi)
        r = rng.uniform(*radius)
        centre = rng.uniform(0, size, 2)
        xy = centre + r * np.column_stack([np.cos(angles), np.sin(angles)])
        shape = Polygon(xy)
        if not _fits(shape, placed, area):
            continue
        placed.append(shape)
        polys.append(_frustum(xy, float(rng.uniform(*height)), float(rng.uniform(*top_scale)), f"P{len(polys)}"))
    if len(polys) < target:
        raise ProxyError(f"monte_carlo_map(seed={seed}): placed {len(polys)} of {target} polyhedra")
    return ProxyMap(_square(size), tuple(polys), origin, name=f"monte-carlo-{seed}",
                    meta={"generator": "monte_carlo", "seed": seed})


def _with_sides(xy: np.ndarray, n: int, min_edge: float = 0.5) -> np.ndarray:
    """Delete the vertex with the shortest adjacent edges, or split the longest edge,
    until the convex polygon has n vertices and no edge under `min_edge` (Appendix A)."""
    xy = np.asarray(xy, float)
    while len(xy) > 3 and np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1).min() < min_edge:
        edge = np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1)
        xy = np.delete(xy, int(np.argmin(edge + np.roll(edge, 1))), axis=0)
    while len(xy) > n:
        edge = np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1)
        xy = np.delete(xy, int(np.argmin(edge + np.roll(edge, 1))), axis=0)
    while len(xy) < n:
        edge = np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1)
        i = int(np.argmax(edge))
        xy = np.insert(xy, i + 1, (xy[i] + xy[(i + 1) % len(xy)]) / 2, axis=0)
    return xy


def voronoi_map(
    seed: int,
    *,
    size: float = 40.0,
    n_poly: tuple[int, int] = (3, 15),
    sides: tuple[int, int] = (3, 5),
    height: tuple[float, float] = (10.0, 25.0),
    unused_regions: int = 4,
    bottom_scale: tuple[float, float] = (0.5, 0.8),
    top_scale: tuple[float, float] = (0.75, 0.95),
    origin: GeoOrigin = DEFAULT_ORIGIN,
) -> ProxyMap:
    """Appendix A: a Voronoi diagram of n_poly + `unused_regions` random seeds, regions
    shuffled, the first n_poly clipped to the area, shrunk about their centroids (which
    keeps the convex cells apart), brought to 3..5 sides and lifted into frustums."""
    rng = np.random.default_rng(seed)
    area = Polygon(_square(size))
    target = int(rng.integers(n_poly[0], n_poly[1] + 1))
    pts = rng.uniform(0, size, (target + unused_regions, 2))
    # mirror the seeds across the four sides so every cell inside the area is bounded
    mirrored = [pts, pts * [-1, 1], pts * [1, -1], pts * [-1, 1] + [2 * size, 0], pts * [1, -1] + [0, 2 * size]]
    vor = Voronoi(np.concatenate(mirrored))
    order = rng.permutation(len(pts))
    placed: list[Polygon] = []
    polys: list[Polyhedron] = []
    for i in order:
        if len(polys) == target:
            break
        cell = Polygon(vor.vertices[vor.regions[vor.point_region[i]]]).intersection(area)
        c = np.asarray(cell.centroid.coords[0])
        ring = np.asarray(shapely.geometry.polygon.orient(cell).exterior.coords)[:-1]
        xy = _with_sides(c + rng.uniform(*bottom_scale) * (ring - c), int(rng.integers(sides[0], sides[1] + 1)))
        shape = Polygon(xy)
        if shape.area < 1.0 or not shape.is_valid or not _fits(shape, placed, area):
            continue
        placed.append(shape)
        polys.append(_frustum(xy, float(rng.uniform(*height)), float(rng.uniform(*top_scale)), f"V{len(polys)}"))
    return ProxyMap(_square(size), tuple(polys), origin, name=f"voronoi-{seed}",
                    meta={"generator": "voronoi", "seed": seed})


def forest_map(
    width_m: float,
    height_m: float,
    trees_per_ha: float,
    seed: int,
    *,
    sides: tuple[int, int] = (3, 6),
    height: tuple[float, float] = (10.0, 25.0),
    radius: tuple[float, float] = (1.5, 3.0),
    top_scale: tuple[float, float] = (0.75, 0.95),
    origin: GeoOrigin = DEFAULT_ORIGIN,
) -> ProxyMap:
    """A forest stand for measuring the planner at scale: a width x height m area with
    round(trees_per_ha x area) Sec. 4.2 frustums, placed by rejection like
    monte_carlo_map but with a grid of placed footprints, so that checking a candidate
    costs its neighbours, not every tree. Raises ProxyError if they cannot be placed."""
    if not (width_m > 0 and height_m > 0 and trees_per_ha > 0):
        raise ProxyError(f"forest_map: width, height and trees_per_ha must be positive, got "
                         f"{width_m:g}, {height_m:g}, {trees_per_ha:g}")
    rng = np.random.default_rng(seed)
    target = int(round(trees_per_ha * width_m * height_m / 10_000))
    cell = 2 * radius[1] + CLEARANCE_M
    grid: dict[tuple[int, int], list[Polygon]] = {}
    polys: list[Polyhedron] = []
    low, high = np.array([CLEARANCE_M, CLEARANCE_M]), np.array([width_m, height_m]) - CLEARANCE_M
    for _ in range(200 * target):
        if len(polys) == target:
            break
        n = int(rng.integers(sides[0], sides[1] + 1))
        angles = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n + rng.uniform(0, 2 * np.pi)
        r = rng.uniform(*radius)
        centre = rng.uniform(0, 1, 2) * [width_m, height_m]
        xy = centre + r * np.column_stack([np.cos(angles), np.sin(angles)])
        if (xy < low).any() or (xy > high).any():
            continue
        shape = Polygon(xy)
        gx, gy = int(centre[0] // cell), int(centre[1] // cell)
        near = [q for i in (-1, 0, 1) for j in (-1, 0, 1) for q in grid.get((gx + i, gy + j), ())]
        if any(shape.distance(q) <= CLEARANCE_M for q in near):
            continue
        grid.setdefault((gx, gy), []).append(shape)
        polys.append(_frustum(xy, float(rng.uniform(*height)), float(rng.uniform(*top_scale)), f"T{len(polys)}"))
    if len(polys) < target:
        raise ProxyError(f"forest_map(seed={seed}): placed {len(polys)} of {target} trees "
                         f"({trees_per_ha:g}/ha is too dense for crowns of radius {radius[1]:g} m)")
    boundary = np.array([[0.0, 0.0], [width_m, 0.0], [width_m, height_m], [0.0, height_m]])
    return ProxyMap(boundary, tuple(polys), origin, name=f"forest-{seed}",
                    meta={"generator": "forest", "seed": seed, "trees_per_ha": trees_per_ha})
