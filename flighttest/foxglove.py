"""Foxglove's 3D and Map panels fed from a flight: the well-known messages
(foxglove.FrameTransform, PoseInFrame, SceneUpdate, GeoJSON) derived from what the
recorder writes anyway, so a recording opens in Foxglove with the vehicle flying among
the trees along its planned route (docs/mcap-format.md, "Viewer channels").

Frames: `map` is the map's local ENU frame (x east, y north, z up from the map origin's
ground, metres); `home` is the autopilot's local frame (ENU about the launch point, at the
launch ground); `base_link` is the vehicle body, FLU (x forward, y left, z up). Without a
map, `map` and `home` coincide.
"""
from __future__ import annotations

import json
import math

import numpy as np

from planner.geometry.geodesy import geodetic_to_enu, point_to_enu
from planner.geometry.proxy import GeoOrigin, ProxyMap
from planner.geometry.terrain import ground_amsl
from planner.mission.geozones import outline_lat_lon
from planner.mission.mission import Mission

MAP_FRAME, HOME_FRAME, BODY_FRAME = "map", "home", "base_link"
TREE_COLOUR = {"r": 0.18, "g": 0.55, "b": 0.24, "a": 0.85}
BOUNDARY_COLOUR = {"r": 0.95, "g": 0.75, "b": 0.10, "a": 1.0}
ROUTE_COLOUR = {"r": 0.20, "g": 0.45, "b": 0.95, "a": 1.0}
FENCE_COLOUR = {"r": 0.90, "g": 0.20, "b": 0.20, "a": 1.0}
LINE_STRIP, LINE_LOOP = 0, 1  # foxglove.LinePrimitive types

# NED -> ENU swaps x and y and flips z; FRD -> FLU flips y and z (both are their own inverse).
_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def _vector(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _pose(position=(0.0, 0.0, 0.0), orientation: dict = _IDENTITY) -> dict:
    return {"position": _vector(position), "orientation": dict(orientation)}


def _matrix(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) or 1.0
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _quaternion(m: np.ndarray) -> dict:
    """The unit quaternion of rotation matrix `m` (Shepperd's method: stable everywhere)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return {"x": x, "y": y, "z": z, "w": w}


def body_rotation_enu(qw: float, qx: float, qy: float, qz: float) -> dict:
    """The vehicle's attitude as Foxglove wants it (FLU body in the ENU `home` frame),
    from MAVLink's quaternion (FRD body in NED): R_enu_flu = R_ned->enu R_ned_frd R_frd->flu."""
    return _quaternion(_NED_TO_ENU @ _matrix(qw, qx, qy, qz) @ _FRD_TO_FLU)


def frame_transform(parent: str, child: str, translation, rotation: dict = _IDENTITY) -> dict:
    return {"parent_frame_id": parent, "child_frame_id": child, "translation": _vector(translation),
            "rotation": dict(rotation)}


def home_in_map(mission: Mission, origin: GeoOrigin | None) -> np.ndarray:
    """Where the launch point (the autopilot's home) sits in the map frame."""
    if origin is None:
        return np.zeros(3)
    lla = [[mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m]]
    return geodetic_to_enu(origin, np.array(lla))[0]


def _ground(proxy: ProxyMap, xy: np.ndarray) -> np.ndarray:
    """Map-frame z of the ground under each xy (0 on flat ground)."""
    return ground_amsl(proxy.terrain, proxy.origin.ground_amsl_m, xy) - proxy.origin.ground_amsl_m


def tree_triangles(proxy: ProxyMap) -> list[dict]:
    """Every polyhedron's sides and top as one triangle list (z in the map frame)."""
    points: list[dict] = []
    for poly in proxy.polyhedra:
        lift = _ground(proxy, poly.bottom[:, :2])
        bottom = poly.bottom + np.column_stack([np.zeros((poly.n, 2)), lift])
        top = poly.top + np.column_stack([np.zeros((poly.n, 2)), lift])
        for i in range(poly.n):
            j = (i + 1) % poly.n
            for corner in (bottom[i], bottom[j], top[j], bottom[i], top[j], top[i]):
                points.append(_vector(corner))
        for i in range(1, poly.n - 1):  # the top: a fan (its polygons are convex frustum tops)
            for corner in (top[0], top[i], top[i + 1]):
                points.append(_vector(corner))
    return points


def scene_update(mission: Mission, proxy: ProxyMap | None) -> dict:
    """The static 3D scene: the polyhedra, the boundary and the planned route, in `map`."""
    entities = []
    if proxy is not None:
        if proxy.polyhedra:
            entities.append({"frame_id": MAP_FRAME, "id": "trees", "frame_locked": True,
                             "metadata": [{"key": "polyhedra", "value": str(len(proxy.polyhedra))}],
                             "triangles": [{"pose": _pose(), "points": tree_triangles(proxy),
                                            "color": TREE_COLOUR}]})
        ring = np.asarray(proxy.boundary, dtype=float)
        ground = _ground(proxy, ring) + 0.05
        entities.append({"frame_id": MAP_FRAME, "id": "boundary", "frame_locked": True,
                         "lines": [{"type": LINE_LOOP, "pose": _pose(), "thickness": 3.0, "scale_invariant": True,
                                    "points": [_vector((x, y, z)) for (x, y), z in zip(ring, ground)],
                                    "color": BOUNDARY_COLOUR}]})
    origin = proxy.origin if proxy is not None else None
    home = home_in_map(mission, origin)
    route = [home] + [_map_point(w.lat_deg, w.lon_deg, w.alt_amsl_m, mission, origin) for w in mission.waypoints]
    if mission.end == "rtl":
        route.append(home)
    entities.append({"frame_id": MAP_FRAME, "id": "planned_route", "frame_locked": True,
                     "lines": [{"type": LINE_STRIP, "pose": _pose(), "thickness": 2.0, "scale_invariant": True,
                                "points": [_vector(p) for p in route], "color": ROUTE_COLOUR}]})
    return {"deletions": [], "entities": entities}


def _map_point(lat: float, lon: float, amsl: float, mission: Mission, origin: GeoOrigin | None) -> np.ndarray:
    if origin is None:  # the map frame is the home frame
        origin = GeoOrigin(mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    return np.array(point_to_enu(origin, lat, lon, amsl))


def route_geojson(mission: Mission) -> dict:
    """The planned route, its waypoints, the launch point and the geofence as GeoJSON
    (lon, lat, altitude AMSL), for Foxglove's Map panel."""
    launch = [mission.launch_lon_deg, mission.launch_lat_deg, mission.launch_amsl_m]
    line = [launch] + [[w.lon_deg, w.lat_deg, w.alt_amsl_m] for w in mission.waypoints]
    if mission.end == "rtl":
        line.append(launch)
    features = [
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": line},
         "properties": {"name": f"{mission.name} planned route", "algorithm": mission.algorithm,
                        "style": {"color": "#3373f2", "weight": 3}}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": launch},
         "properties": {"name": "launch"}},
    ]
    features += [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [w.lon_deg, w.lat_deg, w.alt_amsl_m]},
                  "properties": {"name": f"waypoint {i + 1}", "alt_amsl_m": w.alt_amsl_m}}
                 for i, w in enumerate(mission.waypoints)]
    if mission.fence:
        ring = [[lon, lat] for lat, lon in mission.fence]
        ring.append(ring[0])
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                         "properties": {"name": "geofence", "style": {"color": "#e63333", "fill": False}}})
    for zone in mission.zones:
        ring = [[lon, lat] for lat, lon in outline_lat_lon(zone)]
        style = {"color": "#e63333", "fill": False} if zone.inclusion else {"color": "#960040", "fill": True,
                                                                              "fillOpacity": 0.25}
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                         "properties": {"name": zone.describe(), "style": style}})
    return {"geojson": json.dumps({"type": "FeatureCollection", "features": features})}


class FoxgloveView:
    """Turns the recorder's own samples into the viewer channels: each local position
    (with the latest attitude) becomes a `home` -> `base_link` FrameTransform and a
    PoseInFrame. `statics()` are written once, before the first sample."""

    def __init__(self, mission: Mission, proxy: ProxyMap | None):
        self._mission, self._proxy = mission, proxy
        self._rotation = dict(_IDENTITY)

    def statics(self) -> list[tuple[str, dict]]:
        origin = self._proxy.origin if self._proxy is not None else None
        return [("/tf", frame_transform(MAP_FRAME, HOME_FRAME, home_in_map(self._mission, origin))),
                ("/map/scene", scene_update(self._mission, self._proxy)),
                ("/mission/geojson", route_geojson(self._mission))]

    def derive(self, topic: str, body: dict) -> list[tuple[str, dict]]:
        if topic == "/vehicle/attitude":
            q = (body.get("qw"), body.get("qx"), body.get("qy"), body.get("qz"))
            if all(isinstance(v, (int, float)) and math.isfinite(v) for v in q) and any(q):
                self._rotation = body_rotation_enu(*q)
            return []
        if topic != "/vehicle/local_position":
            return []
        ned = (body.get("north_m"), body.get("east_m"), body.get("down_m"))
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in ned):
            return []
        enu = (ned[1], ned[0], -ned[2])
        return [("/tf", frame_transform(HOME_FRAME, BODY_FRAME, enu, self._rotation)),
                ("/vehicle/pose", {"frame_id": HOME_FRAME, "pose": _pose(enu, self._rotation)})]
