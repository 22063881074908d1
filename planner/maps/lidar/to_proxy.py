"""Crowns in pixel space -> a ProxyMap in the local ENU frame of a geodetic origin.

Vertex convention (documented for the planners): every bottom polygon lies at z = 0,
on the ground (the flat ground of Sec. 3.1.1, or the terrain grid); its top polygon is
the same outline moved `inset` metres inwards (mitre offset, so a box stays a box) at
the crown's height, so the top projects strictly inside the bottom; both
counter-clockwise, vertex i above vertex i.
Against a polygonal area of interest a box that crosses its edge keeps only its part
inside (no longer a box).

Ground: the origin's altitude AMSL is the DTM there, unless --ground-amsl or --origin's
ALT gives it; a DTM that is height-normalised (95 % of it within 1 m of 0 m) or missing
(a bare CHM) has no altitude, and is refused without one. Where the DTM has relief
(TERRAIN_RELIEF_M or more inside the area) the map keeps it as a terrain grid in the
local frame, shifted by the same datum offset as the origin, and polyhedron heights
(from the CHM) are heights above it; epsilon is then what that grid misses of the DTM.
On flatter ground the map is flat at the origin's altitude and epsilon is the DTM's
range inside the area, the relief the flat-ground model hides.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pyproj import CRS, Transformer
from shapely.geometry import Polygon as ShapelyPolygon, box

from ...geometry.geodesy import enu_to_geodetic, geodetic_to_enu
from ...geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
from ...geometry.rings import counter_clockwise
from ...geometry.terrain import AMSL_RANGE_M, Terrain, height_at
from .chm import CanopyModel
from .errors import LidarError, NoCrsError, UnknownGroundError
from .overlap import clip_boxes, separate_boxes, separate_outlines
from .segmentation import Segmentation

WGS84 = CRS.from_epsg(4326)
MAX_ORIGIN_DISTANCE_M = 10_000.0  # a flat local frame further away bends with the Earth
MIN_EDGE_M = 0.01  # shortest polygon edge kept (the validator calls < 1 mm degenerate)
# A DTM whose cells lie (95 % of them) within this of 0 m is height-normalised: real
# ground that low and that flat is a tidal flat, and its altitude is better given.
NORMALISED_GROUND_M = 1.0
TERRAIN_RELIEF_M = 1.0      # less relief inside the area: flat ground at the origin's altitude
TERRAIN_CELL_M = 1.0        # the terrain grid's finest spacing (coarser for large areas)
TERRAIN_MAX_NODES = 250_000  # ~2 MB of map file
ASK_GROUND = "give --ground-amsl M or --origin LAT,LON,ALT or --dtm FILE"
_GROUND_FROM = {"classified": "classified ground returns", "estimated": "ground found by the "
                "morphological filter", "given": "--dtm"}


def proxy_from_segmentation(seg: Segmentation, canopy: CanopyModel, *,
                            origin: tuple[float, ...] | None = None, ground_amsl: float | None = None,
                            gap: float = 0.5, inset: float = 0.1, name: str = "",
                            meta: dict | None = None) -> ProxyMap:
    """The crowns of `seg` as polyhedra over the area of interest (canopy.area, else
    the CHM extent), which becomes the map's boundary.
    `origin`: (lat, lon) or (lat, lon, ground AMSL) of the local (0, 0); default the
    CHM's south-west corner, its ground AMSL the DTM there (or `ground_amsl`; one of
    them is required when the DTM has no altitude, see ground_problem). `gap` (m): least distance
    between polyhedra and from the boundary; overlapping crowns are merged or separated
    (overlap.py) so that the map validates."""
    chm = canopy.chm
    px_w, px_h = chm.pixel_m
    rows, cols = chm.shape
    gap_px = gap / min(px_w, px_h)  # at least `gap` along both axes
    min_area_px = seg.params.min_area / (px_w * px_h)
    area_px = ShapelyPolygon(chm.to_pixels(canopy.area)) if canopy.area is not None else None
    extent_px = area_px.bounds if area_px is not None else (0.0, 0.0, float(cols), float(rows))
    heights = np.array([c.height for c in seg.crowns], float)
    if seg.params.shape == "box":
        boxes = np.array([[c.outline[:, 0].min(), c.outline[:, 1].min(),
                           c.outline[:, 0].max(), c.outline[:, 1].max()] for c in seg.crowns],
                         float).reshape(-1, 4)
        boxes, heights = separate_boxes(boxes, heights, extent=extent_px, gap=gap_px)
        if area_px is None or area_px.equals(box(*extent_px)):
            outlines = [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) for x0, y0, x1, y1 in boxes]
        else:
            outlines, heights = clip_boxes(boxes, heights, area=area_px, gap=gap_px, min_area=min_area_px)
    else:
        outlines, heights = separate_outlines([c.outline for c in seg.crowns], heights,
                                              area=area_px if area_px is not None else box(*extent_px), gap=gap_px,
                                              min_area=min_area_px)
    frame = _local_frame(canopy, origin, ground_amsl)
    to_local, geo = frame.to_local, frame.origin
    polyhedra = []
    for k, (outline, height) in enumerate(zip(outlines, heights)):
        bottom_xy = _drop_short_edges(counter_clockwise(to_local(chm.to_crs(outline[:, 0], outline[:, 1]))))
        top_xy = _inset(bottom_xy, min(inset, 0.25 * _min_width(bottom_xy)))
        polyhedra.append(Polyhedron(np.column_stack([bottom_xy, np.zeros(len(bottom_xy))]),
                                    np.column_stack([top_xy, np.full(len(top_xy), height)]),
                                    name=f"tree-{k + 1:03d}"))
    if canopy.area is None:
        corners = np.array([[0, rows], [cols, rows], [cols, 0], [0, 0]], float)
        boundary = counter_clockwise(to_local(chm.to_crs(corners[:, 0], corners[:, 1])))
    else:
        boundary = _drop_short_edges(counter_clockwise(to_local(np.asarray(canopy.area, float))))
    dtm = canopy.dtm.values[canopy.inside]
    terrain, epsilon = _terrain(canopy, frame, boundary)
    info = {"ground": canopy.ground, "crs": chm.crs.to_string() if chm.crs else None,
            "shape": seg.params.shape, "resolution_m": px_w,
            "dtm_range_m": [float(dtm.min()), float(dtm.max())],
            "origin_from": frame.origin_from, "ground_amsl_from": frame.ground_from,
            "datum_offset_m": frame.offset}
    info.update(meta or {})
    return ProxyMap(boundary, tuple(polyhedra), geo, epsilon=epsilon, name=name, meta=info, terrain=terrain)


def ground_problem(canopy: CanopyModel) -> str | None:
    """Why the canopy model's ground has no altitude AMSL (a bare CHM, or a DTM that is
    height-normalised: 95 % of its cells within NORMALISED_GROUND_M of 0 m), or None."""
    if canopy.ground == "unknown":
        return "a canopy height model without a DTM has no elevation, so its ground altitude AMSL is unknown"
    dtm = canopy.dtm.values[canopy.inside]
    spread = float(np.quantile(np.abs(dtm), 0.95))
    if spread > NORMALISED_GROUND_M:
        return None
    what = {"classified": "ground returns have", "estimated": "the ground estimated by the morphological "
            "filter (no ground class) has", "given": "the DTM has"}[canopy.ground]
    subject = "DTM" if canopy.ground == "given" else "cloud"
    return (f"{what} median {float(np.median(dtm)):.2f} m (95 % within {spread:.2f} m of 0 m): the {subject} "
            "is height-normalised, so its ground altitude AMSL is unknown")


@dataclass(frozen=True)
class _Frame:
    """The local frame of a map: CRS (n, 2) <-> local ENU (n, 2) functions, the
    GeoOrigin, where the origin and its ground altitude came from, and the datum offset
    (m) that turns the DTM's heights into altitudes AMSL."""

    to_local: Callable[[np.ndarray], np.ndarray]
    from_local: Callable[[np.ndarray], np.ndarray]
    origin: GeoOrigin
    origin_from: str
    ground_from: str
    offset: float


def _ground_amsl(canopy: CanopyModel, origin: tuple[float, ...] | None, ground_amsl: float | None,
                 at_origin: float) -> tuple[float, str]:
    """(ground altitude AMSL at the origin, where it came from)."""
    low, high = AMSL_RANGE_M
    given = [(v, label) for v, label in ((ground_amsl, "--ground-amsl"),
                                          (origin[2] if origin is not None and len(origin) == 3 else None,
                                           "--origin's ALT")) if v is not None]
    if len(given) == 2:
        raise LidarError("--ground-amsl and --origin's ALT both give the ground altitude: give one of them")
    if given:
        value, label = given[0]
        if not (np.isfinite(value) and low <= value <= high):
            raise LidarError(f"{label} {value:g} is outside {low:g}..{high:g} m AMSL")
        return float(value), label
    problem = ground_problem(canopy)
    if problem:
        raise UnknownGroundError(f"{problem}; {ASK_GROUND}")
    return at_origin, f"the DTM at the origin, from {_GROUND_FROM[canopy.ground]}"


def _terrain(canopy: CanopyModel, frame: _Frame, boundary: np.ndarray) -> tuple[Terrain | None, float]:
    """(the terrain grid or None for flat ground, epsilon)."""
    chm = canopy.chm
    inside = canopy.inside
    dtm = canopy.dtm.values[inside]
    relief = float(dtm.max() - dtm.min())
    if relief < TERRAIN_RELIEF_M or canopy.ground == "unknown":
        return None, relief
    x0, y0, x1, y1 = chm.extent
    corners = frame.to_local(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float))
    # the grid spans the CHM, the boundary and the origin (whose ground it must agree with)
    low = np.floor(np.minimum.reduce([corners.min(axis=0), boundary.min(axis=0), np.zeros(2)]))
    high = np.maximum.reduce([corners.max(axis=0), boundary.max(axis=0), np.zeros(2)])
    cell = max(TERRAIN_CELL_M, min(chm.pixel_m))
    while np.prod(np.ceil((high - low) / cell) + 1) > TERRAIN_MAX_NODES:
        cell *= 1.5
    cols, rows = (int(v) for v in np.ceil((high - low) / cell) + 1)
    gx, gy = np.meshgrid(low[0] + cell * np.arange(cols), low[1] + cell * np.arange(rows))
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    heights = canopy.dtm.interpolate(frame.from_local(nodes)) + frame.offset
    terrain = Terrain(float(low[0]), float(low[1]), float(cell), np.round(heights, 2).reshape(rows, cols))
    # epsilon: the most the grid misses of the DTM at a cell centre inside the area
    rr, cc = np.nonzero(inside)
    centres = frame.to_local(chm.to_crs(cc + 0.5, rr + 0.5))
    missed = np.abs(height_at(terrain, centres) - (dtm + frame.offset))
    return terrain, float(np.ceil(missed.max() * 100) / 100)


def _local_frame(canopy: CanopyModel, origin: tuple[float, ...] | None,
                 ground_amsl: float | None = None) -> _Frame:
    chm = canopy.chm
    xmin, ymin, _, _ = chm.extent
    if origin is not None and len(origin) not in (2, 3):
        raise LidarError(f"--origin must be LAT,LON or LAT,LON,ALT, got {origin}")
    if chm.crs is None:
        if origin is None:
            raise NoCrsError("the input has no CRS: pass --origin LAT,LON (the south-west "
                             "corner's position; x, y are then taken as metres east, north)")
        at_origin = float(canopy.dtm.interpolate(np.array([[xmin, ymin]]))[0])
        ground, ground_from = _ground_amsl(canopy, origin, ground_amsl, at_origin)
        geo = GeoOrigin(float(origin[0]), float(origin[1]), ground)
        unit = chm.xy_unit_m
        return _Frame(lambda xy: (np.asarray(xy) - [xmin, ymin]) * unit,
                      lambda xy: np.asarray(xy) / unit + [xmin, ymin], geo,
                      "--origin, at the input's south-west corner (no CRS)", ground_from, ground - at_origin)
    to_wgs = Transformer.from_crs(chm.crs, WGS84, always_xy=True)
    from_wgs = Transformer.from_crs(WGS84, chm.crs, always_xy=True)
    if origin is None:
        lon, lat = to_wgs.transform(xmin, ymin)
        origin_crs = (xmin, ymin)
        origin_from = "the area's south-west corner"
    else:
        lat, lon = origin[0], origin[1]
        if not (np.isfinite(lat) and np.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180):
            raise LidarError(f"--origin {lat}, {lon} is not a valid WGS84 latitude, longitude")
        origin_crs = from_wgs.transform(lon, lat)
        x0, y0, x1, y1 = chm.extent
        away = float(np.hypot(origin_crs[0] - (x0 + x1) / 2, origin_crs[1] - (y0 + y1) / 2)) * chm.xy_unit_m
        if not away <= MAX_ORIGIN_DISTANCE_M:
            raise LidarError(f"--origin {lat}, {lon} lies {away / 1000:,.0f} km from the area; the "
                             f"local frame is flat, so its origin must be within "
                             f"{MAX_ORIGIN_DISTANCE_M / 1000:g} km of it")
        origin_from = "--origin"
    at_origin = float(canopy.dtm.interpolate(np.array([origin_crs]))[0])
    ground, ground_from = _ground_amsl(canopy, origin, ground_amsl, at_origin)
    geo = GeoOrigin(float(lat), float(lon), ground)

    def to_local(xy: np.ndarray) -> np.ndarray:
        lon_, lat_ = to_wgs.transform(xy[:, 0], xy[:, 1])
        lla = np.column_stack([lat_, lon_, np.full(len(xy), geo.ground_amsl_m)])
        return geodetic_to_enu(geo, lla)[:, :2]

    def from_local(xy: np.ndarray) -> np.ndarray:
        lla = enu_to_geodetic(geo, np.column_stack([xy, np.zeros(len(xy))]))
        return np.column_stack(from_wgs.transform(lla[:, 1], lla[:, 0]))

    return _Frame(to_local, from_local, geo, origin_from, ground_from, ground - at_origin)


def _drop_short_edges(xy: np.ndarray, shortest: float = MIN_EDGE_M) -> np.ndarray:
    """Vertices closer than `shortest` to the previous kept one are dropped: polygon
    clipping leaves such slivers, and a planner cannot use a degenerate edge."""
    keep = [0]
    for k in range(1, len(xy)):
        if np.linalg.norm(xy[k] - xy[keep[-1]]) >= shortest:
            keep.append(k)
    if len(keep) > 3 and np.linalg.norm(xy[keep[-1]] - xy[0]) < shortest:
        keep.pop()
    return xy[keep]


def _min_width(xy: np.ndarray) -> float:
    """A lower bound on the polygon's thickness: twice its largest inscribed radius
    estimate from area / perimeter."""
    poly = ShapelyPolygon(xy)
    return 2.0 * poly.area / max(poly.length, 1e-12)


def _inset(xy: np.ndarray, distance: float) -> np.ndarray:
    """Mitre offset of a CCW polygon `distance` inwards, same vertex count; halves the
    distance until the result is a valid polygon strictly inside the original."""
    outer = ShapelyPolygon(xy)
    prev_edge = xy - np.roll(xy, 1, axis=0)
    next_edge = np.roll(xy, -1, axis=0) - xy
    inward = lambda e: np.column_stack([-e[:, 1], e[:, 0]]) / np.linalg.norm(e, axis=1)[:, None]
    n1, n2 = inward(prev_edge), inward(next_edge)
    mitre = (n1 + n2) / np.clip(1.0 + np.sum(n1 * n2, axis=1), 0.1, None)[:, None]
    for _ in range(12):
        top = xy + distance * mitre
        inner = ShapelyPolygon(top)
        edges = np.linalg.norm(top - np.roll(top, -1, axis=0), axis=1)
        if inner.is_valid and outer.contains_properly(inner) and edges.min() >= MIN_EDGE_M / 2:
            return top
        distance /= 2.0
    raise LidarError("could not inset a crown outline; it is degenerate (zero width)")
