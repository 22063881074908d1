"""North-up rasters (CHM, DSM, DTM) with a GDAL-style affine transform, and GeoTIFF reading
through tifffile's GeoTIFF tags."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import math

import numpy as np
import shapely
import tifffile
from shapely.geometry import Polygon
from pyproj import CRS

from .errors import CloudReadError, EmptyAreaError, LidarError


@dataclass(frozen=True, eq=False)
class Raster:
    """`values` (rows, cols) in metres; `transform` = GDAL geotransform (x_west, dx, 0,
    y_north, 0, -dy) in CRS units, pixel (col, row) covering x_west + [col, col+1)*dx,
    y_north - [row, row+1)*dy; `crs` None means x, y are metres east / north."""

    values: np.ndarray
    transform: tuple[float, float, float, float, float, float]
    crs: CRS | None = None
    xy_unit_m: float = 1.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    @property
    def pixel_m(self) -> tuple[float, float]:
        """Pixel width and height in metres."""
        return self.transform[1] * self.xy_unit_m, -self.transform[5] * self.xy_unit_m

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in CRS units."""
        x0, dx, _, y0, _, dy = self.transform
        rows, cols = self.shape
        return x0, y0 + rows * dy, x0 + cols * dx, y0

    def to_crs(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Fractional pixel coordinates (0 = the west / north edge) -> (n, 2) CRS x, y."""
        x0, dx, _, y0, _, dy = self.transform
        return np.column_stack([x0 + np.asarray(cols) * dx, y0 + np.asarray(rows) * dy])

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) CRS x, y -> fractional pixel coordinates (col, row), inverse of to_crs."""
        x0, dx, _, y0, _, dy = self.transform
        xy = np.atleast_2d(xy)
        return np.column_stack([(xy[:, 0] - x0) / dx, (xy[:, 1] - y0) / dy])

    def inside(self, polygon: np.ndarray) -> np.ndarray:
        """Boolean (rows, cols): cells whose centre lies inside the CRS `polygon` (m, 2)."""
        rows, cols = self.shape
        cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        xy = self.to_crs(cc.ravel(), rr.ravel())
        return shapely.contains_xy(Polygon(polygon), xy[:, 0], xy[:, 1]).reshape(rows, cols)

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """Values of the pixels holding the CRS points `xy` (n, 2), clamped to the edge."""
        x0, dx, _, y0, _, dy = self.transform
        xy = np.atleast_2d(xy)
        cols = np.clip(((xy[:, 0] - x0) / dx).astype(int), 0, self.shape[1] - 1)
        rows = np.clip(((xy[:, 1] - y0) / dy).astype(int), 0, self.shape[0] - 1)
        return self.values[rows, cols]

    def interpolate(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear values between the pixel centres at the CRS points `xy` (n, 2); beyond
        the outermost centres the edge values are held."""
        rows, cols = self.shape
        uv = self.to_pixels(xy) - 0.5   # centres at whole numbers
        u, v = np.clip(uv[:, 0], 0.0, cols - 1), np.clip(uv[:, 1], 0.0, rows - 1)
        c0, r0 = np.minimum(u.astype(int), cols - 2), np.minimum(v.astype(int), rows - 2)
        fu, fv = u - c0, v - r0
        z = self.values
        upper = z[r0, c0] * (1 - fu) + z[r0, c0 + 1] * fu
        lower = z[r0 + 1, c0] * (1 - fu) + z[r0 + 1, c0 + 1] * fu
        return upper * (1 - fv) + lower * fv


def crop_raster(grid: Raster, area: tuple[float, float, float, float]) -> Raster:
    """The whole pixels of `grid` that meet `area` (xmin, ymin, xmax, ymax, CRS units)."""
    xmin, ymin, xmax, ymax = area
    x0, dx, _, y0, _, dy = grid.transform
    rows, cols = grid.shape
    c0, c1 = max(0, math.floor((xmin - x0) / dx)), min(cols, math.ceil((xmax - x0) / dx))
    r0, r1 = max(0, math.floor((ymax - y0) / dy)), min(rows, math.ceil((ymin - y0) / dy))
    if c1 - c0 < 2 or r1 - r0 < 2:
        gx0, gy0, gx1, gy1 = grid.extent
        raise EmptyAreaError(f"no raster cells in the area {xmin:g},{ymin:g},{xmax:g},{ymax:g}; the "
                             f"raster spans x {gx0:.1f}..{gx1:.1f}, y {gy0:.1f}..{gy1:.1f}")
    return Raster(grid.values[r0:r1, c0:c1], (x0 + c0 * dx, dx, 0.0, y0 + r0 * dy, 0.0, dy),
                  grid.crs, grid.xy_unit_m)


def raster(values: np.ndarray, transform, *, crs: CRS | str | int | None = None) -> Raster:
    """A Raster from a numpy array and its GDAL geotransform (north-up, no rotation);
    NaN cells become 0 (no canopy)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or min(values.shape) < 2:
        raise LidarError(f"raster: need a 2-D array of at least 2x2 cells, got shape {values.shape}")
    transform = tuple(float(t) for t in transform)
    if len(transform) != 6 or transform[2] or transform[4]:
        raise LidarError(f"raster: transform {transform} must be a north-up GDAL geotransform "
                         "(x_west, dx, 0, y_north, 0, -dy)")
    if not (transform[1] > 0 and transform[5] < 0):
        raise LidarError(f"raster: transform {transform} needs dx > 0 and a negative dy (north-up)")
    crs = None if crs is None else CRS.from_user_input(crs)
    if crs is not None and not crs.is_projected:
        raise LidarError(f"raster: CRS {crs.name!r} is not projected; reproject to a metric CRS")
    unit = 1.0 if crs is None else float(crs.axis_info[0].unit_conversion_factor)
    return Raster(np.nan_to_num(values, nan=0.0), transform, crs, unit)


def read_geotiff(path: str | Path) -> Raster:
    """A single-band GeoTIFF (ModelPixelScale + ModelTiepoint, EPSG from the GeoKeys);
    GDAL_NODATA cells become NaN-free zeros."""
    path = Path(path)
    if not path.is_file():
        raise CloudReadError(f"{path}: no such file")
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            values = page.asarray().astype(float)
            geo = tif.geotiff_metadata or {}
            nodata = page.tags.get("GDAL_NODATA")
    except Exception as exc:
        raise CloudReadError(f"{path}: not a readable GeoTIFF ({exc})") from exc
    if "ModelPixelScale" not in geo or "ModelTiepoint" not in geo:
        raise CloudReadError(f"{path}: no ModelPixelScale / ModelTiepoint GeoTIFF tags "
                             "(rotated or unreferenced rasters are not supported)")
    if values.ndim != 2:
        raise CloudReadError(f"{path}: expected one band, got shape {values.shape}")
    if nodata is not None:
        values[values == float(nodata.value)] = np.nan
    sx, sy = geo["ModelPixelScale"][:2]
    i, j, _, x, y = geo["ModelTiepoint"][:5]
    if int(geo.get("GTRasterTypeGeoKey", 1)) == 2:  # RasterPixelIsPoint: tie at pixel centre
        i, j = i - 0.5, j - 0.5
    epsg = geo.get("ProjectedCSTypeGeoKey")
    crs = int(epsg) if epsg and int(epsg) != 32767 else None
    try:
        return raster(values, (x - i * sx, sx, 0.0, y + j * sy, 0.0, -sy), crs=crs)
    except LidarError as exc:
        raise LidarError(f"{path}: {exc}") from exc
