"""The Foxglove viewer channels (flighttest/foxglove.py): frames, attitude, scene and
GeoJSON, checked against geometry worked out by hand and Foxglove's own schemas."""
from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from flighttest.foxglove import FoxgloveView, body_rotation_enu, home_in_map, route_geojson, scene_update
from flighttest.recorder import Recorder, read_recording
from planner.constraints import Constraints
from planner.maps.generators import monte_carlo_map
from planner.pipeline import plan_mission

FOXGLOVE = Path(__file__).resolve().parents[2] / "shared" / "data" / "foxglove-schemas"   # ../shared beside the repository


def _rotate(q: dict, v) -> np.ndarray:
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    m = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return m @ np.asarray(v, float)


def _ned_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


@pytest.mark.parametrize("yaw_deg, nose_enu", [(0.0, (0, 1, 0)), (90.0, (1, 0, 0)), (180.0, (0, -1, 0)),
                                               (-90.0, (-1, 0, 0))])
def test_the_nose_points_where_the_heading_says(yaw_deg, nose_enu):
    """Heading 0 (north in NED) is +y in ENU; heading 90 (east) is +x; level flight keeps
    the body's up (FLU z) up."""
    q = body_rotation_enu(*_ned_quaternion(0.0, 0.0, math.radians(yaw_deg)))
    assert _rotate(q, (1, 0, 0)) == pytest.approx(nose_enu, abs=1e-9)
    assert _rotate(q, (0, 0, 1)) == pytest.approx((0, 0, 1), abs=1e-9)


def test_a_right_roll_lowers_the_left_side_in_enu():
    """Rolling 30 degrees right (NED roll > 0) while heading north tips the body's left
    (FLU +y, towards west) up: its ENU z grows."""
    q = body_rotation_enu(*_ned_quaternion(math.radians(30.0), 0.0, 0.0))
    left = _rotate(q, (0, 1, 0))
    assert left == pytest.approx((-math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))), abs=1e-9)


@pytest.fixture(scope="module")
def planned():
    proxy = monte_carlo_map(4)
    return proxy, plan_mission(proxy, Constraints(alpha_deg=60.0, z_min=30.0, z_max=40.0), "vwsga+",
                               launch_xy=(-25.0, -25.0)).mission


def test_scene_holds_every_polyhedron_side_and_top_and_the_route(planned):
    proxy, mission = planned
    scene = scene_update(mission, proxy)
    jsonschema.validate(scene, json.loads((FOXGLOVE / "SceneUpdate.json").read_text()))
    entities = {e["id"]: e for e in scene["entities"]}
    points = entities["trees"]["triangles"][0]["points"]
    assert len(points) == sum(6 * p.n + 3 * (p.n - 2) for p in proxy.polyhedra)
    tops = max(p["z"] for p in points)
    assert tops == pytest.approx(proxy.z_top)
    route = entities["planned_route"]["lines"][0]["points"]
    assert len(route) == mission.n + 2
    # The route starts at the launch point, in the map frame.
    assert (route[0]["x"], route[0]["y"]) == pytest.approx((-25.0, -25.0), abs=0.01)
    assert home_in_map(mission, proxy.origin)[:2] == pytest.approx((-25.0, -25.0), abs=0.01)
    first = mission.waypoints[0]
    assert (route[1]["x"], route[1]["y"], route[1]["z"]) == pytest.approx((first.x, first.y, first.z), abs=0.01)
    assert len(entities["boundary"]["lines"][0]["points"]) == len(proxy.boundary)


def test_geojson_has_the_route_waypoints_and_a_closed_fence(planned):
    _, mission = planned
    message = route_geojson(mission)
    jsonschema.validate(message, json.loads((FOXGLOVE / "GeoJSON.json").read_text()))
    features = json.loads(message["geojson"])["features"]
    kinds = [f["geometry"]["type"] for f in features]
    assert kinds.count("Point") == mission.n + 1 and kinds.count("LineString") == 1
    fence = next(f for f in features if f["geometry"]["type"] == "Polygon")["geometry"]["coordinates"][0]
    assert fence[0] == fence[-1] and len(fence) == len(mission.fence) + 1
    line = next(f for f in features if f["geometry"]["type"] == "LineString")["geometry"]["coordinates"]
    assert line[1] == [mission.waypoints[0].lon_deg, mission.waypoints[0].lat_deg, mission.waypoints[0].alt_amsl_m]


def test_the_recorder_writes_frames_in_utc_with_vehicle_time_kept(planned, tmp_path):
    proxy, mission = planned
    path = tmp_path / "f.mcap"
    with Recorder(path, view=FoxgloveView(mission, proxy)) as rec:
        for k in range(5):
            t = 10.0 + k * 0.1
            rec.write("/vehicle/attitude", t, {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_deg": 90.0,
                                               **dict(zip(("qw", "qx", "qy", "qz"),
                                                          _ned_quaternion(0.0, 0.0, math.pi / 2)))})
            rec.write("/vehicle/local_position", t, {"north_m": 1.0 * k, "east_m": 2.0, "down_m": -20.0,
                                                     "vn_ms": 0.0, "ve_ms": 0.0, "vd_ms": 0.0})
    recording = read_recording(path)
    zero = recording.utc_at_zero_ns
    tf = recording.topic("/tf")
    assert [(m["parent_frame_id"], m["child_frame_id"]) for m in tf] == [("map", "home")] + [("home", "base_link")] * 5
    assert tf[0]["t"] == pytest.approx(9.0)        # the statics come a second before the first sample
    last = tf[-1]
    assert (last["translation"]["x"], last["translation"]["y"], last["translation"]["z"]) == (2.0, 4.0, 20.0)
    assert _rotate(last["rotation"], (1, 0, 0)) == pytest.approx((1, 0, 0), abs=1e-9)   # heading east
    ns = recording.log_times_ns["/tf"][-1]
    assert ns - zero == 10_400_000_000
    assert last["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}
    pose = recording.topic("/vehicle/pose")[-1]
    assert pose["frame_id"] == "home" and pose["pose"]["position"] == last["translation"]
    assert len(recording.topic("/map/scene")) == 1 and len(recording.topic("/mission/geojson")) == 1
