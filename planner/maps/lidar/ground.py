"""Ground points and the digital terrain model (DTM) of a point cloud."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay, cKDTree

from .errors import NoGroundError
from .pointcloud import PointCloud
from .raster import Raster

GROUND_CLASSES = (2, 9)  # ASPRS ground and water: both lie on the terrain surface
VEGETATION_CLASSES = (3, 4, 5)


@dataclass(frozen=True)
class GroundParams:
    """Progressive morphological filter (Zhang et al. 2003) for clouds without ground
    classes: a lowest-point grid of `cell` metres, opened with square windows doubling
    up to `max_window` metres; a cell stays ground while it rises less than
    dh0 + slope * (window growth) above the opened surface, capped at dh_max.
    `min_classified`: fewer class-2/9 points than this and the filter is used instead."""

    cell: float = 1.0
    max_window: float = 32.0
    slope: float = 0.3
    dh0: float = 0.3
    dh_max: float = 3.0
    min_classified: int = 10


def ground_points(cloud: PointCloud, params: GroundParams = GroundParams()) -> tuple[np.ndarray, str]:
    """(k, 3) ground points and how they were found: "classified" (ASPRS class 2 / 9)
    or "estimated" (progressive morphological filter on the lowest points)."""
    classified = np.isin(cloud.classification, GROUND_CLASSES)
    if classified.sum() >= params.min_classified:
        return cloud.xyz[classified], "classified"
    if np.isin(cloud.classification, VEGETATION_CLASSES).all():
        raise NoGroundError(f"{cloud.source}: every point is classified vegetation (class 3-5) "
                            "and none ground (2): the cloud is all vegetation, the terrain "
                            "under it is unknown")
    return _morphological_ground(cloud, params), "estimated"


def _lowest_per_cell(xyz: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lowest point of every occupied cell: (k, 3) points, their (row, col) and grid shape."""
    ij = np.floor((xyz[:, :2] - xyz[:, :2].min(axis=0)) / cell).astype(np.int64)
    shape = tuple(ij.max(axis=0) + 1)
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    lowest = np.full(shape[0] * shape[1], np.inf)
    np.minimum.at(lowest, flat, xyz[:, 2])  # linear time; then one point per cell at its minimum
    at_min = np.flatnonzero(xyz[:, 2] == lowest[flat])
    _, first = np.unique(flat[at_min], return_index=True)
    pick = at_min[first]
    return xyz[pick], ij[pick], shape


def _morphological_ground(cloud: PointCloud, params: GroundParams) -> np.ndarray:
    cell = params.cell / cloud.xy_unit_m
    lowest, ij, shape = _lowest_per_cell(cloud.xyz, cell)
    surface = np.full(shape, np.nan)
    surface[ij[:, 0], ij[:, 1]] = lowest[:, 2]
    # empty cells take their nearest occupied neighbour's height before filtering
    _, (ri, ci) = ndimage.distance_transform_edt(np.isnan(surface), return_indices=True)
    surface = surface[ri, ci]
    is_ground = np.ones(shape, bool)
    half, previous = 1, None
    while (2 * half + 1) * params.cell <= params.max_window:
        size = 2 * half + 1
        opened = ndimage.grey_opening(surface, size=(size, size))
        dh = params.dh0 if previous is None else min(
            params.dh0 + params.slope * (size - previous) * params.cell, params.dh_max)
        is_ground &= surface - opened <= dh
        surface, previous, half = opened, size, half * 2
    keep = is_ground[ij[:, 0], ij[:, 1]]
    if keep.sum() < 3:
        raise NoGroundError(f"{cloud.source}: no ground points (class 2) and the morphological "
                         "ground filter found fewer than 3; cannot build a terrain model")
    return lowest[keep]


def terrain_model(ground: np.ndarray, grid: Raster) -> Raster:
    """DTM on `grid`'s cell centres: linear interpolation of the ground points over their
    Delaunay triangulation (what scipy's griddata "linear" computes), nearest ground
    point outside its convex hull. Ground points are first thinned to the lowest per
    cell, which bounds the triangulation's size."""
    if len(ground) < 3 or np.linalg.matrix_rank(ground[:, :2] - ground[0, :2]) < 2:
        raise NoGroundError("ground: need at least 3 non-collinear ground points for a DTM")
    thinned, _, _ = _lowest_per_cell(ground, abs(grid.transform[1]))
    x0, dx, _, y0, _, dy = grid.transform
    # fractional pixel coordinates: small numbers keep Qhull exact, and cell centres
    # sit at (col + 0.5, row + 0.5)
    uv = np.column_stack([(thinned[:, 0] - x0) / dx, (thinned[:, 1] - y0) / dy])
    z = np.full(grid.shape, np.nan)
    if np.linalg.matrix_rank(uv - uv[0]) == 2:
        _rasterise_triangles(Delaunay(uv), thinned[:, 2], z)
    outside = np.isnan(z)
    if outside.any():
        rows, cols = np.nonzero(outside)
        _, nearest = cKDTree(uv).query(np.column_stack([cols + 0.5, rows + 0.5]))
        z[outside] = thinned[nearest, 2]
    return Raster(z, grid.transform, grid.crs, grid.xy_unit_m)


def _rasterise_triangles(tri: Delaunay, values: np.ndarray, out: np.ndarray) -> None:
    """Write into `out` the barycentric interpolation of `values` at every cell centre
    covered by a triangle, by scanlines: each (triangle, row) pair gives the span of
    columns inside the triangle, all pairs at once in numpy. (Point location per cell,
    scipy's walk or matplotlib's trapezoid map, took seconds per sample instead.)"""
    rows, cols = out.shape
    corners = tri.points[tri.simplices]                                  # (t, 3, 2)
    u, v = corners[..., 0], corners[..., 1]
    r0 = np.clip(np.ceil(v.min(axis=1) - 0.5), 0, rows).astype(np.int64)
    r1 = np.clip(np.floor(v.max(axis=1) - 0.5), -1, rows - 1).astype(np.int64)
    spans = np.maximum(r1 - r0 + 1, 0)
    owner = np.repeat(np.arange(len(spans)), spans)
    row = r0[owner] + np.arange(len(owner)) - np.repeat(np.cumsum(spans) - spans, spans)
    y = row + 0.5
    left, right = np.full(len(owner), np.inf), np.full(len(owner), -np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):                                # the three edges
        ua, va, ub, vb = u[owner, a], v[owner, a], u[owner, b], v[owner, b]
        crosses = (np.minimum(va, vb) <= y) & (y <= np.maximum(va, vb)) & (va != vb)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(crosses, ua + (y - va) * (ub - ua) / (vb - va), np.nan)
        left, right = np.fmin(left, x), np.fmax(right, x)
    c0 = np.clip(np.ceil(left - 0.5), 0, cols).astype(np.int64)
    c1 = np.clip(np.floor(right - 0.5), -1, cols - 1).astype(np.int64)
    width = np.maximum(c1 - c0 + 1, 0)
    cell_owner = np.repeat(owner, width)
    cell_row = np.repeat(row, width)
    cell_col = np.repeat(c0, width) + np.arange(len(cell_owner)) - np.repeat(np.cumsum(width) - width, width)
    # barycentric coordinates from each triangle's edge vectors (Delaunay.transform
    # would do it too, but computes per simplex in a loop: seconds per sample)
    a = corners[cell_owner, 0]
    e1, e2 = corners[cell_owner, 1] - a, corners[cell_owner, 2] - a
    d = np.column_stack([cell_col + 0.5, cell_row + 0.5]) - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
        b2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
    ok = np.isfinite(b1) & np.isfinite(b2)                               # skip flat slivers
    z = values[tri.simplices[cell_owner]]
    out[cell_row[ok], cell_col[ok]] = (z[:, 0] + b1 * (z[:, 1] - z[:, 0]) + b2 * (z[:, 2] - z[:, 0]))[ok]
