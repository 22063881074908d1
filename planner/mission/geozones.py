"""Geofence zones beyond the planner's own inclusion polygon (Mission.fence): the whole of
a QGroundControl .plan's `geoFence` — inclusion and exclusion polygons and circles
(issue 23.1: no-fly zones) — as frozen values in lat/lon, and their shapes in a local
ENU frame for the checks that use them.

The rule is PX4's and ArduPilot's: a point is allowed when it lies inside at least one
inclusion shape (where there is any) and inside no exclusion shape.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from ..geometry.geodesy import point_to_enu

if TYPE_CHECKING:   # a leaf: planner.mission.mission holds zones
    from ..geometry.proxy import GeoOrigin


@dataclass(frozen=True)
class Zone:
    """One shape of a geofence: a polygon of (lat, lon) vertices, or a circle (lat, lon,
    radius in metres). `label` names it where a message must: its place in the file,
    e.g. "geoFence.polygons[1]", "geoFence.circles[0]"."""

    inclusion: bool
    polygon: tuple[tuple[float, float], ...] = ()
    circle: tuple[float, float, float] | None = None
    label: str = ""

    @property
    def kind(self) -> str:
        return f"{'inclusion' if self.inclusion else 'exclusion'} {'circle' if self.circle else 'polygon'}"

    def describe(self) -> str:
        """e.g. "no-fly zone geoFence.polygons[1] (exclusion polygon, 4 vertices)"."""
        what = "no-fly zone" if not self.inclusion else "geofence zone"
        size = f"radius {self.circle[2]:g} m" if self.circle else f"{len(self.polygon)} vertices"
        return f"{what} {self.label or '(unnamed)'} ({self.kind}, {size})"

    def shape(self, origin: GeoOrigin):
        """The zone in `origin`'s local ENU frame (x east, y north, metres), a shapely
        polygon (a circle as a 64-gon)."""
        if self.circle is not None:
            lat, lon, radius = self.circle
            x, y, _ = point_to_enu(origin, lat, lon, origin.ground_amsl_m)
            return Point(x, y).buffer(radius, quad_segs=16)
        return Polygon([point_to_enu(origin, lat, lon, origin.ground_amsl_m)[:2] for lat, lon in self.polygon])


def outline(zone: Zone, origin: "GeoOrigin") -> np.ndarray:
    """The zone's closed outline in `origin`'s local ENU frame, (k, 2) metres."""
    return np.asarray(zone.shape(origin).exterior.coords, dtype=float)[:, :2]


def outline_lat_lon(zone: Zone) -> list[tuple[float, float]]:
    """The zone's closed outline as (lat, lon) pairs (a circle as a 64-gon about its centre)."""
    if zone.circle is None:
        return [*zone.polygon, zone.polygon[0]]
    from ..geometry.geodesy import enu_to_geodetic
    from ..geometry.proxy import GeoOrigin

    centre = GeoOrigin(zone.circle[0], zone.circle[1], 0.0)
    ring = outline(zone, centre)
    lla = enu_to_geodetic(centre, np.column_stack([ring, np.zeros(len(ring))]))
    return [(float(a), float(b)) for a, b, _ in lla]


def allowed(shapes: list[tuple[Zone, object]], geometry) -> Zone | None:
    """None when `geometry` (a shapely point or line in the shapes' frame) is allowed by
    every zone, else the first zone it breaks: an exclusion it touches, or the inclusion
    shapes it is not wholly inside of (the first of them is named)."""
    for zone, shape in shapes:
        if not zone.inclusion and shape.intersects(geometry):
            return zone
    inclusions = [(zone, shape) for zone, shape in shapes if zone.inclusion]
    if inclusions and not unary_union([shape for _, shape in inclusions]).buffer(0.01).covers(geometry):
        return inclusions[0][0]   # a point on an inclusion's edge is inside
    return None
