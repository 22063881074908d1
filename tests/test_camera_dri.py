"""DRI from what the camera recorded, on recordings written by flighttest's Recorder: the
stills alone (CAMERA_IMAGE_CAPTURED with the camera's attitude, or CAMERA_TRIGGER at the
vehicle's), the track only while video was on, the whole track when no camera was heard,
and the camera read from the recorded mission.plan."""
import json
import math

import numpy as np
import pytest
from pymavlink.quaternion import QuaternionBase

from flighttest.recorder import Recorder
from logs.dri import camera_views, dri_table
from logs.flightlog import read_flight
from logs.targets import Target
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from planner.vehicle.camera import THERMAL_46, VISUAL_85, camera_record

ORIGIN = GeoOrigin(47.5172, -121.8062, 126.9)
ALT = 40.0
NADIR_PX = 640 / (2 * ALT * math.tan(math.radians(23)))   # a 1 m target from 40 m, thermal
# Launch at the origin, climb, then fly east from x = -60 to 60 at 40 m over a target at x = 30.
T = np.arange(0.0, 130.0, 0.5)
XYZ = np.column_stack([np.clip(T - 70.0, -60.0, 60.0), np.zeros_like(T), np.minimum(T, ALT)])
XYZ[T < 10, 0] = 0.0
TARGET = Target("T", 30.0, 0.0, 1.0, 1.0, kind="person")


def record(path, *, stills=(), video=(), plan_camera=None):
    """A flight along XYZ; `stills`: (t, source, q or None); `video`: (t, on)."""
    lla = enu_to_geodetic(ORIGIN, XYZ)
    with Recorder(path) as rec:
        rec.metadata("flight", {"algorithm": "test"})
        if plan_camera is not None:
            rec.attach("mission.plan", json.dumps({"fileType": "Plan", "flighttest": {"camera": plan_camera}}).encode())
        for t, (lat, lon, amsl), z in zip(T, lla, XYZ[:, 2]):
            rec.write("/vehicle/global_position", t, {"lat_deg": lat, "lon_deg": lon, "alt_amsl_m": amsl,
                                                      "alt_rel_m": z})
            rec.write("/vehicle/attitude", t, {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_deg": 90.0,
                                               "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0})
        for i, (t, source, q) in enumerate(stills):
            lat, lon, amsl = lla[int(np.searchsorted(T, t))]
            q = q or (None,) * 4
            rec.write("/camera/capture", t, {"source": source, "image_index": i, "lat_deg": lat, "lon_deg": lon,
                                             "alt_amsl_m": amsl, "alt_rel_m": ALT, "qw": q[0], "qx": q[1],
                                             "qy": q[2], "qz": q[3]})
        for t, on in video:
            rec.write("/camera/status", t, {"video_on": on, "image_count": 0, "recording_time_s": 0.0})
    return read_flight(path)


def nadir_q(yaw_deg: float) -> tuple[float, ...]:
    return tuple(float(v) for v in QuaternionBase([0.0, math.radians(-90.0), math.radians(yaw_deg)]).q)


def test_no_camera_heard_judges_the_whole_track(tmp_path):
    log = record(tmp_path / "f.mcap")
    (r,) = dri_table(log, [TARGET], THERMAL_46, None)
    assert "whole track" in camera_views(log, ORIGIN).source
    assert r.pixels == pytest.approx(NADIR_PX, rel=0.03) and r.seen_s > 0


def test_stills_alone_decide_and_a_still_away_from_the_target_misses_it(tmp_path):
    # x = t - 70: a still at t=100 is over the target, one at t=75 is 25 m short of it.
    over = record(tmp_path / "over.mcap", stills=[(100.0, "CAMERA_IMAGE_CAPTURED", nadir_q(90.0))])
    (r,) = dri_table(over, [TARGET], THERMAL_46, None)
    assert r.pixels == pytest.approx(NADIR_PX, rel=0.03) and r.best_t_s == 100.0 and r.seen_stills == 1
    short = record(tmp_path / "short.mcap", stills=[(75.0, "CAMERA_IMAGE_CAPTURED", nadir_q(90.0))])
    (r,) = dri_table(short, [TARGET], THERMAL_46, None)
    assert r.dri_class == "undetectable" and r.pixels == 0.0


def test_a_gimbal_looking_ahead_sees_nothing_below(tmp_path):
    ahead = tuple(float(v) for v in QuaternionBase([0.0, 0.0, math.radians(90.0)]).q)   # pitch 0: horizon
    log = record(tmp_path / "f.mcap", stills=[(100.0, "CAMERA_IMAGE_CAPTURED", ahead)])
    (r,) = dri_table(log, [TARGET], THERMAL_46, None)
    assert r.dri_class == "undetectable"


def test_triggers_without_a_geotag_use_the_vehicles_pose_and_attitude(tmp_path):
    log = record(tmp_path / "f.mcap", stills=[(75.0, "CAMERA_TRIGGER", None), (100.0, "CAMERA_TRIGGER", None)])
    views = camera_views(log, ORIGIN)
    assert views.stills and views.source == "2 stills (CAMERA_TRIGGER)"
    (r,) = dri_table(log, [TARGET], THERMAL_46, None, views=views)
    assert r.pixels == pytest.approx(NADIR_PX, rel=0.03) and r.best_t_s == 100.0


def test_video_counts_only_while_it_was_on(tmp_path):
    off_over_target = record(tmp_path / "a.mcap", video=[(20.0, True), (80.0, False)])   # x <= 10 while on
    (r,) = dri_table(off_over_target, [TARGET], THERMAL_46, None)
    assert r.dri_class == "undetectable"
    assert "while video recorded (60 s" in camera_views(off_over_target, ORIGIN).source
    on = record(tmp_path / "b.mcap", video=[(20.0, True), (120.0, False)])
    (r,) = dri_table(on, [TARGET], THERMAL_46, None)
    assert r.pixels == pytest.approx(NADIR_PX, rel=0.03) and 20.0 <= r.best_t_s <= 120.0


def test_the_camera_comes_from_the_recorded_mission_when_the_flight_record_has_none(tmp_path):
    assert record(tmp_path / "a.mcap", plan_camera=camera_record(VISUAL_85)).camera == VISUAL_85
    assert record(tmp_path / "b.mcap").camera is None
    bad = record(tmp_path / "c.mcap", plan_camera={"name": "x", "fov_deg": 400, "width_px": 10, "height_px": 10})
    assert bad.camera is None and any("flighttest.camera is unusable (fov_deg" in w for w in bad.warnings)
