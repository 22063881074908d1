"""File (LAS/LAZ point cloud or GeoTIFF CHM) -> validated ProxyMap, keeping the
intermediate canopy model and segmentation for figures and reports."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.ops import unary_union

from ...geometry.proxy import ProxyMap
from ...geometry.validation import validate_map
from .chm import CanopyModel, canopy_from_raster, canopy_model, restrict
from .errors import CanopyCoverError, LidarError, NoCanopyError, UnknownGroundError
from .ground import GroundParams
from .pointcloud import read_cloud
from .raster import Raster, crop_raster, read_geotiff
from .segmentation import SegmentParams, Segmentation, segment
from .to_proxy import ASK_GROUND, ground_problem, proxy_from_segmentation

RASTER_SUFFIXES = (".tif", ".tiff")
CLOUD_SUFFIXES = (".las", ".laz")


@dataclass(frozen=True, eq=False)
class LidarProxy:
    """A validated proxy with what it was made from: the canopy model, the
    segmentation, and the number of LiDAR points read (0 for a raster input)."""

    proxy: ProxyMap
    canopy: CanopyModel
    segmentation: Segmentation
    points: int = 0

    @cached_property
    def cover(self) -> float:
        """Share of the area of interest under polyhedra (0..1)."""
        bottoms = [Polygon(p.bottom[:, :2]) for p in self.proxy.polyhedra]
        return unary_union(bottoms).area / Polygon(self.proxy.boundary).area if bottoms else 0.0


def proxy_from_file(path: str | Path, *, resolution: float = 0.5, area=None,
                    params: SegmentParams = SegmentParams(), origin: tuple[float, ...] | None = None,
                    ground_amsl: float | None = None, dtm: str | Path | None = None, gap: float = 0.5,
                    inset: float = 0.1, max_cover: float = 0.9, ground: GroundParams = GroundParams()) -> LidarProxy:
    """Sec. 4.1.1 end to end. A .las/.laz cloud goes through canopy_model at
    `resolution` m; a .tif/.tiff is taken as a CHM. `dtm`, a GeoTIFF DTM, gives the
    ground altitude and relief: on the CHM's grid for a CHM, resampled onto the CHM's
    grid for a cloud (whose own ground still gives the canopy heights: a
    height-normalised cloud with the DTM it was normalised by). `area`, CRS units, is
    the area of interest and the map's boundary: (xmin, ymin, xmax, ymax), or an (m, 2)
    polygon (its bounding box is cropped, the CHM outside it zeroed). A ground with no
    altitude AMSL (a height-normalised cloud or DTM, a CHM without DTM) is refused
    unless `ground_amsl` or `origin`'s third value gives it. The rest as
    proxy_from_canopy."""
    path = Path(path)
    suffix = path.suffix.lower()
    bbox, polygon = _area_of_interest(area)
    area = bbox
    if suffix in RASTER_SUFFIXES:
        chm, terrain = read_geotiff(path), read_geotiff(dtm) if dtm else None
        if area is not None:
            chm = crop_raster(chm, area)
            terrain = crop_raster(terrain, area) if terrain is not None else None
        canopy = canopy_from_raster(chm, terrain)
        points = 0
    elif suffix in CLOUD_SUFFIXES:
        cloud = read_cloud(path)
        canopy = canopy_model(cloud, resolution=resolution, area=area, ground_params=ground)
        if dtm is not None:
            canopy = replace(canopy, dtm=_resampled(read_geotiff(dtm), canopy.chm, Path(dtm)), ground="given")
        points = cloud.n
    else:
        raise LidarError(f"{path}: unknown input type {suffix!r}; expected .las, .laz, .tif or .tiff")
    if polygon is not None:
        canopy = restrict(canopy, polygon)
    try:
        return proxy_from_canopy(canopy, params=params, origin=origin, ground_amsl=ground_amsl, gap=gap,
                                 inset=inset, max_cover=max_cover, name=path.stem, points=points,
                                 meta={"source": path.name, **({"dtm": Path(dtm).name} if dtm else {})})
    except LidarError as exc:
        raise type(exc)(f"{path.name}: {exc}") from exc


def _resampled(dtm: Raster, grid: Raster, path: Path) -> Raster:
    """`dtm` bilinearly at the cell centres of `grid`; the two must share a CRS and the
    DTM must cover the grid to within one of its pixels (beyond, its edge is held)."""
    if (dtm.crs is None) != (grid.crs is None) or (dtm.crs is not None and not dtm.crs.equals(grid.crs)):
        name = lambda r: r.crs.to_string() if r.crs else "none"
        raise LidarError(f"{path}: the DTM's CRS ({name(dtm)}) is not the cloud's ({name(grid)})")
    (gx0, gy0, gx1, gy1), (dx0, dy0, dx1, dy1) = grid.extent, dtm.extent
    pixel = max(abs(dtm.transform[1]), abs(dtm.transform[5]))
    if gx0 < dx0 - pixel or gy0 < dy0 - pixel or gx1 > dx1 + pixel or gy1 > dy1 + pixel:
        raise LidarError(f"{path}: the DTM (x {dx0:.1f}..{dx1:.1f}, y {dy0:.1f}..{dy1:.1f}) does not cover "
                         f"the cloud's area (x {gx0:.1f}..{gx1:.1f}, y {gy0:.1f}..{gy1:.1f})")
    rows, cols = grid.shape
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    values = dtm.interpolate(grid.to_crs(cc.ravel(), rr.ravel())).reshape(rows, cols)
    return Raster(values, grid.transform, grid.crs, grid.xy_unit_m)


def _area_of_interest(area) -> tuple[tuple[float, float, float, float] | None, np.ndarray | None]:
    """(bounding box, polygon or None) of an area given as (xmin, ymin, xmax, ymax) or
    as an (m, 2) polygon, CRS units."""
    if area is None:
        return None, None
    values = np.asarray(area, dtype=float)
    if values.shape == (4,):
        xmin, ymin, xmax, ymax = values
        if np.isfinite(values).all() and xmin < xmax and ymin < ymax:
            return (xmin, ymin, xmax, ymax), None
        raise LidarError(f"--area must be XMIN,YMIN,XMAX,YMAX with XMIN < XMAX and YMIN < YMAX, "
                         f"got {values.tolist()}")
    polygon = values.reshape(-1, 2) if values.ndim == 1 and len(values) % 2 == 0 else values
    shape = Polygon(polygon) if polygon.ndim == 2 and polygon.shape[1] == 2 and len(polygon) >= 3 else None
    if shape is None or not np.isfinite(polygon).all() or not shape.is_valid or shape.area <= 0:
        raise LidarError("--area must be XMIN,YMIN,XMAX,YMAX or a simple polygon X1,Y1,X2,Y2,X3,Y3,... "
                         f"(3 or more vertices, not crossing itself), got {values.tolist()}")
    return shape.bounds, polygon


def proxy_from_canopy(canopy: CanopyModel, *, params: SegmentParams = SegmentParams(),
                      origin: tuple[float, ...] | None = None, ground_amsl: float | None = None,
                      gap: float = 0.5,
                      inset: float = 0.1, max_cover: float = 0.9, name: str = "",
                      points: int = 0, meta: dict | None = None) -> LidarProxy:
    """Segment the CHM (segmentation.segment), build polyhedra in the local frame of
    `origin` with the ground at `ground_amsl` if given (to_proxy), and validate the map
    (planner.geometry.validation). A canopy covering
    more than `max_cover` of the area is refused: the planners need flat ground."""
    for label, value, ok in (("--gap", gap, gap > 0), ("--inset", inset, inset > 0),
                             ("--max-cover", max_cover, 0 < max_cover <= 1)):
        if not (math.isfinite(value) and ok):
            raise LidarError(f"{label} out of range: {value}")
    params.check()
    given = ground_amsl is not None or (origin is not None and len(origin) == 3)
    problem = None if given else ground_problem(canopy)
    if problem:  # before the segmentation, which takes the time
        raise UnknownGroundError(f"{problem}; {ASK_GROUND}")
    seg = segment(canopy.chm, params)
    if not seg.crowns:
        tall = float((canopy.chm.values >= params.min_height)[canopy.inside].mean())
        if tall > max_cover:
            raise CanopyCoverError(
                f"{tall:.0%} of the CHM is canopy above --min-height {params.min_height:g} m "
                "with no crown standing out of it: the cloud looks all vegetation")
        raise NoCanopyError(f"no tree crowns pass --min-height {params.min_height:g} m and "
                            f"--min-area {params.min_area:g} m^2 (tallest CHM cell "
                            f"{canopy.chm.values.max():.1f} m): lower them, or raise --c")
    info = {"parameters": {**params.__dict__, "gap": gap, "inset": inset}, **(meta or {})}
    proxy = proxy_from_segmentation(seg, canopy, origin=origin, ground_amsl=ground_amsl, gap=gap,
                                    inset=inset, name=name, meta=info)
    if not proxy.polyhedra:
        raise NoCanopyError(f"none of the {len(seg.crowns)} crowns keeps --min-area "
                            f"{params.min_area:g} m^2 inside the area after a --gap of {gap:g} m")
    result = LidarProxy(validate_map(proxy), canopy, seg, points)
    if result.cover > max_cover:
        raise CanopyCoverError(
            f"the canopy proxy covers {result.cover:.0%} of the area (more than --max-cover "
            f"{max_cover:.0%}): no flat ground is left to plan over; the cloud looks all "
            "vegetation at these settings (lower --c or --block, or raise --min-height)")
    return result
