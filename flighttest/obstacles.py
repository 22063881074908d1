"""Trees a vehicle can fly into: the map's polyhedra as solids, for the embedded
simulator (which crashes the vehicle) and for the harness (which fails the flight).

Both ask the same question of each stretch flown — did the segment from the last
position to this one come within the vehicle's body radius of a polyhedron? — with the
planner's exact segment-to-polyhedron distance (planner.geometry.clearance, the geometry the
planner guarantees its clearance with), in the map's frame (x east, y north, z above the
map's ground). A box test first keeps stretches far from every tree, nearly all of them,
to a few microseconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.geometry.clearance import path_clearance, solids_of
from planner.geometry.geodesy import point_to_enu
from planner.geometry.proxy import ProxyMap
from planner.geometry.terrain import ground_amsl

# The harness's body radius for an autopilot whose airframe it does not know (the
# embedded simulator's profiles carry their own; the Mavic 2's is the same).
DEFAULT_BODY_RADIUS_M = 0.3


def body_radius_m(backend: str, vehicle: str) -> float:
    """How close to a tree is a collision for a flight on `backend`: the embedded
    simulator's `vehicle` profile's body radius, or the default for an airframe the
    harness does not know."""
    if backend != "embedded":
        return DEFAULT_BODY_RADIUS_M
    from .sim.config import VEHICLES   # the simulator is only needed to fly on it
    return VEHICLES[vehicle].body_radius_m if vehicle in VEHICLES else DEFAULT_BODY_RADIUS_M


@dataclass(frozen=True)
class Collision:
    """Where a vehicle hit a polyhedron: its index and name in the map, and the position
    in the map's frame when it did."""

    index: int
    name: str
    map_xyz: tuple[float, float, float]

    def describe(self) -> str:
        x, y, z = self.map_xyz
        return f"hit polyhedron {self.name!r} at x {x:.1f} m, y {y:.1f} m, z {z:.1f} m (map frame)"


class Obstacles:
    """The polyhedra of `proxy`, queried in its local frame."""

    def __init__(self, proxy: ProxyMap):
        self.proxy = proxy
        self._box = solids_of(proxy).box
        self.names = [p.name or f"polyhedron {i}" for i, p in enumerate(proxy.polyhedra)]

    def ground_amsl(self, x: float, y: float) -> float:
        """The ground's altitude AMSL at local (x, y): the map's terrain, or its flat ground."""
        return float(np.asarray(ground_amsl(self.proxy.terrain, self.proxy.origin.ground_amsl_m,
                                            [[x, y]])).reshape(-1)[0])

    def map_point(self, x: float, y: float, amsl_m: float) -> np.ndarray:
        """A point at local (x, y) and altitude AMSL in the map's frame, whose z is the
        height above the ground under it (the terrain's, where the map has one)."""
        return np.array([x, y, amsl_m - self.ground_amsl(x, y)])

    def hit(self, a, b, radius_m: float) -> Collision | None:
        """The polyhedron the segment a -> b (map frame) comes within `radius_m` of, or
        None; the collision is placed at b."""
        if not len(self._box):
            return None
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        lo, hi = np.minimum(a, b) - radius_m, np.maximum(a, b) + radius_m
        if not ((self._box[:, :3] <= hi) & (lo <= self._box[:, 3:])).all(axis=1).any():
            return None
        report = path_clearance(np.vstack([a, b]), self.proxy, horizon=radius_m)
        if report.polyhedron is None or report.min_m > radius_m:
            return None
        index = int(report.polyhedron)
        return Collision(index, self.names[index], (float(b[0]), float(b[1]), float(b[2])))


class TrackWatch:
    """The harness's collision check of a flight's reported positions (any autopilot):
    each new fix is joined to the last by a straight stretch, which is checked — unless
    more than `MAX_FIX_GAP_S` of vehicle time lies between them (a lost link: where the
    vehicle flew meanwhile is unknown, and a chord across the gap would be invented)."""

    MAX_FIX_GAP_S = 1.0

    def __init__(self, proxy: ProxyMap, *, radius_m: float = DEFAULT_BODY_RADIUS_M):
        self.obstacles = Obstacles(proxy)
        self.radius_m = radius_m
        self.collision: Collision | None = None
        self._last: tuple[float, np.ndarray] | None = None

    def advance(self, t_s: float, lat_deg: float, lon_deg: float, amsl_m: float, *,
                airborne: bool = True) -> Collision | None:
        """Take the fix (vehicle time, lat, lon, alt AMSL); the first collision once it
        happens (then kept). Fixes on the ground only move the starting point."""
        if self.collision is not None or not all(map(math.isfinite, (t_s, lat_deg, lon_deg, amsl_m))):
            return self.collision
        x, y, _ = point_to_enu(self.obstacles.proxy.origin, lat_deg, lon_deg, amsl_m)
        here = self.obstacles.map_point(x, y, amsl_m)
        if airborne and self._last is not None and 0.0 <= t_s - self._last[0] <= self.MAX_FIX_GAP_S:
            self.collision = self.obstacles.hit(self._last[1], here, self.radius_m)
        self._last = (t_s, here)
        return self.collision
