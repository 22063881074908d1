"""Local ENU metres <-> WGS84 geodetic, around a GeoOrigin."""
from __future__ import annotations

import functools
import math

import numpy as np
import pymap3d

from .proxy import GeoOrigin


def enu_to_geodetic(origin: GeoOrigin, xyz: np.ndarray) -> np.ndarray:
    """(n, 3) local x east, y north, z up (above ground) -> (n, 3) lat, lon, alt AMSL."""
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    lat, lon, alt = pymap3d.enu2geodetic(
        xyz[:, 0], xyz[:, 1], xyz[:, 2], origin.lat_deg, origin.lon_deg, origin.ground_amsl_m
    )
    return np.column_stack([lat, lon, alt])


def geodetic_to_enu(origin: GeoOrigin, lla: np.ndarray) -> np.ndarray:
    """(n, 3) lat, lon, alt AMSL -> (n, 3) local x east, y north, z above ground."""
    lla = np.atleast_2d(np.asarray(lla, dtype=float))
    e, n, u = pymap3d.geodetic2enu(
        lla[:, 0], lla[:, 1], lla[:, 2], origin.lat_deg, origin.lon_deg, origin.ground_amsl_m
    )
    return np.column_stack([e, n, u])


WGS84_A_M = 6378137.0
WGS84_E2 = (1.0 / 298.257223563) * (2.0 - 1.0 / 298.257223563)


def _ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, ...]:
    """ECEF metres of a geodetic point, then the sine and cosine of its latitude and longitude."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat, sin_lon, cos_lon = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    radius = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)   # prime vertical
    return ((radius + alt_m) * cos_lat * cos_lon, (radius + alt_m) * cos_lat * sin_lon,
            (radius * (1.0 - WGS84_E2) + alt_m) * sin_lat, sin_lat, cos_lat, sin_lon, cos_lon)


_origin_ecef = functools.lru_cache(maxsize=64)(_ecef)


def point_to_enu(origin: GeoOrigin, lat_deg: float, lon_deg: float, amsl_m: float) -> tuple[float, float, float]:
    """One point of `geodetic_to_enu` in plain floats: the per-fix path of a flight (a
    position many times a second per vehicle), where numpy's set-up costs more than the sum."""
    x0, y0, z0, sin_lat, cos_lat, sin_lon, cos_lon = _origin_ecef(
        origin.lat_deg, origin.lon_deg, origin.ground_amsl_m)
    x, y, z = _ecef(lat_deg, lon_deg, amsl_m)[:3]
    dx, dy, dz = x - x0, y - y0, z - z0
    along = cos_lon * dx + sin_lon * dy
    return -sin_lon * dx + cos_lon * dy, -sin_lat * along + cos_lat * dz, cos_lat * along + sin_lat * dz
