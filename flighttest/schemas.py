"""JSON schemas of the recorded channels (docs/mcap-format.md is the contract).

Foxglove's well-known schemas (`foxglove.LocationFix`, `foxglove.Log`) are used where one
fits so that a recording opens in Foxglove's Map and Log panels; the rest are ours. The
viewer channels (VIEWER_TOPICS: FrameTransform, PoseInFrame, SceneUpdate, GeoJSON) are
derived from the others for Foxglove's 3D and Map panels (flighttest/foxglove.py).
Every payload also carries `t`, the vehicle time in seconds.
"""
from __future__ import annotations

_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_INT = {"type": "integer"}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
}


def _schema(title: str, description: str, **properties) -> dict:
    props = {"t": {**_NUM, "description": "vehicle time, s since boot"}, **properties}
    return {"title": title, "description": description, "type": "object",
            "properties": props, "required": sorted(props)}


GLOBAL_POSITION = _schema(
    "flighttest.GlobalPosition", "Geodetic position (MAVLink GLOBAL_POSITION_INT)",
    lat_deg=_NUM, lon_deg=_NUM, alt_amsl_m=_NUM, alt_rel_m=_NUM)

LOCATION_FIX = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix (Foxglove well-known schema, plus t)",
    "type": "object",
    "properties": {
        "t": _NUM, "timestamp": _TIME, "frame_id": _STR, "latitude": _NUM,
        "longitude": _NUM, "altitude": _NUM,
        "position_covariance": {"type": "array", "items": _NUM, "minItems": 9, "maxItems": 9},
        "position_covariance_type": {"type": "integer", "minimum": 0, "maximum": 3},
    },
}

LOCAL_POSITION = _schema(
    "flighttest.LocalPositionNed", "Local position and velocity, NED about home",
    north_m=_NUM, east_m=_NUM, down_m=_NUM, vn_ms=_NUM, ve_ms=_NUM, vd_ms=_NUM)

ATTITUDE = _schema(
    "flighttest.Attitude", "Attitude as Euler angles and quaternion",
    roll_deg=_NUM, pitch_deg=_NUM, yaw_deg=_NUM, qw=_NUM, qx=_NUM, qy=_NUM, qz=_NUM)

BATTERY = _schema(
    "flighttest.Battery", "Battery state",
    voltage_v=_NUM, current_a=_NUM_OR_NULL, remaining_pct=_NUM_OR_NULL)
BATTERY["properties"]["consumed_wh"] = _NUM_OR_NULL  # optional: not every autopilot reports it

FLIGHT_MODE = _schema("flighttest.FlightMode", "Flight mode (MAVSDK FlightMode name)", mode=_STR)

VEHICLE_STATE = _schema(
    "flighttest.VehicleState", "Armed and landed state",
    armed=_BOOL, in_air=_BOOL,
    landed_state={"enum": ["ON_GROUND", "TAKING_OFF", "IN_AIR", "LANDING", "UNKNOWN"]})

MISSION_PROGRESS = _schema(
    "flighttest.MissionProgress", "Index (0-based over the uploaded items) of the item being flown",
    current=_INT, total=_INT)

LOG = {
    "title": "foxglove.Log",
    "description": "A log message (Foxglove well-known schema, plus t)",
    "type": "object",
    "properties": {
        "t": _NUM, "timestamp": _TIME,
        "level": {"type": "integer", "minimum": 0, "maximum": 5}, "message": _STR,
        "name": _STR, "file": _STR, "line": {"type": "integer", "minimum": 0},
    },
}

SIM_TRUTH = _schema(
    "flighttest.SimTruth", "Embedded simulator ground truth (NAMED_VALUE_FLOAT)",
    power_w=_NUM_OR_NULL, thrust_n=_NUM_OR_NULL, wind_ms=_NUM_OR_NULL)

FLIGHT_EVENT = _schema(
    "flighttest.FlightEvent", "A step of the flight story", event=_STR, detail=_STR)

CAMERA_CAPTURE = _schema(
    "flighttest.CameraCapture",
    "A still taken: CAMERA_IMAGE_CAPTURED (geotagged by the camera, q its attitude in NED, "
    "w x y z) or CAMERA_TRIGGER (the autopilot's trigger, with the vehicle's position then and "
    "no camera attitude)",
    source={"enum": ["CAMERA_IMAGE_CAPTURED", "CAMERA_TRIGGER"]}, image_index=_INT,
    lat_deg=_NUM_OR_NULL, lon_deg=_NUM_OR_NULL, alt_amsl_m=_NUM_OR_NULL, alt_rel_m=_NUM_OR_NULL,
    qw=_NUM_OR_NULL, qx=_NUM_OR_NULL, qy=_NUM_OR_NULL, qz=_NUM_OR_NULL)

CAMERA_STATUS = _schema(
    "flighttest.CameraStatus", "Camera capture state (CAMERA_CAPTURE_STATUS)",
    video_on=_BOOL, image_count=_INT, recording_time_s=_NUM)

_VECTOR3 = {"title": "foxglove.Vector3", "type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUATERNION = {"title": "foxglove.Quaternion", "type": "object",
               "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"title": "foxglove.Pose", "type": "object", "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}
_COLOR = {"title": "foxglove.Color", "type": "object", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}}
_POINTS = {"type": "array", "items": {"title": "foxglove.Point3", "type": "object",
                                      "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}}


def _foxglove(name: str, description: str, **properties) -> dict:
    return {"title": f"foxglove.{name}", "description": f"{description} (Foxglove well-known schema, plus t)",
            "type": "object", "properties": {"t": _NUM, **properties}}


FRAME_TRANSFORM = _foxglove(
    "FrameTransform", "A transform between two reference frames: map -> home, home -> base_link",
    timestamp=_TIME, parent_frame_id=_STR, child_frame_id=_STR, translation=_VECTOR3, rotation=_QUATERNION)

POSE_IN_FRAME = _foxglove("PoseInFrame", "The vehicle's pose in the home frame (ENU, FLU body)",
                          timestamp=_TIME, frame_id=_STR, pose=_POSE)

SCENE_UPDATE = _foxglove(
    "SceneUpdate", "The map's polyhedra, boundary and the planned route, in the map frame",
    deletions={"type": "array", "items": {"title": "foxglove.SceneEntityDeletion", "type": "object",
                                          "properties": {"timestamp": _TIME, "type": _INT, "id": _STR}}},
    entities={"type": "array", "items": {
        "title": "foxglove.SceneEntity", "type": "object",
        "properties": {
            "timestamp": _TIME, "frame_id": _STR, "id": _STR, "frame_locked": _BOOL,
            "metadata": {"type": "array", "items": {"title": "foxglove.KeyValuePair", "type": "object",
                                                    "properties": {"key": _STR, "value": _STR}}},
            "lines": {"type": "array", "items": {
                "title": "foxglove.LinePrimitive", "type": "object",
                "properties": {"type": _INT, "pose": _POSE, "thickness": _NUM, "scale_invariant": _BOOL,
                               "points": _POINTS, "color": _COLOR}}},
            "triangles": {"type": "array", "items": {
                "title": "foxglove.TriangleListPrimitive", "type": "object",
                "properties": {"pose": _POSE, "points": _POINTS, "color": _COLOR}}},
        }}})

GEOJSON = _foxglove("GeoJSON", "The planned route, waypoints, launch point and geofence",
                    geojson={"type": "string", "description": "a GeoJSON FeatureCollection"})

# topic -> schema; the recorder registers exactly these channels.
TOPICS: dict[str, dict] = {
    "/vehicle/global_position": GLOBAL_POSITION,
    "/vehicle/location_fix": LOCATION_FIX,
    "/vehicle/local_position": LOCAL_POSITION,
    "/vehicle/attitude": ATTITUDE,
    "/vehicle/battery": BATTERY,
    "/vehicle/flight_mode": FLIGHT_MODE,
    "/vehicle/state": VEHICLE_STATE,
    "/mission/progress": MISSION_PROGRESS,
    "/vehicle/status_text": LOG,
    "/sim/truth": SIM_TRUTH,
    "/flight/event": FLIGHT_EVENT,
    "/camera/capture": CAMERA_CAPTURE,
    "/camera/status": CAMERA_STATUS,
    "/tf": FRAME_TRANSFORM,
    "/vehicle/pose": POSE_IN_FRAME,
    "/map/scene": SCENE_UPDATE,
    "/mission/geojson": GEOJSON,
}

# Channels derived from the others for the viewers; nothing reads them back.
VIEWER_TOPICS = frozenset({"/tf", "/vehicle/pose", "/map/scene", "/mission/geojson"})

# Topics whose Foxglove schema has a {sec, nsec} `timestamp` (UTC, like the log time).
FOXGLOVE_TIMESTAMPED = frozenset(t for t, s in TOPICS.items()
                                 if s["title"].startswith("foxglove.") and "timestamp" in s["properties"])
