"""What the vehicle is doing, in words a field engineer follows, and how much of the
planned flight is left: the phase comes from the vehicle's own state (armed, landed
state, flight mode, mission progress), never from the step the harness waits for, and
the distance left from the planned route beyond the vehicle's next waypoint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from planner.mission.mission import Mission

WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3
# Per waypoint, the braking and turning the straight-leg estimate leaves out (as the
# harness's mission deadline assumes).
TURN_S = 4.0
DESCENT_MS = 1.0      # a landing's average sink rate: fast high up, slow near the ground
AT_HOME_M = 5.0       # an RTL this close to home (horizontally) is descending there


def ground_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Horizontal distance between two (lat, lon) points: flat earth with WGS84's radii of
    curvature at their mean latitude (centimetres over the few kilometres of a mission)."""
    phi = math.radians((a[0] + b[0]) / 2.0)
    w = 1.0 - WGS84_E2 * math.sin(phi) ** 2
    meridian, normal = WGS84_A * (1.0 - WGS84_E2) / w ** 1.5, WGS84_A / math.sqrt(w)
    return math.hypot(math.radians(b[0] - a[0]) * meridian, math.radians(b[1] - a[1]) * normal * math.cos(phi))


def leg_m(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """3D distance between two (lat, lon, alt) points, equirectangular (legs are short)."""
    return math.hypot(ground_m(a[:2], b[:2]), b[2] - a[2])


def flight_phase(*, armed: bool, in_air: bool, landed_state: str, mode: str, flown_before: bool,
                 waypoint: int, total: int, mission_started: bool, distance_home_m: float) -> str:
    """The phase in words: "on the ground", "armed", "climbing", "surveying waypoint
    i/N", "holding", "returning", "descending", "landed". `waypoint`: waypoints passed;
    `flown_before`: the vehicle has been in the air this flight; `mode`: MAVSDK's name."""
    if not in_air:
        if flown_before:
            return "landed"
        return "armed" if armed else "on the ground"
    if landed_state == "TAKING_OFF" or (mode in ("TAKEOFF", "MISSION") and not mission_started):
        return "climbing"
    if landed_state == "LANDING" or mode == "LAND":
        return "descending"
    if mode == "RETURN_TO_LAUNCH":
        return "descending" if distance_home_m <= AT_HOME_M else "returning"
    if mode == "MISSION":
        if waypoint >= total:
            return "returning" if distance_home_m > AT_HOME_M else "descending"
        return f"surveying waypoint {waypoint + 1}/{total}"
    if mode == "HOLD":
        return "holding"
    return mode.lower().replace("_", " ")


@dataclass(frozen=True)
class Remaining:
    distance_m: float     # still to fly, along the plan from where the vehicle is
    time_s: float         # at the mission's cruise speed, with holds, turns and the descent


def remaining(mission: Mission, *, here: tuple[float, float, float], passed: int, speed_ms: float) -> Remaining:
    """What is left of `mission` for a vehicle at `here` (lat, lon, alt AMSL) that has
    passed `passed` waypoints: to the next waypoint, the legs after it, then home and
    down (RTL) or down at the last waypoint (land)."""
    if not all(map(math.isfinite, here)):
        return Remaining(math.nan, math.nan)
    points = [(w.lat_deg, w.lon_deg, w.alt_amsl_m) for w in mission.waypoints[passed:]]
    holds = sum(w.hold_s for w in mission.waypoints[passed:])
    path = [here, *points]
    last = path[-1]
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    if mission.end == "rtl":
        path.append((home[0], home[1], last[2]))
    flying = sum(leg_m(a, b) for a, b in zip(path[:-1], path[1:]))
    descent = max(0.0, path[-1][2] - mission.launch_amsl_m)
    distance = flying + descent
    time_s = flying / max(speed_ms, 0.1) + holds + TURN_S * len(points) + descent / DESCENT_MS
    return Remaining(distance, time_s)
