"""The uploaded mission (attachment `mission.plan`, a QGroundControl .plan) as items
and as a path."""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.geozones import Zone, outline
from planner.mission.missionfile import MissionError, read_geofence

from .errors import LogError
from .flightlog import FlightLog

# MAV_FRAME values: absolute (AMSL) and relative to home.
_AMSL_FRAMES = {0, 5}
_RELATIVE_FRAMES = {3, 6}


@dataclass(frozen=True)
class PlannedItem:
    """One simple item of the attached mission. `index` is its place in the .plan's
    item list; `xyz` local ENU about the origin asked for, None for items without a
    position (speed change, RTL); `acceptance_m` a waypoint's param2 (None if unset)."""

    index: int
    command: int
    xyz: tuple[float, float, float] | None
    acceptance_m: float | None


def _position(item: dict, home_amsl_m: float) -> tuple[float, float, float] | None:
    lat, lon, alt = item["params"][4:7]
    if lat is None or lon is None or (lat == 0 and lon == 0) or alt is None:
        return None
    frame = item.get("frame", 0)
    if frame in _RELATIVE_FRAMES:
        return lat, lon, alt + home_amsl_m
    return (lat, lon, alt) if frame in _AMSL_FRAMES else None


def planned_items(log: FlightLog, origin: GeoOrigin) -> tuple[PlannedItem, ...]:
    """Every simple item of the attached mission, in order; () when the mission is
    missing; LogError when it is unreadable."""
    raw = log.attachments.get("mission.plan")
    if raw is None:
        return ()
    try:
        plan = json.loads(raw)
        home = plan["mission"].get("plannedHomePosition") or [None, None, origin.ground_amsl_m]
        entries = [(i, item) for i, item in enumerate(plan["mission"]["items"])
                   if item.get("type") == "SimpleItem"]
        lla = [_position(item, float(home[2])) for _, item in entries]
        located = [p for p in lla if p is not None]
        enu = iter(geodetic_to_enu(origin, np.array(located)) if located else ())
        items = []
        for (i, item), p in zip(entries, lla):
            xyz = None if p is None else tuple(float(v) for v in next(enu))
            acceptance = item["params"][1] if item.get("command") == 16 else None
            items.append(PlannedItem(i, int(item["command"]), xyz,
                                     None if acceptance is None else float(acceptance)))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, IndexError) as exc:
        raise LogError(f"{log.path.name}: attachment mission.plan is unreadable ({exc!r})") from None
    return tuple(items)


def planned_path(log: FlightLog, origin: GeoOrigin) -> np.ndarray:
    """(k, 3) local ENU of every positional mission item, in order; empty when the
    mission is missing; LogError when it is unreadable."""
    points = [item.xyz for item in planned_items(log, origin) if item.xyz is not None]
    return np.array(points) if points else np.zeros((0, 3))


def planned_zones(log: FlightLog, origin: GeoOrigin) -> tuple[tuple[Zone, np.ndarray], ...]:
    """The attached mission's geofence zones (its own inclusion polygon first, then the
    no-fly zones: planner.mission.geozones) with their outlines in `origin`'s local frame
    ((k, 2), closed); () without a mission or a fence, LogError when unreadable."""
    raw = log.attachments.get("mission.plan")
    if raw is None:
        return ()
    try:
        fence, zones = read_geofence(json.loads(raw).get("geoFence"), f"{log.path.name}: mission.plan")
    except (json.JSONDecodeError, AttributeError, MissionError) as exc:
        raise LogError(f"{log.path.name}: attachment mission.plan's geoFence is unreadable ({exc})") from None
    own = (Zone(True, polygon=fence, label="geoFence.polygons[0]"),) if fence else ()
    return tuple((z, outline(z, origin)) for z in (*own, *zones))


def planned_visibility(log: FlightLog) -> dict:
    """The coverage the planner promised for the attached mission, under the rule it
    planned to (planner.pipeline.rule_summary: rule, percent over all elements and over
    the coverable ones, as written): {} for a mission from elsewhere or unreadable."""
    raw = log.attachments.get("mission.plan")
    try:
        record = json.loads(raw)["flighttest"]["meta"]["visibility"] if raw is not None else {}
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
        return {}
    return record if isinstance(record, dict) and isinstance(record.get("rule"), dict) else {}


def rule_label(record: dict) -> str:
    """A visibility record's rule in a few characters: "seed" (Eq. 4.1), or "robust
    2/1 m 5°" (position and altitude tolerance, least incidence)."""
    rule = record.get("rule") or {}
    name = str(rule.get("name", ""))
    if name != "robust":
        return name
    return (f"robust {rule.get('position_tolerance_m', 0):g}/{rule.get('altitude_tolerance_m', 0):g} m "
            f"{rule.get('min_incidence_deg', 0):g}°")
