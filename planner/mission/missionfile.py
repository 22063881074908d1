"""Mission files: QGroundControl `.plan` JSON and MAVLink WPL 110 text, plus the
pre-flight check against a ceiling and a geofence.

Both formats hold absolute (AMSL) altitudes: items use MAV_FRAME_GLOBAL (frame 0;
AltitudeMode 2 in a .plan). A mission is: NAV_TAKEOFF (22) above the launch point,
DO_CHANGE_SPEED (178) to the cruise speed, one NAV_WAYPOINT (16) per waypoint (p1
hold s, p2 acceptance radius m, p4 yaw deg, NaN/null for "autopilot decides"), then
NAV_RETURN_TO_LAUNCH (20) or NAV_LAND (21).

Camera items (a Mission's `capture`, as QGroundControl writes them) sit between those:
unless the capture is "none", DO_GIMBAL_MANAGER_PITCHYAW (1000) points the gimbal down
(pitch -90 deg) after the speed change and forward again (0) before the end item;
"video" adds VIDEO_START_CAPTURE (2500) before the first waypoint and
VIDEO_STOP_CAPTURE (2501) after the last; "photo" adds IMAGE_START_CAPTURE (2000, one
still) after every photo waypoint (whose hold comes first); "distance" adds
DO_SET_CAM_TRIGG_DIST (206, p1 the spacing, p3 1: trigger at once) after the first
waypoint and again with spacing 0 after the last. Reading also accepts ArduPilot's
DO_MOUNT_CONTROL (205) and DO_DIGICAM_CONTROL (203, a still) in their places.

A file is read in two steps: `read_mission_file` (either format, told apart by its
content) gives a `MissionFile`, the items as the file holds them, numbered as a ground
station shows them, for a pre-flight check to judge (flighttest's `mission_check`);
`mission_from_file` turns it into a Mission. `read_plan` / `read_wpl` do both.
NAV_LOITER_TIME (19) items from other planners become waypoints holding for the loiter
time (a multirotor loiters in place).

A .plan also carries what MAVLink cannot: the Mission's name, algorithm, meta,
camera ({name, fov_deg, width_px, height_px}, key "camera") and local ENU coordinates
under the top-level key "flighttest", which QGroundControl ignores, so our files re-read to an equal Mission. Local x, y, z are in the frame of
meta["origin"] ([lat, lon, ground AMSL], set by planner/mission/missionbuild.py) when present,
else relative to the planned home position (WPL files, other planners' .plan files).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from shapely.geometry import Point, Polygon

from ..geometry.geodesy import geodetic_to_enu
from ..geometry.proxy import GeoOrigin
from ..geometry.terrain import Terrain, agl_along, height_at
from ..jsontext import JsonTextError, parse_json, read_text_bounded
from ..outfile import write_text
from ..vehicle.camera import Capture, camera_from_record, camera_record
from .geozones import Zone
from .mission import Mission, Waypoint

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 19, 20, 21, 22, 178
DO_DIGICAM_CONTROL, DO_MOUNT_CONTROL, DO_SET_CAM_TRIGG_DIST, DO_GIMBAL_MANAGER_PITCHYAW = 203, 205, 206, 1000
IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE, VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE = 2000, 2001, 2500, 2501
CAMERA_COMMANDS = (DO_DIGICAM_CONTROL, DO_MOUNT_CONTROL, DO_SET_CAM_TRIGG_DIST, DO_GIMBAL_MANAGER_PITCHYAW,
                   IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE, VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE)
NADIR_PITCH_DEG = -90.0
# QGroundControl's gimbal items: roll and pitch locked to the horizon, yaw following the vehicle.
GIMBAL_FLAGS = 4 | 8   # MAV_GIMBAL_MANAGER_FLAGS_ROLL_LOCK | _PITCH_LOCK
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
FIRMWARE_PX4, VEHICLE_MULTIROTOR = 12, 2
FIRMWARE_ARDUPILOT = 3   # QGroundControl's firmwareType for ArduPilot
CUSTOM_KEY = "flighttest"
MAX_MISSION_BYTES = 64 << 20   # QGroundControl's plan of 10,000 items is ~5 MiB
WPL_HEADER = "QGC WPL 110"
WPL_SUFFIXES = (".waypoints", ".wpl", ".txt")
_END_COMMANDS = {"rtl": NAV_RTL, "land": NAV_LAND}


class MissionError(ValueError):
    """A mission that cannot be written, read or flown; the message names the file,
    the item or the waypoint (index and altitude) at fault."""


@dataclass(frozen=True)
class FileItem:
    """One mission item as a file holds it."""

    number: int                 # 1-based among the mission items (home not counted), as QGC numbers them
    command: int
    frame: int
    params: tuple[float, ...]   # p1..p4, latitude, longitude, altitude; NaN where the file has null
    where: str                  # where the reader found it: "mission.items[3]", "line 5 (item 4)"


@dataclass(frozen=True)
class MissionFile:
    """A mission file as read, before it becomes a Mission: home and the items in file
    order. `custom` is a .plan's "flighttest" block ({} for other files)."""

    source: str
    name: str
    home: tuple[float, float, float]   # lat, lon, AMSL
    items: tuple[FileItem, ...]
    custom: dict = field(default_factory=dict)
    fence: tuple[tuple[float, float], ...] = ()   # a .plan's inclusion geofence polygon (lat, lon)
    zones: tuple[Zone, ...] = ()   # its other geofence shapes: no-fly zones, circles (planner.mission.geozones)


# ----------------------------------------------------------------------------- items

def mission_items(mission: Mission) -> list[dict]:
    """The MAVLink items of a mission, in order, each as
    {command, frame, params: [p1..p4, lat, lon, alt]} (NaN for unset params)."""
    if mission.end not in _END_COMMANDS:
        raise MissionError(f"mission end must be one of {', '.join(_END_COMMANDS)}, got {mission.end!r}")
    nan = math.nan
    mode = mission.capture.mode
    takeoff_amsl = mission.launch_amsl_m + mission.takeoff_alt_agl
    items = [
        {"command": NAV_TAKEOFF, "frame": FRAME_GLOBAL,
         "params": [0.0, 0.0, 0.0, nan, mission.launch_lat_deg, mission.launch_lon_deg, takeoff_amsl]},
        {"command": DO_CHANGE_SPEED, "frame": FRAME_MISSION,
         "params": [1.0, mission.cruise_speed_ms, -1.0, 0.0, 0.0, 0.0, 0.0]},
    ]
    if mode != "none":
        items.append(_gimbal_item(NADIR_PITCH_DEG))
    if mode == "video":
        items.append(_camera_item(VIDEO_START_CAPTURE))
    last = len(mission.waypoints) - 1
    for i, wp in enumerate(mission.waypoints):
        yaw = nan if wp.yaw_deg is None else wp.yaw_deg
        items.append({"command": NAV_WAYPOINT, "frame": FRAME_GLOBAL,
                      "params": [wp.hold_s, wp.acceptance_m, 0.0, yaw, wp.lat_deg, wp.lon_deg, wp.alt_amsl_m]})
        if mode == "photo" and wp.photo:
            items.append(_camera_item(IMAGE_START_CAPTURE, 0.0, 0.0, 1.0))   # one still
        if mode == "distance" and i == 0:
            items.append(_camera_item(DO_SET_CAM_TRIGG_DIST, mission.capture.trigger_distance_m, 0.0, 1.0))
        if mode == "distance" and i == last:
            items.append(_camera_item(DO_SET_CAM_TRIGG_DIST, 0.0))
    if mode == "video":
        items.append(_camera_item(VIDEO_STOP_CAPTURE))
    if mode != "none":
        items.append(_gimbal_item(0.0))
    if mission.end == "rtl":
        items.append({"command": NAV_RTL, "frame": FRAME_MISSION, "params": [0.0] * 7})
    else:
        last_wp = mission.waypoints[-1] if mission.waypoints else None
        lat, lon = (last_wp.lat_deg, last_wp.lon_deg) if last_wp else (mission.launch_lat_deg,
                                                                        mission.launch_lon_deg)
        items.append({"command": NAV_LAND, "frame": FRAME_GLOBAL,
                      "params": [0.0, 0.0, 0.0, nan, lat, lon, mission.launch_amsl_m]})
    return items


def _camera_item(command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0) -> dict:
    return {"command": command, "frame": FRAME_MISSION, "params": [p1, p2, p3, 0.0, 0.0, 0.0, 0.0]}


def _gimbal_item(pitch_deg: float) -> dict:
    """Gimbal pitch (deg, -90 nadir), yaw 0 ahead; NaN rates: angles only; device 0: all gimbals."""
    nan = math.nan
    return {"command": DO_GIMBAL_MANAGER_PITCHYAW, "frame": FRAME_MISSION,
            "params": [pitch_deg, 0.0, nan, nan, float(GIMBAL_FLAGS), 0.0, 0.0]}


def mission_from_file(file: MissionFile) -> Mission:
    """The Mission a mission file describes; MissionError names the item that does not fit
    a coverage mission (takeoff, change speed, waypoints, then RTL or land)."""
    home, custom, source = file.home, file.custom, file.source
    takeoff_agl, speed, end, waypoints = None, 5.0, None, []
    mode, spacing, photos = "none", 0.0, set()
    origin = _local_origin(custom.get("meta", {}), home)
    for item in file.items:
        command, frame, p, where = item.command, item.frame, item.params, item.where
        if end is not None:
            raise MissionError(f"{source}: {where}: command {command} after the mission's end item")
        if command in (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND):
            alt = _amsl(p[6], frame, home[2], f"{source}: {where}")
        if command == NAV_TAKEOFF:
            takeoff_agl = alt - home[2]
        elif command == DO_CHANGE_SPEED:
            speed = p[1]
        elif command in (NAV_WAYPOINT, NAV_LOITER_TIME):
            enu = geodetic_to_enu(origin, np.array([[p[4], p[5], alt]]))[0]
            # A loiter's param 4 is its exit direction, not a yaw; its radius is no acceptance radius.
            yaw = None if command == NAV_LOITER_TIME or math.isnan(p[3]) else p[3]
            acceptance = Waypoint.acceptance_m if command == NAV_LOITER_TIME else p[1]
            waypoints.append(Waypoint(x=float(enu[0]), y=float(enu[1]), z=alt - origin.ground_amsl_m, lat_deg=p[4],
                                      lon_deg=p[5], alt_amsl_m=alt, yaw_deg=yaw, hold_s=p[0],
                                      acceptance_m=acceptance))
        elif command in (NAV_RTL, NAV_LAND):
            end = "rtl" if command == NAV_RTL else "land"
        elif command == VIDEO_START_CAPTURE:
            mode = "video"
        elif command in (IMAGE_START_CAPTURE, DO_DIGICAM_CONTROL):
            if not waypoints:
                raise MissionError(f"{source}: {where}: a still (command {command}) before the first waypoint")
            mode = "photo" if mode == "none" else mode
            photos.add(len(waypoints) - 1)
        elif command == DO_SET_CAM_TRIGG_DIST:
            if math.isfinite(p[0]) and p[0] > 0 and mode != "distance":
                mode, spacing = "distance", p[0]
        elif command not in CAMERA_COMMANDS:   # gimbal and stop items follow from the capture
            raise MissionError(f"{source}: {where}: command {command} is not one a coverage mission uses "
                               "(takeoff 22, change speed 178, waypoint 16, loiter time 19, RTL 20, land 21, "
                               "camera and gimbal 203, 205, 206, 1000, 2000, 2001, 2500, 2501)")
    if takeoff_agl is None:
        raise MissionError(f"{source}: the mission has no takeoff item (command 22)")
    if end is None:
        raise MissionError(f"{source}: the mission has no RTL (20) or land (21) item at its end")
    local = custom.get("local_xyz")
    if isinstance(local, list) and len(local) == len(waypoints) and all(
            isinstance(v, list) and len(v) == 3 and abs(v[0] - w.x) < 0.05 and abs(v[1] - w.y) < 0.05
            and abs(v[2] - w.z) < 0.05 for v, w in zip(local, waypoints)):
        # Our own file, untouched since: restore the exact local coordinates.
        waypoints = [dataclasses.replace(w, x=v[0], y=v[1], z=v[2]) for v, w in zip(local, waypoints)]
    if photos and mode == "photo":
        waypoints = [dataclasses.replace(w, photo=i in photos) for i, w in enumerate(waypoints)]
    try:
        camera = camera_from_record(custom["camera"]) if custom.get("camera") is not None else None
    except ValueError as exc:
        raise MissionError(f"{source}: {CUSTOM_KEY}.camera: {exc}") from None
    takeoff = custom.get("takeoff_alt_agl")
    if isinstance(takeoff, (int, float)) and abs(takeoff - takeoff_agl) < 0.05:
        takeoff_agl = takeoff
    return Mission(name=custom.get("name", file.name), algorithm=custom.get("algorithm", ""),
                   launch_lat_deg=home[0], launch_lon_deg=home[1], launch_amsl_m=home[2],
                   takeoff_alt_agl=takeoff_agl, waypoints=tuple(waypoints), cruise_speed_ms=speed, end=end,
                   meta=custom.get("meta", {}), fence=file.fence, zones=file.zones, camera=camera,
                   capture=Capture(mode, spacing if mode == "distance" else 0.0))


def geofence_document(mission: Mission) -> dict:
    """A .plan's `geoFence`: polygons and circles of [lat, lon], inclusion or not."""
    polygons = [{"inclusion": True, "polygon": [[lat, lon] for lat, lon in mission.fence], "version": 1}] \
        if mission.fence else []
    polygons += [{"inclusion": z.inclusion, "polygon": [[lat, lon] for lat, lon in z.polygon], "version": 1}
                 for z in mission.zones if z.circle is None]
    circles = [{"inclusion": z.inclusion, "circle": {"center": [z.circle[0], z.circle[1]], "radius": z.circle[2]},
                "version": 1} for z in mission.zones if z.circle is not None]
    return {"circles": circles, "polygons": polygons, "version": 2}


def mission_file_of(mission: Mission) -> MissionFile:
    """A Mission as the file it would be written to (the items `mission_items` lists,
    numbered from 1), so that what checks a file checks a planned Mission too."""
    items = tuple(FileItem(number=i + 1, command=item["command"], frame=item["frame"],
                           params=tuple(item["params"]), where=f"item {i + 1}")
                  for i, item in enumerate(mission_items(mission)))
    return MissionFile(source=f"mission {mission.name!r}", name=mission.name,
                       home=(mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m),
                       items=items, custom={"meta": mission.meta}, fence=mission.fence, zones=mission.zones)


def mission_origin(mission: Mission) -> GeoOrigin:
    """The frame of `mission`'s waypoint x, y, z (see _local_origin)."""
    return _local_origin(mission.meta, (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m))


def _local_origin(meta, home: tuple[float, float, float]) -> GeoOrigin:
    """The frame of the waypoints' x, y, z: the map origin a planner recorded in
    meta["origin"] ([lat, lon, ground AMSL]), else the home position."""
    origin = meta.get("origin") if isinstance(meta, dict) else None
    if isinstance(origin, list) and len(origin) == 3 and all(_is_number(v) for v in origin):
        return GeoOrigin(*map(float, origin))
    return GeoOrigin(*home)


def _amsl(alt: float, frame: int, home_amsl: float, where: str) -> float:
    if frame == FRAME_GLOBAL:
        return alt
    if frame == FRAME_GLOBAL_RELATIVE_ALT:
        return home_amsl + alt
    raise MissionError(f"{where}: frame {frame} is not supported (0 AMSL or 3 relative to home)")


# ----------------------------------------------------------------------------- .plan

def plan_document(mission: Mission, *, firmware_type: int = FIRMWARE_PX4) -> dict:
    """The QGroundControl .plan JSON document of a mission."""
    simple = []
    for i, item in enumerate(mission_items(mission)):
        entry = {"type": "SimpleItem", "autoContinue": True, "command": item["command"], "doJumpId": i + 1,
                 "frame": item["frame"], "params": [None if math.isnan(v) else v for v in item["params"]]}
        if item["frame"] == FRAME_GLOBAL:
            entry.update({"Altitude": item["params"][6], "AltitudeMode": 2, "AMSLAltAboveTerrain": None})
        simple.append(entry)
    return {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": firmware_type, "vehicleType": VEHICLE_MULTIROTOR,
                    "cruiseSpeed": mission.cruise_speed_ms, "hoverSpeed": mission.cruise_speed_ms,
                    "plannedHomePosition": [mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m],
                    "items": simple},
        # QGroundControl's geofence: the mission's inclusion polygon, then its other zones.
        "geoFence": geofence_document(mission),
        "rallyPoints": {"points": [], "version": 2},
        CUSTOM_KEY: {"version": 1, "name": mission.name, "algorithm": mission.algorithm,
                     "takeoff_alt_agl": mission.takeoff_alt_agl,
                     "local_xyz": [[w.x, w.y, w.z] for w in mission.waypoints], "meta": mission.meta,
                     "camera": None if mission.camera is None else camera_record(mission.camera)},
    }


def write_plan(mission: Mission, path: str | Path, *, firmware_type: int = FIRMWARE_PX4) -> None:
    """Write a QGroundControl .plan file (firmware_type 12 PX4, 3 ArduPilot)."""
    try:
        text = json.dumps(plan_document(mission, firmware_type=firmware_type), indent=2, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise MissionError(f"{path}: mission cannot be written as JSON (meta?): {exc}") from None
    _write(path, text + "\n")


def read_plan(path: str | Path) -> Mission:
    """Read a QGroundControl .plan file of simple items back into a Mission."""
    return mission_from_file(read_plan_file(path))


def read_plan_file(path: str | Path) -> MissionFile:
    """A QGroundControl .plan file of simple items, as it holds them."""
    return _plan_file(_read(path), str(path))


def _plan_file(text: str, source: str) -> MissionFile:
    try:
        # NaN / Infinity are read as they are: the pre-flight check names their item and field.
        doc = parse_json(text, allow_nonfinite=True)
    except JsonTextError as exc:
        raise MissionError(f"{source}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionError(f"{source}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionError(f"{source}: mission: missing or not an object")
    if mission.get("version") != 2:
        raise MissionError(f"{source}: mission.version: expected 2, got {mission.get('version')!r}")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(_is_number(v) for v in home)):
        raise MissionError(f"{source}: mission.plannedHomePosition: expected [lat, lon, alt AMSL], got {home!r}")
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise MissionError(f"{source}: mission.items: missing or not a list")
    items = tuple(_plan_item(entry, i + 1, f"mission.items[{i}]", source) for i, entry in enumerate(raw))
    custom = doc.get(CUSTOM_KEY) if isinstance(doc.get(CUSTOM_KEY), dict) else {}
    return MissionFile(source=source, name=Path(source).stem, home=tuple(float(v) for v in home),
                       items=items, custom=custom, **dict(zip(("fence", "zones"), read_geofence(doc.get("geoFence"), source))))


def read_geofence(doc, source: str) -> tuple[tuple[tuple[float, float], ...], tuple[Zone, ...]]:
    """A .plan's geoFence: its first inclusion polygon (the mission's own fence, as the
    planner writes it) and every other polygon and circle, inclusion or exclusion
    (planner.mission.geozones), each checked and labelled by its place in the file."""
    if doc is None:
        return (), ()
    if not isinstance(doc, dict):
        raise MissionError(f"{source}: geoFence: expected an object with polygons and circles")
    polygons, circles = doc.get("polygons", []), doc.get("circles", [])
    for key, value in (("polygons", polygons), ("circles", circles)):
        if not isinstance(value, list):
            raise MissionError(f"{source}: geoFence.{key}: expected a list")
    fence, zones = (), []
    for i, entry in enumerate(polygons):
        where = f"geoFence.polygons[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("polygon"), list):
            raise MissionError(f"{source}: {where}: expected an object with a polygon of [lat, lon] vertices")
        vertices = entry["polygon"]
        if not (len(vertices) >= 3 and all(isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v)
                                           and abs(v[0]) <= 90 and abs(v[1]) <= 180 for v in vertices)):
            raise MissionError(f"{source}: {where}.polygon: expected 3 or more [lat, lon] vertices within -90..90, "
                               "-180..180")
        inclusion = _inclusion(entry, where, source)
        ring = tuple((float(v[0]), float(v[1])) for v in vertices)
        if inclusion and not fence:
            fence = ring
        else:
            zones.append(Zone(inclusion, polygon=ring, label=where))
    for i, entry in enumerate(circles):
        where = f"geoFence.circles[{i}]"
        circle = entry.get("circle") if isinstance(entry, dict) else None
        center = circle.get("center") if isinstance(circle, dict) else None
        radius = circle.get("radius") if isinstance(circle, dict) else None
        if not (isinstance(center, list) and len(center) == 2 and all(_is_number(x) for x in center)
                and abs(center[0]) <= 90 and abs(center[1]) <= 180):
            raise MissionError(f"{source}: {where}.circle.center: expected [lat, lon] within -90..90, -180..180")
        if not (_is_number(radius) and 0 < radius <= 1e6):
            raise MissionError(f"{source}: {where}.circle.radius: expected metres in (0, 1e6], got {radius!r}")
        zones.append(Zone(_inclusion(entry, where, source), circle=(float(center[0]), float(center[1]),
                                                                    float(radius)), label=where))
    return fence, tuple(zones)


def _inclusion(entry: dict, where: str, source: str) -> bool:
    value = entry.get("inclusion", True)
    if not isinstance(value, bool):
        raise MissionError(f"{source}: {where}.inclusion: expected true or false, got {value!r}")
    return value


def _plan_item(entry, number: int, where: str, source: str) -> FileItem:
    if not isinstance(entry, dict):
        raise MissionError(f"{source}: {where}: expected an object")
    if entry.get("type") != "SimpleItem":
        raise MissionError(f"{source}: {where}: item type {entry.get('type')!r} is not supported "
                           "(only SimpleItem; convert complex items such as surveys in QGroundControl first)")
    params = entry.get("params")
    # Non-finite numbers (JSON's NaN / Infinity extensions) are read as they are: the
    # pre-flight check names the item and field that holds one.
    if not (isinstance(params, list) and len(params) == 7 and all(v is None or _is_real(v) for v in params)):
        raise MissionError(f"{source}: {where}: params: expected 7 numbers or nulls, got {params!r}")
    for key in ("command", "frame"):
        if not isinstance(entry.get(key), int) or isinstance(entry.get(key), bool):
            raise MissionError(f"{source}: {where}: {key}: expected an integer, got {entry.get(key)!r}")
    return FileItem(number=number, command=entry["command"], frame=entry["frame"],
                    params=tuple(math.nan if v is None else _as_float(v) for v in params), where=where)


# ----------------------------------------------------------------------------- WPL 110

def write_wpl(mission: Mission, path: str | Path) -> None:
    """Write MAVLink WPL 110 text: line 0 is home, then the mission items."""
    home = (0, 1, FRAME_GLOBAL, NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0,
            mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m, 1)
    rows = [home] + [(i + 1, 0, item["frame"], item["command"], *item["params"], 1)
                     for i, item in enumerate(mission_items(mission))]
    text = WPL_HEADER + "\n" + "".join("\t".join(_wpl_field(v) for v in row) + "\n" for row in rows)
    _write(path, text)


def read_wpl(path: str | Path) -> Mission:
    """Read MAVLink WPL 110 text (line 0 home) into a Mission named after the file."""
    return mission_from_file(read_wpl_file(path))


def read_wpl_file(path: str | Path) -> MissionFile:
    """MAVLink WPL 110 text (line 0 home), as it holds the items."""
    return _wpl_file(_read(path), str(path))


def _wpl_file(text: str, source: str) -> MissionFile:
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines or not lines[0].startswith(WPL_HEADER):
        raise MissionError(f"{source}: line 1: expected the header '{WPL_HEADER}'")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) != 12:
            raise MissionError(f"{source}: line {number}: expected 12 tab-separated fields, got {len(fields)}")
        try:
            frame, command = int(fields[2]), int(fields[3])
            params = tuple(float(v) for v in fields[4:11])
        except ValueError as exc:
            raise MissionError(f"{source}: line {number}: {exc}") from None
        rows.append(FileItem(number=len(rows), command=command, frame=frame, params=params,
                             where=f"line {number} (item {fields[0]})"))
    if not rows:
        raise MissionError(f"{source}: no home line")
    home = rows[0].params[4:7]
    return MissionFile(source=source, name=Path(source).stem, home=home, items=tuple(rows[1:]))


def read_mission_file(path: str | Path) -> MissionFile:
    """A .plan or a WPL 110 (.waypoints) file, told apart by its content (a WPL file
    starts with its header line, a .plan is JSON), else by its extension."""
    text = _read(path)
    head = text.lstrip()
    is_wpl = head.startswith("QGC WPL") or (not head.startswith("{")
                                            and Path(path).suffix.lower() in WPL_SUFFIXES)
    return (_wpl_file if is_wpl else _plan_file)(text, str(path))


def read_mission(path: str | Path) -> Mission:
    """A Mission from a .plan or a WPL 110 file (see read_mission_file)."""
    return mission_from_file(read_mission_file(path))


def _wpl_field(value) -> str:
    if isinstance(value, float):  # numpy's float64 too, whose repr is "np.float64(...)"
        return "nan" if math.isnan(value) else repr(float(value))
    return str(value)


# ----------------------------------------------------------------------------- checks

def check_mission(mission: Mission, *, ceiling_agl: float = 122.0, geofence: np.ndarray | None = None,
                  origin: GeoOrigin | None = None, terrain: Terrain | None = None) -> Mission:
    """Return `mission` if every waypoint (and the takeoff) stays at or below
    `ceiling_agl` above the ground and inside `geofence` ((m, 2) local ENU polygon of
    `origin`'s frame); raise MissionError naming the first waypoint that does not.

    Ground is `origin.ground_amsl_m` when given, else the launch altitude; without an
    origin, the waypoints' own local x, y are checked against the fence. With a
    `terrain` (in `origin`'s frame) the ground is the terrain below each point, and
    every leg flown straight between them (the climb's end to the first waypoint, one
    waypoint to the next, and an RTL's return at the last waypoint's altitude) is
    checked too, every half terrain cell: the first leg that rises above the ceiling
    or sinks into the ground is named with the height and place."""
    if terrain is not None and origin is None:
        raise MissionError("a terrain check needs the map origin the terrain is in")
    if origin is not None and mission.waypoints:
        lla = np.array([[w.lat_deg, w.lon_deg, w.alt_amsl_m] for w in mission.waypoints])
        xy = geodetic_to_enu(origin, lla)[:, :2]
    else:
        xy = np.array([[w.x, w.y] for w in mission.waypoints]).reshape(-1, 2)
    if terrain is None:
        launch_ground = origin.ground_amsl_m if origin is not None else mission.launch_amsl_m
        ground, launch_xy = np.full(len(xy), launch_ground), None
    else:
        launch_xy = geodetic_to_enu(origin, [[mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m]])[0, :2]
        ground = height_at(terrain, xy) if len(xy) else np.zeros(0)
        launch_ground = float(height_at(terrain, [launch_xy])[0])
    tolerance = 1e-6 * max(1.0, abs(ceiling_agl))
    takeoff_agl = mission.launch_amsl_m + mission.takeoff_alt_agl - launch_ground
    if takeoff_agl > ceiling_agl + tolerance:
        raise MissionError(f"takeoff altitude {takeoff_agl:.2f} m AGL exceeds the ceiling of {ceiling_agl:g} m AGL")
    for i, wp in enumerate(mission.waypoints):
        agl = wp.alt_amsl_m - ground[i]
        if agl > ceiling_agl + tolerance:
            raise MissionError(f"waypoint {i + 1}: altitude {agl:.2f} m AGL ({wp.alt_amsl_m:.2f} m AMSL) exceeds "
                               f"the ceiling of {ceiling_agl:g} m AGL ({ground[i] + ceiling_agl:.2f} m AMSL)")
    if terrain is not None:
        _check_legs(mission, xy, launch_xy, terrain, ceiling_agl, tolerance)
    if geofence is not None:
        fence = Polygon(np.asarray(geofence, dtype=float)[:, :2]).buffer(1e-3)
        for i, (x, y) in enumerate(xy):
            if not fence.covers(Point(x, y)):
                wp = mission.waypoints[i]
                raise MissionError(f"waypoint {i + 1} at ({x:.2f}, {y:.2f}) m, altitude {wp.alt_amsl_m - ground[i]:.2f} m "
                                   "AGL, is outside the geofence")
    return mission


def _check_legs(mission: Mission, xy: np.ndarray, launch_xy: np.ndarray, terrain: Terrain, ceiling_agl: float,
                tolerance: float) -> None:
    """MissionError for the first straight leg (local x, y, altitude AMSL at both ends)
    that rises above `ceiling_agl` over the terrain below it or goes under the terrain."""
    top = np.array([*launch_xy, mission.launch_amsl_m + mission.takeoff_alt_agl])
    points = [np.array([x, y, w.alt_amsl_m]) for (x, y), w in zip(xy, mission.waypoints)]
    legs = [("the leg from the takeoff point to waypoint 1", top, points[0])] if points else []
    legs += [(f"the leg from waypoint {i} to waypoint {i + 1}", points[i - 1], points[i]) for i in range(1, len(points))]
    if mission.end == "rtl" and points:
        last = points[-1]
        legs.append((f"the RTL return from waypoint {len(points)} to above the launch point (at {last[2]:.2f} m "
                     "AMSL)", last, np.array([*launch_xy, last[2]])))
    for name, a, b in legs:
        t, where, agl = agl_along(terrain, a, b)
        along = t * np.hypot(*(b[:2] - a[:2]))
        k = int(np.argmax(agl))
        if agl[k] > ceiling_agl + tolerance:
            raise MissionError(f"{name}: {agl[k]:.2f} m AGL at ({where[k, 0]:.1f}, {where[k, 1]:.1f}) m, "
                               f"{along[k]:.1f} m along it over ground at {a[2] + t[k] * (b[2] - a[2]) - agl[k]:.2f} m "
                               f"AMSL, exceeds the ceiling of {ceiling_agl:g} m AGL")
        k = int(np.argmin(agl))
        if agl[k] < 0:
            raise MissionError(f"{name}: {-agl[k]:.2f} m below the terrain at ({where[k, 0]:.1f}, {where[k, 1]:.1f}) m, "
                               f"{along[k]:.1f} m along it")


# ----------------------------------------------------------------------------- files

def _read(path: str | Path) -> str:
    try:
        return read_text_bounded(path, max_bytes=MAX_MISSION_BYTES, what="mission file")
    except OSError as exc:
        raise MissionError(f"{path}: cannot read mission file: {exc.strerror or exc}") from None
    except JsonTextError as exc:
        raise MissionError(f"{path}: {exc}") from None


def _write(path: str | Path, text: str) -> None:
    try:
        write_text(path, text)   # claimed, and whole or not at all
    except OSError as exc:
        raise MissionError(f"{path}: cannot write mission file: {exc}") from None


def _is_real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _as_float(value: int | float) -> float:
    """float(value), an integer beyond float's range as an infinity (JSON allows 10**400)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _is_number(value) -> bool:
    return _is_real(value) and math.isfinite(_as_float(value))
