"""The mission's geofence on the wire and on the track: the inclusion polygon a .plan
carries (Mission.fence) as MAVLink fence items for MissionRaw's geofence upload (PX4 and
ArduPilot enforce it), and the harness's own check of each reported position against it
(any autopilot: one that enforces nothing still has its breach recorded and failed)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mavsdk.plugins.mission_raw import MissionItem
from shapely import contains_xy
from shapely.geometry import Point, Polygon

from planner.geodesy import geodetic_to_enu, point_to_enu
from planner.mission import Mission
from planner.proxy import GeoOrigin

NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
FRAME_GLOBAL = 0
MISSION_TYPE_FENCE = 1


def fence_items(mission: Mission) -> list[MissionItem]:
    """One NAV_FENCE_POLYGON_VERTEX_INCLUSION item per vertex of the mission's fence
    (param1: the polygon's vertex count), as MAVLink's mission protocol carries a fence;
    [] for a mission without one."""
    n = len(mission.fence)
    return [MissionItem(seq=i, frame=FRAME_GLOBAL, command=NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        current=0, autocontinue=0, param1=float(n), param2=0.0, param3=0.0, param4=0.0,
                        x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=0.0, mission_type=MISSION_TYPE_FENCE)
            for i, (lat, lon) in enumerate(mission.fence)]


class FenceWatch:
    """Whether the reported positions stay inside the mission's inclusion polygon; the
    first airborne fix outside it is kept as the breach."""

    def __init__(self, mission: Mission):
        self.origin = GeoOrigin(mission.launch_lat_deg, mission.launch_lon_deg, 0.0)
        lla = np.array([[lat, lon, 0.0] for lat, lon in mission.fence])
        self.polygon = Polygon(geodetic_to_enu(self.origin, lla)[:, :2])
        self.breach: Breach | None = None

    def advance(self, t_s: float, lat_deg: float, lon_deg: float, *, airborne: bool = True) -> "Breach | None":
        if self.breach is None and airborne and math.isfinite(lat_deg) and math.isfinite(lon_deg):
            x, y, _ = point_to_enu(self.origin, lat_deg, lon_deg, 0.0)
            if not contains_xy(self.polygon, x, y):
                self.breach = Breach(t_s, lat_deg, lon_deg, float(self.polygon.distance(Point(x, y))))
        return self.breach


@dataclass(frozen=True)
class Breach:
    t_s: float
    lat_deg: float
    lon_deg: float
    outside_m: float     # how far outside the polygon the fix was

    def describe(self) -> str:
        return (f"left the geofence at {self.lat_deg:.6f}, {self.lon_deg:.6f} "
                f"({self.outside_m:.2f} m outside) at t={self.t_s:.1f} s")
