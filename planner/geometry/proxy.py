"""Geometric proxy of a search area (Sec. 3.1.1, 4.1.1).

Local metric frame: x east, y north, z up, metres, z = 0 on the (flat) ground, tied to
a geodetic origin. Non-flat areas are polyhedra: a bottom polygon and a top polygon of
the same vertex count whose xy projection lies inside the bottom polygon. A map may
also carry a terrain (planner/geometry/terrain.py): z is then a height above the terrain below.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import PlanError, ProxyError  # noqa: F401 (re-exported: where they have always been imported from)
from .terrain import Terrain


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic anchor of the local frame: WGS84 latitude / longitude of (0, 0) and the
    ground altitude above mean sea level that z = 0 stands for."""

    lat_deg: float
    lon_deg: float
    ground_amsl_m: float


@dataclass(frozen=True, eq=False)
class Polyhedron:
    """A truncated pyramidal frustum: `bottom` and `top` are (n, 3) arrays of the same
    n, counter-clockwise, vertex i of the top above vertex i of the bottom's side
    quadrilateral (i, i+1)."""

    bottom: np.ndarray
    top: np.ndarray
    name: str = ""

    @property
    def n(self) -> int:
        return len(self.bottom)

    @property
    def z_max(self) -> float:
        return float(self.top[:, 2].max())


@dataclass(frozen=True, eq=False)
class NoFlyZone:
    """A no-fly zone of a map (issue 23.1): its outline `ring` ((k, 2) local metres,
    counter-clockwise, not closed; a circle's is a 64-gon) and, for a circle, (x, y,
    radius). The planner drops viewpoints inside it and routes legs round it; the
    mission carries it as an exclusion zone (planner.mission.geozones)."""

    name: str
    ring: np.ndarray
    circle: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class ProxyMap:
    """Area-of-interest `boundary` ((m, 2), counter-clockwise), polyhedra inside it,
    flat-ground tolerance `epsilon` (m) and the geodetic `origin`. `terrain` None is the
    flat ground at origin.ground_amsl_m; a Terrain makes every z a height above it.
    `no_fly`: zones no leg may enter."""

    boundary: np.ndarray
    polyhedra: tuple[Polyhedron, ...]
    origin: GeoOrigin
    epsilon: float = 0.0
    name: str = ""
    meta: dict = field(default_factory=dict)
    terrain: Terrain | None = None
    no_fly: tuple[NoFlyZone, ...] = ()

    @property
    def z_top(self) -> float:
        """Highest vertex of any polyhedron (z_P of Eq. 3.3), 0 without polyhedra."""
        return max((p.z_max for p in self.polyhedra), default=0.0)


