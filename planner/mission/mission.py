"""Mission types: what the planner hands to flighttest (and what mission files hold).

Altitudes are absolute (AMSL) in every exported file; `z` keeps the local height above
the map's ground for analysis.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..vehicle.camera import Camera, Capture
from .geozones import Zone


@dataclass(frozen=True)
class Waypoint:
    """One mission waypoint. x, y, z: local ENU metres (z above ground); lat/lon WGS84;
    alt_amsl_m absolute altitude. yaw_deg None leaves heading to the autopilot. photo:
    the camera takes a still here after the hold (a "photo" capture mission)."""

    x: float
    y: float
    z: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    yaw_deg: float | None = None
    hold_s: float = 0.0
    acceptance_m: float = 1.0
    photo: bool = False


@dataclass(frozen=True)
class Mission:
    """A flyable mission: take off at `launch` (lat, lon, ground AMSL) to
    `takeoff_alt_agl`, visit `waypoints` in order at `cruise_speed_ms`, then `end`
    ("rtl" returns to launch and lands, "land" lands at the last waypoint). `fence` is
    the inclusion geofence polygon the mission stays inside, (lat, lon) vertices, ()
    for none; `zones` the geofence's other shapes (planner.mission.geozones: no-fly zones,
    circles, further inclusions), uploaded, checked and watched with it. `camera` is the camera flown (None: not recorded) and `capture` what it
    does (planner/vehicle/camera.py Capture: video, photo, distance or none)."""

    name: str
    algorithm: str
    launch_lat_deg: float
    launch_lon_deg: float
    launch_amsl_m: float
    takeoff_alt_agl: float
    waypoints: tuple[Waypoint, ...]
    cruise_speed_ms: float = 5.0
    end: str = "rtl"
    meta: dict = field(default_factory=dict)
    fence: tuple[tuple[float, float], ...] = ()
    zones: tuple[Zone, ...] = ()
    camera: Camera | None = None
    capture: Capture = Capture()

    @property
    def n(self) -> int:
        return len(self.waypoints)


def with_capture(mission: Mission, camera: Camera | None, capture: Capture, *, hold_s: float = 0.0,
                 skip: frozenset[int] = frozenset()) -> Mission:
    """`mission` flying `camera` with `capture`; a "photo" capture marks every waypoint
    but those in `skip` (transit waypoints: no viewpoint) as a photo point holding
    `hold_s` seconds first, so the still is taken standing."""
    if capture.mode != "photo":
        return dataclasses.replace(mission, camera=camera, capture=capture)
    waypoints = tuple(w if i in skip else dataclasses.replace(w, photo=True, hold_s=hold_s)
                      for i, w in enumerate(mission.waypoints))
    return dataclasses.replace(mission, camera=camera, capture=capture, waypoints=waypoints)
