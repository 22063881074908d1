"""The mission's geofence on the wire and on the track: the inclusion polygon a .plan
carries (Mission.fence) and its other zones (Mission.zones: no-fly zones, circles;
planner.mission.geozones) as MAVLink fence items for MissionRaw's geofence upload (PX4 and
ArduPilot enforce them), and the harness's own check of each reported position against
them (any autopilot: one that enforces nothing still has its breach recorded and failed)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from mavsdk.plugins.mission_raw import MissionItem
from shapely.geometry import Point

from planner.geometry.geodesy import point_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.geozones import Zone, allowed
from planner.mission.mission import Mission

# MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION, _CIRCLE_INCLUSION / _EXCLUSION
POLYGON_INCLUSION, POLYGON_EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5001, 5002, 5003, 5004
FRAME_GLOBAL = 0
MISSION_TYPE_FENCE = 1


def fence_zones(mission: Mission) -> tuple[Zone, ...]:
    """Every zone of the mission's geofence, its own inclusion polygon first."""
    own = (Zone(True, polygon=mission.fence, label="geoFence.polygons[0]"),) if mission.fence else ()
    return (*own, *mission.zones)


def fence_items(mission: Mission) -> list[MissionItem]:
    """The geofence as MAVLink's mission protocol carries it: per polygon one item per
    vertex (param1: its vertex count), per circle one item (param1: its radius);
    [] for a mission without one."""
    items: list[MissionItem] = []

    def add(command: int, param1: float, lat: float, lon: float) -> None:
        items.append(MissionItem(seq=len(items), frame=FRAME_GLOBAL, command=command, current=0, autocontinue=0,
                                 param1=float(param1), param2=0.0, param3=0.0, param4=0.0, x=int(round(lat * 1e7)),
                                 y=int(round(lon * 1e7)), z=0.0, mission_type=MISSION_TYPE_FENCE))

    for zone in fence_zones(mission):
        if zone.circle is not None:
            add(CIRCLE_INCLUSION if zone.inclusion else CIRCLE_EXCLUSION, zone.circle[2], *zone.circle[:2])
        else:
            for lat, lon in zone.polygon:
                add(POLYGON_INCLUSION if zone.inclusion else POLYGON_EXCLUSION, len(zone.polygon), lat, lon)
    return items


def describe_fence(mission: Mission) -> str:
    zones = fence_zones(mission)
    kinds = [z.kind for z in zones]
    return "geofence: " + ", ".join(f"{kinds.count(k)} {k}{'s' if kinds.count(k) > 1 else ''}"
                                    for k in dict.fromkeys(kinds))


class FenceWatch:
    """Whether the reported positions keep to the mission's geofence (inside an inclusion
    zone, outside every no-fly zone); the first airborne fix that does not is the breach."""

    def __init__(self, mission: Mission):
        self.origin = GeoOrigin(mission.launch_lat_deg, mission.launch_lon_deg, 0.0)
        self.shapes = [(zone, zone.shape(self.origin)) for zone in fence_zones(mission)]
        self.breach: Breach | None = None

    def advance(self, t_s: float, lat_deg: float, lon_deg: float, *, airborne: bool = True) -> "Breach | None":
        if self.breach is None and airborne and math.isfinite(lat_deg) and math.isfinite(lon_deg):
            x, y, _ = point_to_enu(self.origin, lat_deg, lon_deg, 0.0)
            zone = allowed(self.shapes, Point(x, y))
            if zone is not None:
                shape = dict((id(z), s) for z, s in self.shapes)[id(zone)]
                depth = shape.exterior.distance(Point(x, y)) if not zone.inclusion else shape.distance(Point(x, y))
                self.breach = Breach(t_s, lat_deg, lon_deg, float(depth), zone)
        return self.breach


@dataclass(frozen=True)
class Breach:
    t_s: float
    lat_deg: float
    lon_deg: float
    outside_m: float     # how far outside the inclusion zone (or inside the no-fly zone) the fix was
    zone: Zone | None = None

    def describe(self) -> str:
        at = f"at {self.lat_deg:.6f}, {self.lon_deg:.6f}"
        if self.zone is not None and not self.zone.inclusion:
            return f"entered {self.zone.describe()} {at} ({self.outside_m:.2f} m inside) at t={self.t_s:.1f} s"
        return f"left the geofence {at} ({self.outside_m:.2f} m outside) at t={self.t_s:.1f} s"
