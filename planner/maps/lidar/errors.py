"""Errors of the LiDAR-to-proxy pipeline: each is a ProxyError whose message names the
file or parameter at fault, so the console script prints it instead of a traceback."""
from __future__ import annotations

from ...geometry.proxy import ProxyError


class LidarError(ProxyError):
    """A point cloud, raster or parameter the pipeline cannot turn into a proxy."""


class CloudReadError(LidarError):
    """The file is missing, corrupt or not LAS/LAZ/GeoTIFF."""


class NoCrsError(LidarError):
    """The input has no coordinate reference system and no --origin was given."""


class EmptyAreaError(LidarError):
    """No points (or no raster cells) fall inside the area of interest."""


class NoGroundError(LidarError):
    """No ground can be found under the points (e.g. every point is vegetation)."""


class NoCanopyError(LidarError):
    """Nothing in the canopy height model is tall enough to be a tree."""


class CanopyCoverError(LidarError):
    """The canopy covers (nearly) the whole area, leaving no flat ground to plan over."""


class UnknownGroundError(LidarError):
    """The input's ground altitude AMSL is unknown (a height-normalised cloud or DTM, or
    a CHM without a DTM) and none was given."""
