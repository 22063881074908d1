"""The pre-flight check: is a mission one the harness may fly?

`flighttest fly` runs it on the .plan / .waypoints file before it starts a simulator,
connects or arms, and `fly_mission` runs it on every Mission before connecting, so no
impossible mission is ever uploaded. A refusal is a MissionError naming the file, the
item (numbered from 1 as QGroundControl and Mission Planner show it, with its command)
and the field: "m.plan: item 7 (NAV_WAYPOINT): latitude 95.0 is outside -90..90".

The rules, with the limits below:
- Commands: only those the planner writes and the harness flies: NAV_TAKEOFF 22,
  DO_CHANGE_SPEED 178, NAV_WAYPOINT 16, NAV_LOITER_TIME 19, NAV_RETURN_TO_LAUNCH 20,
  NAV_LAND 21, and the camera items: DO_GIMBAL_MANAGER_PITCHYAW 1000 and DO_MOUNT_CONTROL
  205 (pitch GIMBAL_PITCH_RANGE_DEG), DO_SET_CAM_TRIGG_DIST 206 (0: stop, else
  TRIGGER_DISTANCE_RANGE_M), IMAGE_START_CAPTURE 2000 (interval 0..MAX_HOLD_S, images
  0..MAX_IMAGES), IMAGE_STOP_CAPTURE 2001, VIDEO_START_CAPTURE 2500, VIDEO_STOP_CAPTURE
  2501 and DO_DIGICAM_CONTROL 203.
- Every parameter is a finite number, except a yaw and a gimbal's rates: NaN (null in
  a .plan) there means "the autopilot decides" or "unused", as MAVLink defines it and
  the planner writes it.
- Home: latitude -90..90, longitude -180..180, altitude HOME_AMSL_RANGE_M.
- Positions: latitude -90..90, longitude -180..180, within `max_distance_m` of home
  (MAX_DISTANCE_M by default); a takeoff or a landing at 0, 0 means "where the vehicle
  is" (Mission Planner writes them so).
- Altitudes (frame 0: AMSL; 3: above home) from the floor up to the ceiling. The
  floor is home - FLOOR_BELOW_HOME_M, or for a planner .plan over a terrain grid
  (meta.terrain.ground_amsl_range_m) that terrain's lowest ground. The ceiling is home
  + CEILING_ABOVE_HOME_M, or the mission's own ceiling where it recorded a lower one (a
  planner .plan's meta.constraints.ceiling_agl above meta.origin's ground, or above the
  terrain's highest ground);
  a takeoff must climb above home.
- Speeds (DO_CHANGE_SPEED, airspeed or ground speed: the harness takes it as the cruise
  speed): MIN_SPEED_MS..MAX_SPEED_MS.
- Holds and loiter times: 0..MAX_HOLD_S. Acceptance radii: 0..MAX_ACCEPTANCE_M, where 0
  means the autopilot's default (MAVLink; PX4 then uses NAV_ACC_RAD).
- Item count: at most what the autopilot holds (MISSION_CAPACITY).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink
from shapely.geometry import LineString, Point, Polygon
from shapely.validation import explain_validity

from planner.mission.missionfile import (DO_CHANGE_SPEED, DO_DIGICAM_CONTROL, DO_GIMBAL_MANAGER_PITCHYAW,
                                         DO_MOUNT_CONTROL, DO_SET_CAM_TRIGG_DIST, FRAME_GLOBAL,
                                         FRAME_GLOBAL_RELATIVE_ALT, IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE, NAV_LAND,
                                         NAV_LOITER_TIME, NAV_RTL, NAV_TAKEOFF, NAV_WAYPOINT, VIDEO_START_CAPTURE,
                                         VIDEO_STOP_CAPTURE, FileItem, MissionError, MissionFile, mission_file_of)
from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.geozones import Zone, allowed
from planner.mission.mission import Mission

LATITUDE_RANGE_DEG = (-90.0, 90.0)
LONGITUDE_RANGE_DEG = (-180.0, 180.0)
HOME_AMSL_RANGE_M = (-500.0, 9000.0)    # the Dead Sea shore to above Everest
MAX_DISTANCE_M = 10_000.0   # beyond a multirotor survey's radio range and battery
FLOOR_BELOW_HOME_M = 100.0  # terrain may fall away from the launch point, not by more
CEILING_ABOVE_HOME_M = 500.0  # four times the FAA's 122 m: only a typo gets past it
MIN_SPEED_MS = 0.5          # slower makes the mission's deadline (from its length) unbounded
MAX_SPEED_MS = 40.0         # faster than any multirotor flies a survey
MAX_HOLD_S = 3600.0         # longer than any multirotor stays up
MAX_ACCEPTANCE_M = 100.0    # a waypoint "reached" farther away is no survey point
EARTH_RADIUS_M = 6_371_000.0
SPEED_TYPES = {0: "airspeed", 1: "ground speed"}
GIMBAL_PITCH_RANGE_DEG = (-90.0, 90.0)    # straight down to straight up
TRIGGER_DISTANCE_RANGE_M = (0.5, 1000.0)  # closer than a still's blur; farther than any footprint
MAX_IMAGES = 10_000                       # stills one IMAGE_START_CAPTURE may ask for

# Mission items an autopilot can hold, and why.
MISSION_CAPACITY = {
    # PX4's dataman on a flight controller's SD card: NUM_MISSIONS_SUPPORTED (navigation.h).
    # PX4 SITL (POSIX) holds 65,534, but a rehearsal should refuse what the real vehicle cannot take.
    "px4": (2000, "PX4 on a flight controller holds 2,000 (NUM_MISSIONS_SUPPORTED)"),
    # ArduCopter on a board with 16 KiB of storage (Pixhawk): 718 commands with home as item 0
    # (StorageManager's copter layout); boards storing missions on SD (BRD_SD_MISSION) hold more.
    "ardupilot": (717, "ArduCopter on a Pixhawk-class board holds 718 with home as item 0"),
}

Rule = Callable[[float], "str | None"]  # what is wrong with a finite value, or None


@dataclass(frozen=True)
class FlightLimits:
    """The limits that depend on where and on what a mission is flown."""

    max_distance_m: float = MAX_DISTANCE_M
    autopilot: str = "px4"   # whose mission capacity applies: "px4" or "ardupilot"

    @property
    def capacity(self) -> tuple[int, str]:
        return MISSION_CAPACITY.get(self.autopilot, MISSION_CAPACITY["px4"])


def _show(value: float, unit: str = "") -> str:
    return f"{value!r}{unit}"


def _within(low: float, high: float, unit: str = "") -> Rule:
    return lambda v: None if low <= v <= high else f"{_show(v, unit)} is outside {low:g}..{high:g}{unit}"


def _not_negative(high: float, unit: str, note: str = "") -> Rule:
    def rule(v: float) -> str | None:
        if v < 0:
            return f"{_show(v, unit)} is negative{note}"
        return f"{_show(v, unit)} is more than {high:g}{unit}" if v > high else None
    return rule


def _speed_type(v: float) -> str | None:
    if v in SPEED_TYPES:
        return None
    return (f"{_show(v)} is not 0 (airspeed) or 1 (ground speed): the harness flies the speed as "
            "the cruise speed")


@dataclass(frozen=True)
class Param:
    name: str
    rule: Rule | None = None          # beyond being finite
    nan_is_default: bool = False      # NaN: the autopilot decides (a yaw)


@dataclass(frozen=True)
class Command:
    name: str
    params: tuple[Param, Param, Param, Param]
    positioned: bool = True   # params 5-7 are latitude, longitude, altitude
    zero_is_here: bool = False  # latitude = longitude = 0: where the vehicle is


def _unused(*numbers: int) -> tuple[Param, ...]:
    return tuple(Param(f"param {n}") for n in numbers)


YAW = Param("yaw", _within(-360.0, 360.0, " deg"), nan_is_default=True)
HOLD = _not_negative(MAX_HOLD_S, " s")
PITCH = Param("pitch", _within(*GIMBAL_PITCH_RANGE_DEG, " deg"))


def _trigger_distance(v: float) -> str | None:
    low, high = TRIGGER_DISTANCE_RANGE_M
    if v == 0.0 or low <= v <= high:
        return None
    return f"{_show(v, ' m')} is neither 0 (stop triggering) nor within {low:g}..{high:g} m"


def _count(high: int) -> Rule:
    return lambda v: None if v == int(v) and 0 <= v <= high else f"{_show(v)} is not a whole number 0..{high:,}"
COMMANDS = {
    NAV_TAKEOFF: Command("NAV_TAKEOFF", (Param("pitch"), *_unused(2, 3), YAW), zero_is_here=True),
    DO_CHANGE_SPEED: Command("DO_CHANGE_SPEED", (Param("speed type", _speed_type),
                                                 Param("speed", _within(MIN_SPEED_MS, MAX_SPEED_MS, " m/s")),
                                                 Param("throttle"), Param("relative")), positioned=False),
    NAV_WAYPOINT: Command("NAV_WAYPOINT", (
        Param("hold", HOLD),
        Param("acceptance radius", _not_negative(MAX_ACCEPTANCE_M, " m", " (0 means the autopilot's default)")),
        Param("pass radius"), YAW)),
    NAV_LOITER_TIME: Command("NAV_LOITER_TIME", (Param("loiter time", HOLD), Param("heading required"),
                                                 Param("loiter radius"), Param("exit direction"))),
    NAV_RTL: Command("NAV_RETURN_TO_LAUNCH", _unused(1, 2, 3, 4), positioned=False),
    NAV_LAND: Command("NAV_LAND", (Param("abort altitude"), Param("land mode"), *_unused(3), YAW),
                      zero_is_here=True),
    DO_GIMBAL_MANAGER_PITCHYAW: Command("DO_GIMBAL_MANAGER_PITCHYAW", (
        PITCH, YAW, Param("pitch rate", nan_is_default=True), Param("yaw rate", nan_is_default=True)),
        positioned=False),
    DO_MOUNT_CONTROL: Command("DO_MOUNT_CONTROL", (PITCH, Param("roll", _within(-180.0, 180.0, " deg")),
                                                   YAW, Param("altitude", nan_is_default=True)), positioned=False),
    DO_SET_CAM_TRIGG_DIST: Command("DO_SET_CAM_TRIGG_DIST", (
        Param("distance", _trigger_distance), Param("shutter"), Param("trigger once"), *_unused(4)),
        positioned=False),
    IMAGE_START_CAPTURE: Command("IMAGE_START_CAPTURE", (
        Param("camera id"), Param("interval", HOLD), Param("total images", _count(MAX_IMAGES)),
        Param("sequence number")), positioned=False),
    IMAGE_STOP_CAPTURE: Command("IMAGE_STOP_CAPTURE", _unused(1, 2, 3, 4), positioned=False),
    VIDEO_START_CAPTURE: Command("VIDEO_START_CAPTURE", (Param("stream id"), Param("status frequency"),
                                                         *_unused(3, 4)), positioned=False),
    VIDEO_STOP_CAPTURE: Command("VIDEO_STOP_CAPTURE", (Param("stream id"), *_unused(2, 3, 4)), positioned=False),
    DO_DIGICAM_CONTROL: Command("DO_DIGICAM_CONTROL", (Param("session"), Param("zoom position"),
                                                       Param("zoom step"), Param("focus lock")), positioned=False),
}
SUPPORTED = ", ".join(f"{c.name} {n}" for n, c in COMMANDS.items())


def command_label(number: int) -> str:
    """The item's command as messages name it: NAV_WAYPOINT, or MAV_CMD_DO_DIGICAM_CONTROL 203."""
    if number in COMMANDS:
        return COMMANDS[number].name
    known = mavlink.enums["MAV_CMD"].get(number)
    return f"{known.name} {number}" if known is not None else f"command {number}"


def _value_problem(param: Param, value: float) -> str | None:
    if math.isnan(value):
        return None if param.nan_is_default else f"{param.name} is NaN (null in a .plan): a number is required"
    if math.isinf(value):
        return f"{param.name} {_show(value)} is not a finite number"
    problem = param.rule(value) if param.rule else None
    return f"{param.name} {problem}" if problem else None


def ground_distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Great-circle distance between two (lat, lon) points in degrees (haversine)."""
    lat1, lon1, lat2, lon2 = map(math.radians, (*a, *b))
    h = math.sin((lat2 - lat1) / 2) ** 2 + math.cos(lat1) * math.cos(lat2) * math.sin((lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


@dataclass(frozen=True)
class AltitudeLimit:
    amsl_m: float
    why: str


def _meta(file: MissionFile, key: str | None = None) -> dict:
    """A planner .plan's meta, or its dict `key`; {} where the file has none."""
    meta = file.custom.get("meta") if isinstance(file.custom.get("meta"), dict) else {}
    if key is None:
        return meta
    return meta.get(key) if isinstance(meta.get(key), dict) else {}


def _terrain_range(file: MissionFile) -> tuple[float, float] | None:
    """The (lowest, highest) ground AMSL of the terrain grid a planner .plan flew over."""
    terrain = _meta(file, "terrain")
    span = terrain.get("ground_amsl_range_m")
    if terrain.get("used") is True and isinstance(span, list) and len(span) == 2 and all(map(_real, span)) \
            and span[0] <= span[1]:
        return float(span[0]), float(span[1])
    return None


def floor_of(file: MissionFile) -> AltitudeLimit:
    """home - FLOOR_BELOW_HOME_M, or the lowest ground of the mission's own terrain
    (a .plan planned over 200 m of relief goes lower than 100 m below its launch point)."""
    span = _terrain_range(file)
    if span is None:
        return AltitudeLimit(file.home[2] - FLOOR_BELOW_HOME_M, f"home - {FLOOR_BELOW_HOME_M:g} m")
    return AltitudeLimit(span[0], "the lowest ground of the mission's terrain")


def ceiling_of(file: MissionFile) -> AltitudeLimit:
    """home + CEILING_ABOVE_HOME_M, or the mission's own recorded ceiling where lower:
    above its flat ground, or above the highest ground of its terrain (the planner
    checked every point against the terrain below it)."""
    home = file.home[2]
    default = AltitudeLimit(home + CEILING_ABOVE_HOME_M, f"home + {CEILING_ABOVE_HOME_M:g} m")
    ceiling_agl = _meta(file, "constraints").get("ceiling_agl")
    span = _terrain_range(file)
    if span is not None:
        ground, above = span[1], "the highest ground of its terrain"
    else:
        origin = _meta(file).get("origin")
        ground = origin[2] if isinstance(origin, list) and len(origin) == 3 and _real(origin[2]) else home
        above = "ground"
    if not (_real(ceiling_agl) and _real(ground)) or ground + ceiling_agl >= default.amsl_m:
        return default
    return AltitudeLimit(ground + ceiling_agl, f"the mission's own ceiling, {ceiling_agl:g} m above {above}")


def _real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _home_problems(file: MissionFile) -> Iterator[str]:
    lat, lon, alt = file.home
    for name, value, rule in (("latitude", lat, _within(*LATITUDE_RANGE_DEG)),
                              ("longitude", lon, _within(*LONGITUDE_RANGE_DEG)),
                              ("altitude", alt, _within(*HOME_AMSL_RANGE_M, " m AMSL"))):
        problem = _value_problem(Param(name, rule), value)
        if problem:
            yield f"home position: {problem}"


def _position_problems(item: FileItem, command: Command, file: MissionFile, limits: FlightLimits,
                       band: tuple[AltitudeLimit, AltitudeLimit]) -> Iterator[str]:
    lat, lon, alt = item.params[4:7]
    here = command.zero_is_here and lat == 0.0 and lon == 0.0
    problems = [_value_problem(Param("latitude", _within(*LATITUDE_RANGE_DEG)), lat),
                _value_problem(Param("longitude", _within(*LONGITUDE_RANGE_DEG)), lon)]
    yield from (p for p in problems if p)
    if not any(problems) and not here:
        away = ground_distance_m(file.home[:2], (lat, lon))
        if away > limits.max_distance_m:
            yield (f"position ({lat!r}, {lon!r}) is {away:,.0f} m from home, farther than the "
                   f"{limits.max_distance_m:,.0f} m limit")
    if item.frame not in (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT):
        yield f"frame {item.frame} is not supported (0: altitude AMSL, 3: above home)"
        return
    problem = _value_problem(Param("altitude"), alt)
    if problem:
        yield problem
        return
    home = file.home[2]
    amsl = alt if item.frame == FRAME_GLOBAL else home + alt
    shown = f"{alt!r} m AMSL" if item.frame == FRAME_GLOBAL else f"{alt!r} m above home ({amsl:.1f} m AMSL)"
    floor, ceiling = band
    if amsl > ceiling.amsl_m:
        yield f"altitude {shown} is above the ceiling of {ceiling.amsl_m:.1f} m AMSL ({ceiling.why})"
    elif amsl < floor.amsl_m:
        yield f"altitude {shown} is below the floor of {floor.amsl_m:.1f} m AMSL ({floor.why})"
    elif item.command == NAV_TAKEOFF and amsl <= home:
        yield f"altitude {shown} is not above home ({home:.1f} m AMSL): the takeoff must climb"


def _item_problems(item: FileItem, file: MissionFile, limits: FlightLimits,
                   band: tuple[AltitudeLimit, AltitudeLimit]) -> Iterator[str]:
    command = COMMANDS.get(item.command)
    if command is None:
        yield f"command not supported: the harness flies {SUPPORTED}"
        return
    params = command.params if command.positioned else (*command.params, *_unused(5, 6, 7))
    for param, value in zip(params, item.params):
        problem = _value_problem(param, value)
        if problem:
            yield problem
    if command.positioned:
        yield from _position_problems(item, command, file, limits, band)


def _fence_problems(file: MissionFile) -> Iterator[str]:
    """The fence must be a simple polygon holding home and every position: an autopilot
    enforcing it would otherwise stop the flight at the first one outside."""
    if not file.fence:
        return
    if len(file.fence) < 3 or not all(_real(v) for vertex in file.fence for v in vertex):
        yield f"geofence: {len(file.fence)} vertices do not make a polygon"
        return
    origin = GeoOrigin(file.home[0], file.home[1], 0.0)
    ring = geodetic_to_enu(origin, [[lat, lon, 0.0] for lat, lon in file.fence])[:, :2]
    fence = Polygon(ring)
    if not fence.is_valid or fence.area <= 0.0:
        yield f"geofence: the polygon is not simple ({explain_validity(fence)})"
        return
    inside = fence.buffer(0.01)   # a point on the fence is inside
    places = [("home position", file.home[0], file.home[1])]
    places += [(f"item {item.number} ({command_label(item.command)})", item.params[4], item.params[5])
               for item in file.items if COMMANDS.get(item.command) is not None
               and COMMANDS[item.command].positioned and _real(item.params[4]) and _real(item.params[5])
               and not (item.params[4] == 0.0 and item.params[5] == 0.0)]
    for label, lat, lon in places:
        x, y = geodetic_to_enu(origin, [[lat, lon, 0.0]])[0, :2]
        if not inside.covers(Point(x, y)):
            yield (f"{label}: position ({float(lat):.7f}, {float(lon):.7f}) is {fence.distance(Point(x, y)):.1f} m outside "
                   "the mission's geofence")


def _zone_problems(file: MissionFile) -> Iterator[str]:
    """No position and no leg between two (home first and last, as the return flies)
    may enter a no-fly zone or leave the inclusion zones (planner.mission.geozones' rule; the
    mission's own fence polygon counts as one of them)."""
    if not file.zones:
        return
    origin = GeoOrigin(file.home[0], file.home[1], 0.0)
    zones = [*((Zone(True, polygon=file.fence, label="geoFence.polygons[0]"),) if file.fence else ()), *file.zones]
    shapes = []
    for zone in zones:
        shape = zone.shape(origin)
        if not shape.is_valid or shape.area <= 0.0:
            yield f"{zone.describe()}: the polygon is not simple ({explain_validity(shape)})"
            return
        shapes.append((zone, shape))
    places = [("home position", file.home[0], file.home[1])]
    places += [(f"item {item.number} ({command_label(item.command)})", item.params[4], item.params[5])
               for item in file.items if COMMANDS.get(item.command) is not None
               and COMMANDS[item.command].positioned and _real(item.params[4]) and _real(item.params[5])
               and not (item.params[4] == 0.0 and item.params[5] == 0.0)]
    points = [(label, Point(geodetic_to_enu(origin, [[lat, lon, 0.0]])[0, :2]), lat, lon) for label, lat, lon in places]
    for label, point, lat, lon in points:
        zone = allowed(shapes, point)
        if zone is not None:
            where = "inside" if not zone.inclusion else "outside every inclusion zone, e.g."
            yield f"{label}: position ({float(lat):.7f}, {float(lon):.7f}) is {where} {zone.describe()}"
    route = points + points[:1]   # back home at the end
    for (a, pa, *_), (b, pb, *_) in zip(route, route[1:]):
        if pa.equals(pb):
            continue
        zone = allowed(shapes, LineString([pa, pb]))
        if zone is not None:
            how = "crosses" if not zone.inclusion else "leaves the inclusion zones, e.g."
            yield f"the leg from {a} to {b} {how} {zone.describe()}"


def mission_problems(file: MissionFile, limits: FlightLimits = FlightLimits()) -> Iterator[str]:
    """Every reason not to fly `file`, in file order, each naming the item and field."""
    most, who = limits.capacity
    if len(file.items) > most:
        yield f"{file.source}: {len(file.items):,} mission items: more than the autopilot can hold ({who})"
    for problem in _home_problems(file):
        yield f"{file.source}: {problem}"
    band = (floor_of(file), ceiling_of(file))
    for item in file.items:
        for problem in _item_problems(item, file, limits, band):
            yield f"{file.source}: item {item.number} ({command_label(item.command)}): {problem}"
    for problem in _fence_problems(file):
        yield f"{file.source}: {problem}"
    for problem in _zone_problems(file):
        yield f"{file.source}: {problem}"


def check_flyable(file: MissionFile, limits: FlightLimits = FlightLimits()) -> MissionFile:
    """Return `file` if the harness may fly it; raise MissionError with the first problem."""
    problem = next(mission_problems(file, limits), None)
    if problem is not None:
        raise MissionError(problem)
    return file


def check_mission_flyable(mission: Mission, limits: FlightLimits = FlightLimits()) -> Mission:
    """The same check on a planned Mission (as the items it is uploaded as)."""
    check_flyable(mission_file_of(mission), limits)
    return mission
