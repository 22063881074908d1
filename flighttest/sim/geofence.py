"""The simulated autopilot's geofence: the fence items a ground station uploaded
(mission type 1: inclusion / exclusion polygons and circles, as MAVLink's mission
protocol carries them), in the simulator's local frame, and whether a point is inside.

The vehicle is inside when it is inside at least one inclusion shape (if there is any)
and inside no exclusion shape — the rule PX4 and ArduPilot apply to polygon fences.
"""
from __future__ import annotations

import math

from shapely import contains_xy
from shapely.geometry import Point, Polygon

from .frame import LocalFrame

POLYGON_INCLUSION, POLYGON_EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5001, 5002, 5003, 5004
FENCE_COMMANDS = (POLYGON_INCLUSION, POLYGON_EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION)


class FenceError(ValueError):
    """Fence items that do not make shapes (a polygon whose vertex count is off)."""


class Fence:
    def __init__(self, items, frame: LocalFrame):
        """`items`: the uploaded fence's MissionItems in order (x, y degE7)."""
        self.inclusion: list = []
        self.exclusion: list = []
        i = 0
        while i < len(items):
            item = items[i]
            east, north, _ = frame.to_local(item.x * 1e-7, item.y * 1e-7, frame.amsl0_m)
            if item.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
                if not (math.isfinite(item.param1) and item.param1 > 0):
                    raise FenceError(f"fence item {item.seq}: circle radius {item.param1!r}")
                shape = Point(east, north).buffer(item.param1, quad_segs=32)
                (self.inclusion if item.command == CIRCLE_INCLUSION else self.exclusion).append(shape)
                i += 1
                continue
            if item.command not in (POLYGON_INCLUSION, POLYGON_EXCLUSION):
                raise FenceError(f"fence item {item.seq}: command {item.command} is not a fence item")
            count = int(item.param1) if math.isfinite(item.param1) else 0
            group = items[i:i + count]
            if count < 3 or len(group) < count or any(g.command != item.command for g in group):
                raise FenceError(f"fence item {item.seq}: a polygon of {item.param1!r} vertices")
            ring = [frame.to_local(g.x * 1e-7, g.y * 1e-7, frame.amsl0_m)[:2] for g in group]
            (self.inclusion if item.command == POLYGON_INCLUSION else self.exclusion).append(Polygon(ring))
            i += count

    def __len__(self) -> int:
        return len(self.inclusion) + len(self.exclusion)

    def contains(self, east: float, north: float) -> bool:
        if self.inclusion and not any(contains_xy(shape, east, north) for shape in self.inclusion):
            return False
        return not any(contains_xy(shape, east, north) for shape in self.exclusion)
