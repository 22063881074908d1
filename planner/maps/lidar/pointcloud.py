"""Read LAS/LAZ point clouds (laspy with the lazrs backend) into an immutable value."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import laspy
import numpy as np
from pyproj import CRS

from .errors import CloudReadError, EmptyAreaError, LidarError

NOISE_CLASSES = (7, 18)  # ASPRS low / high noise: never part of a surface


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points `xyz` (n, 3): x, y in the horizontal `crs` units (None when the file has
    none: x, y are then taken as metres east / north), z in metres; ASPRS
    `classification` (n,); `xy_unit_m` metres per CRS unit; the file it came from."""

    xyz: np.ndarray
    classification: np.ndarray
    crs: CRS | None
    xy_unit_m: float = 1.0
    source: str = ""
    notes: tuple[str, ...] = ()   # what reading dropped, for the user

    @property
    def n(self) -> int:
        return len(self.xyz)


def read_cloud(path: str | Path) -> PointCloud:
    """Read a LAS/LAZ file; noise points (class 7, 18) are dropped."""
    path = Path(path)
    if not path.is_file():
        raise CloudReadError(f"{path}: no such file")
    _check_header(path)
    try:
        las = laspy.read(path)
        xyz = np.column_stack([las.x, las.y, las.z]).astype(float)
        classification = np.asarray(las.classification, dtype=np.uint8)
    except Exception as exc:  # laspy/lazrs raise many unrelated types for bad bytes
        raise CloudReadError(f"{path}: not a readable LAS/LAZ file ({exc})") from exc
    try:
        crs = las.header.parse_crs()
    except Exception as exc:
        raise CloudReadError(f"{path}: unreadable CRS in the header ({exc})") from exc
    keep = ~np.isin(classification, NOISE_CLASSES) & np.isfinite(xyz).all(axis=1)
    # The header's bounding box is written with the points; a point outside it is a
    # damaged record (one flipped byte made a point 21,000 km away), not terrain.
    low, high = np.asarray(las.header.mins, float), np.asarray(las.header.maxs, float)
    slack = np.asarray(las.header.scales, float) * 2
    outside = keep & ~((xyz >= low - slack) & (xyz <= high + slack)).all(axis=1)
    notes = ()
    if outside.any() and (high >= low).all():
        keep &= ~outside
        notes = (f"{path.name}: {int(outside.sum()):,} point(s) outside the header's bounding box dropped "
                 "(damaged records)",)
    horizontal = _horizontal(crs, path)
    xyz = xyz[keep] * [1.0, 1.0, _vertical_unit_m(crs)]
    cloud = PointCloud(xyz, classification[keep], horizontal, _unit_m(horizontal), str(path), notes)
    if cloud.n == 0:
        raise EmptyAreaError(f"{path}: no points (after dropping noise classes 7 and 18)")
    return cloud


def _check_header(path: Path) -> None:
    """Refuse a LAS/LAZ header whose counts the file cannot hold (LAS 1.0-1.4 public
    header block): a damaged one sends the reader looping over billions of records."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(375)
    if len(head) < 227 or head[:4] != b"LASF":
        raise CloudReadError(f"{path}: not a readable LAS/LAZ file (no LASF header)")
    header_size, point_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    point_format, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
    compressed = bool(point_format & 0xC0)   # LAZ sets bit 7 (and 6) of the format
    count = struct.unpack_from("<Q", head, 247)[0] if head[25] >= 4 and len(head) >= 255 else 0
    count = count or legacy_count
    problems = []
    if not header_size <= point_offset <= size:
        problems.append(f"point data offset {point_offset} outside the file ({size} bytes)")
    if n_vlrs * 54 > max(point_offset - header_size, 0):
        problems.append(f"{n_vlrs:,} variable-length records do not fit before the points")
    if compressed and count > size * 64 or not compressed and count * record_length > size - point_offset:
        problems.append(f"{count:,} points of {record_length} bytes do not fit in {size:,} bytes")
    if problems:
        raise CloudReadError(f"{path}: not a readable LAS/LAZ file (damaged header: {'; '.join(problems)})")


def crop(cloud: PointCloud, area: tuple[float, float, float, float]) -> PointCloud:
    """Points inside the axis-aligned `area` (xmin, ymin, xmax, ymax) in CRS units."""
    xmin, ymin, xmax, ymax = area
    x, y = cloud.xyz[:, 0], cloud.xyz[:, 1]
    inside = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
    if not inside.any():
        lo, hi = cloud.xyz[:, :2].min(axis=0), cloud.xyz[:, :2].max(axis=0)
        raise EmptyAreaError(
            f"{cloud.source}: no points in the area {xmin:g},{ymin:g},{xmax:g},{ymax:g}; "
            f"the cloud spans x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f}")
    return PointCloud(cloud.xyz[inside], cloud.classification[inside], cloud.crs,
                      cloud.xy_unit_m, cloud.source, cloud.notes)


def _horizontal(crs: CRS | None, path: Path) -> CRS | None:
    """The projected part of a (possibly compound) CRS; geographic ones are refused
    because every distance in the pipeline is metric."""
    if crs is None:
        return None
    if crs.is_compound:
        crs = next((c for c in crs.sub_crs_list if not c.is_vertical), crs)
    if not crs.is_projected:
        raise LidarError(f"{path}: CRS {crs.name!r} is not projected; reproject the cloud "
                         "to a metric projected CRS (e.g. UTM) first")
    return crs


def _unit_m(crs: CRS | None) -> float:
    """Metres per CRS axis unit (1 without a CRS)."""
    return 1.0 if crs is None else float(crs.axis_info[0].unit_conversion_factor)


def _vertical_unit_m(crs: CRS | None) -> float:
    """Metres per z unit: the vertical CRS's unit, else the horizontal one (LAS files in
    US survey feet keep z in feet too)."""
    if crs is not None and crs.is_compound:
        vertical = [c for c in crs.sub_crs_list if c.is_vertical]
        if vertical:
            return _unit_m(vertical[0])
        crs = crs.sub_crs_list[0]
    return _unit_m(crs)
