"""Normalised canopy height model: CHM = DSM - DTM on a grid of a chosen resolution."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from .errors import LidarError
from .ground import GroundParams, ground_points, terrain_model
from .pointcloud import PointCloud, crop
from .raster import Raster

# No tree stands higher above the ground (the tallest known is 116 m): taller returns
# are birds, cloud or damaged records, and would become towers in the map.
MAX_CANOPY_M = 150.0


@dataclass(frozen=True, eq=False)
class CanopyModel:
    """The CHM (m above ground, >= 0) and the DTM (m, the cloud's vertical datum) on one
    grid; `ground` says how the ground was found ("classified", "estimated", "given"
    or "unknown" for a bare CHM raster); `area` the area-of-interest polygon (m, 2) in
    CRS units, None for the whole grid."""

    chm: Raster
    dtm: Raster
    ground: str
    area: np.ndarray | None = None
    notes: tuple[str, ...] = ()   # what was dropped or clipped, for the user

    @property
    def inside(self) -> np.ndarray:
        """Boolean (rows, cols): the cells of the area of interest."""
        return np.ones(self.chm.shape, bool) if self.area is None else self.chm.inside(self.area)


def restrict(canopy: CanopyModel, polygon: np.ndarray) -> CanopyModel:
    """The canopy model with `polygon` (CRS units) as its area of interest: the CHM is
    0 (no canopy) at cells whose centre lies outside it."""
    polygon = np.asarray(polygon, float)
    limited = replace(canopy, area=polygon)
    inside = limited.inside
    if inside.sum() < 4:
        raise LidarError("--area: the polygon holds fewer than 4 grid cells")
    chm = canopy.chm
    return replace(limited, chm=Raster(np.where(inside, chm.values, 0.0), chm.transform, chm.crs,
                                       chm.xy_unit_m))


def canopy_model(cloud: PointCloud, *, resolution: float = 0.5,
                 area: tuple[float, float, float, float] | None = None,
                 ground_params: GroundParams = GroundParams()) -> CanopyModel:
    """DSM = highest point per cell (every class but noise), an empty cell taking the
    highest of its 8 neighbours (sparse clouds leave holes in crowns otherwise), DTM from
    the ground points (ground.terrain_model), CHM = DSM - DTM clipped at 0; cells still
    empty are 0 (no canopy).
    `resolution` is the cell size in metres; `area` (xmin, ymin, xmax, ymax, CRS units)
    crops the cloud, default its bounding box."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise LidarError(f"--resolution must be a positive number of metres, got {resolution}")
    if area is not None:
        cloud = crop(cloud, area)
    else:
        (xmin, ymin), (xmax, ymax) = cloud.xyz[:, :2].min(axis=0), cloud.xyz[:, :2].max(axis=0)
        area = (xmin, ymin, xmax, ymax)
    xmin, ymin, xmax, ymax = area
    cell = resolution / cloud.xy_unit_m
    cols, rows = math.ceil((xmax - xmin) / cell), math.ceil((ymax - ymin) / cell)
    if cols < 2 or rows < 2:
        raise LidarError(f"{cloud.source}: the area ({xmax - xmin:.2f} x {ymax - ymin:.2f}) is "
                         f"smaller than 2x2 cells of --resolution {resolution} m")
    if rows * cols > 50_000_000:
        raise LidarError(f"{cloud.source}: {rows} x {cols} cells at --resolution {resolution} m "
                         "is too many; use a coarser resolution or a smaller --area")
    grid = Raster(np.zeros((rows, cols)), (xmin, cell, 0.0, ymax, 0.0, -cell), cloud.crs,
                  cloud.xy_unit_m)
    ground, how = ground_points(cloud, ground_params)
    dtm = terrain_model(ground, grid)
    cells = _cell_index(cloud.xyz, grid)
    too_high = cloud.xyz[:, 2] - dtm.values.ravel()[cells] > MAX_CANOPY_M
    notes = cloud.notes
    if too_high.any():
        notes += (f"{cloud.source}: {int(too_high.sum()):,} point(s) more than {MAX_CANOPY_M:g} m above the "
                  "ground dropped (no tree is that tall)",)
    dsm = _fill_empty(_highest_per_cell(cloud.xyz[~too_high], cells[~too_high], grid))
    chm = np.where(np.isnan(dsm), 0.0, np.clip(dsm - dtm.values, 0.0, None))
    return CanopyModel(Raster(chm, grid.transform, grid.crs, grid.xy_unit_m), dtm, how, notes=notes)


def canopy_from_raster(chm: Raster, dtm: Raster | None = None) -> CanopyModel:
    """A CanopyModel from a ready-made CHM raster (negative cells clipped to 0) and an
    optional DTM on the same grid; without one the ground is z = 0 everywhere."""
    if dtm is not None and (dtm.shape != chm.shape or not np.allclose(dtm.transform, chm.transform)):
        raise LidarError(f"DTM grid {dtm.shape} {dtm.transform} differs from the CHM grid "
                         f"{chm.shape} {chm.transform}")
    values = np.nan_to_num(chm.values, nan=0.0, posinf=0.0, neginf=0.0)
    too_high = values > MAX_CANOPY_M
    notes = ((f"{int(too_high.sum()):,} CHM cell(s) higher than {MAX_CANOPY_M:g} m (or not finite) taken as "
              "no canopy (no tree is that tall)",) if too_high.any() or not np.isfinite(chm.values).all() else ())
    clipped = Raster(np.where(too_high, 0.0, np.clip(values, 0.0, None)), chm.transform, chm.crs, chm.xy_unit_m)
    if dtm is None:
        return CanopyModel(clipped, Raster(np.zeros(chm.shape), chm.transform, chm.crs,
                                           chm.xy_unit_m), "unknown", notes=notes)
    return CanopyModel(clipped, dtm, "given", notes=notes)


def _cell_index(xyz: np.ndarray, grid: Raster) -> np.ndarray:
    """The flat (row * cols + col) grid cell of every point, edges clamped."""
    x0, dx, _, y0, _, dy = grid.transform
    rows, cols = grid.shape
    c = np.clip(((xyz[:, 0] - x0) / dx).astype(np.int64), 0, cols - 1)
    r = np.clip(((xyz[:, 1] - y0) / dy).astype(np.int64), 0, rows - 1)
    return r * cols + c


def _highest_per_cell(xyz: np.ndarray, cells: np.ndarray, grid: Raster) -> np.ndarray:
    """DSM values (NaN where no point fell): an unbuffered maximum per cell, linear in
    the number of points (a sort by cell was the slowest step of large clouds)."""
    rows, cols = grid.shape
    dsm = np.full(rows * cols, -np.inf)
    np.maximum.at(dsm, cells, xyz[:, 2])
    return np.where(np.isinf(dsm), np.nan, dsm).reshape(rows, cols)


def _fill_empty(dsm: np.ndarray) -> np.ndarray:
    """Empty (NaN) cells take the highest of their 3x3 neighbours, if any."""
    empty = np.isnan(dsm)
    neighbours = ndimage.maximum_filter(np.where(empty, -np.inf, dsm), size=3)
    return np.where(empty & np.isfinite(neighbours), neighbours, dsm)
