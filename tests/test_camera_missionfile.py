"""Camera actions in mission files: every capture mode written to .plan and WPL and read
back to the same items, the camera recorded in the .plan, `plan --capture/--hold/--camera`,
the pre-flight check on camera items, and the ArduPilot form of the items."""
import json
import math

import numpy as np
import pytest

from flighttest.adapter import ARDUPILOT, PX4
from flighttest.cli import main
from flighttest.mission_check import check_flyable
from flighttest.mission_items import mission_items as raw_items
from planner.mission.mission import with_capture
from planner.vehicle.camera import THERMAL_46, VISUAL_85, Capture, trigger_distance_m
from planner.mission.missionfile import (DO_DIGICAM_CONTROL, DO_GIMBAL_MANAGER_PITCHYAW, DO_MOUNT_CONTROL,
                                         DO_SET_CAM_TRIGG_DIST, IMAGE_START_CAPTURE, NAV_WAYPOINT, VIDEO_START_CAPTURE,
                                         VIDEO_STOP_CAPTURE, MissionError, mission_items, read_mission_file, read_plan,
                                         read_wpl, write_plan, write_wpl)
from test_missionfile import mission_of

POINTS = [[10, 10, 40], [30, 10, 45], [30, 30, 50]]
CAPTURES = {"video": Capture("video"), "photo": Capture("photo"), "distance": Capture("distance", 8.5),
            "none": Capture("none")}


def camera_mission(mode: str, *, hold_s: float = 3.0, camera=THERMAL_46):
    return with_capture(mission_of(POINTS), camera, CAPTURES[mode], hold_s=hold_s)


def _same(a: list[dict], b: list[dict]) -> None:
    assert [i["command"] for i in a] == [i["command"] for i in b]
    for x, y in zip(a, b):
        assert x["frame"] == y["frame"]
        assert np.allclose(x["params"], y["params"], equal_nan=True, rtol=0, atol=1e-9)


@pytest.mark.parametrize("mode", sorted(CAPTURES))
def test_every_capture_mode_round_trips_through_plan_and_wpl(tmp_path, mode):
    mission = camera_mission(mode)
    write_plan(mission, tmp_path / "m.plan")
    again = read_plan(tmp_path / "m.plan")
    assert again == mission   # camera, capture, photo flags and holds included
    _same(mission_items(again), mission_items(mission))
    write_wpl(mission, tmp_path / "m.waypoints")
    wpl = read_wpl(tmp_path / "m.waypoints")
    assert wpl.capture == mission.capture and wpl.camera is None   # WPL has no place for the camera
    _same(mission_items(wpl), mission_items(mission))


def test_items_point_the_gimbal_down_and_capture_as_each_mode_asks():
    commands = {mode: [i["command"] for i in mission_items(camera_mission(mode))] for mode in CAPTURES}
    assert DO_GIMBAL_MANAGER_PITCHYAW not in commands["none"]
    for mode in ("video", "photo", "distance"):
        items = mission_items(camera_mission(mode))
        gimbal = [i["params"][0] for i in items if i["command"] == DO_GIMBAL_MANAGER_PITCHYAW]
        assert gimbal == [-90.0, 0.0]
        first_wp = commands[mode].index(NAV_WAYPOINT)
        assert commands[mode].index(DO_GIMBAL_MANAGER_PITCHYAW) < first_wp
    video = commands["video"]
    assert video.index(VIDEO_START_CAPTURE) < video.index(NAV_WAYPOINT)
    assert video.index(VIDEO_STOP_CAPTURE) > len(video) - 1 - video[::-1].index(NAV_WAYPOINT)
    photo = mission_items(camera_mission("photo", hold_s=4.0))
    for i, item in enumerate(photo):
        if item["command"] == NAV_WAYPOINT:
            assert item["params"][0] == 4.0 and photo[i + 1]["command"] == IMAGE_START_CAPTURE
            assert photo[i + 1]["params"][2] == 1.0   # a single still
    trig = [i["params"][0] for i in mission_items(camera_mission("distance")) if i["command"] == DO_SET_CAM_TRIGG_DIST]
    assert trig == [8.5, 0.0]


def test_plan_records_the_camera_under_the_flighttest_key(tmp_path):
    write_plan(camera_mission("video", camera=VISUAL_85), tmp_path / "m.plan")
    doc = json.loads((tmp_path / "m.plan").read_text())
    assert doc["flighttest"]["camera"] == {"name": VISUAL_85.name, "fov_deg": 85.0, "width_px": 8000,
                                           "height_px": 6000}
    doc["flighttest"]["camera"]["width_px"] = -3
    (tmp_path / "bad.plan").write_text(json.dumps(doc))
    with pytest.raises(MissionError, match=r"bad.plan: flighttest.camera: width_px"):
        read_plan(tmp_path / "bad.plan")


def test_trigger_distance_is_the_footprint_less_the_front_overlap():
    assert trigger_distance_m(30.0, 46.0, 0.7) == pytest.approx(2 * 30 * math.tan(math.radians(23)) * 0.3)


def test_ardupilot_gets_mount_control_and_digicam_and_px4_the_planners_items():
    mission = camera_mission("photo")
    px4 = [i.command for i in raw_items(mission, PX4).items]
    ardu = raw_items(mission, ARDUPILOT).items
    assert DO_GIMBAL_MANAGER_PITCHYAW in px4 and IMAGE_START_CAPTURE in px4
    mounts = [i for i in ardu if i.command == DO_MOUNT_CONTROL]
    assert [m.param1 for m in mounts] == [-90.0, 0.0] and all(m.z == 2.0 for m in mounts)   # MAVLink targeting
    shots = [i for i in ardu if i.command == DO_DIGICAM_CONTROL]
    assert len(shots) == mission.n and all(s.x == 1 for s in shots)    # p5 shoot, not scaled as a latitude
    gimbal = next(i for i in raw_items(mission, PX4).items if i.command == DO_GIMBAL_MANAGER_PITCHYAW)
    assert gimbal.x == 12   # its flags in param 5, as an integer


@pytest.mark.parametrize("command, index, value, message", [
    (DO_GIMBAL_MANAGER_PITCHYAW, 0, -120.0, r"DO_GIMBAL_MANAGER_PITCHYAW\): pitch -120.0 deg is outside -90..90"),
    (DO_SET_CAM_TRIGG_DIST, 0, -5.0, r"DO_SET_CAM_TRIGG_DIST\): distance -5.0 m is neither 0"),
    (DO_SET_CAM_TRIGG_DIST, 0, 5000.0, r"distance 5000.0 m is neither 0 \(stop triggering\) nor within 0.5..1000"),
    (IMAGE_START_CAPTURE, 2, 1.5, r"IMAGE_START_CAPTURE\): total images 1.5 is not a whole number"),
    (NAV_WAYPOINT, 0, 7200.0, r"NAV_WAYPOINT\): hold 7200.0 s is more than 3600 s"),
])
def test_the_preflight_check_bounds_camera_items(tmp_path, command, index, value, message):
    mode = "distance" if command == DO_SET_CAM_TRIGG_DIST else "photo"
    write_plan(camera_mission(mode), tmp_path / "m.plan")
    check_flyable(read_mission_file(tmp_path / "m.plan"))   # as written: flyable
    doc = json.loads((tmp_path / "m.plan").read_text())
    item = next(i for i in doc["mission"]["items"] if i["command"] == command)
    item["params"][index] = value
    (tmp_path / "m.plan").write_text(json.dumps(doc))
    with pytest.raises(MissionError, match=message):
        check_flyable(read_mission_file(tmp_path / "m.plan"))


def _plan(tmp_path, *args) -> int:
    return main(["plan", "--generate", "montecarlo:3", "--alpha", "46", "--z-min", "30", "--z-max", "40",
                 "--launch=-5,-5", "--out", str(tmp_path / "m.plan"), *args])


def test_plan_defaults_video_for_viewpoints_and_distance_for_lawnmowers(tmp_path, capsys):
    assert _plan(tmp_path, "--algorithm", "vwsga+") == 0
    mission = read_plan(tmp_path / "m.plan")
    assert mission.capture == Capture("video") and mission.camera == THERMAL_46   # from --alpha 46
    assert _plan(tmp_path, "--algorithm", "lawn70", "--clearance", "1") == 0
    lawn = read_plan(tmp_path / "m.plan")
    assert lawn.capture.mode == "distance"
    z = lawn.waypoints[0].z
    assert lawn.capture.trigger_distance_m == pytest.approx(trigger_distance_m(z, 46.0, 0.7))
    assert _plan(tmp_path, "--algorithm", "vwsga+", "--capture", "photo", "--hold", "2.5", "--camera", "visual") == 0
    photo = read_plan(tmp_path / "m.plan")
    assert photo.camera == VISUAL_85 and photo.capture.mode == "photo"
    transit = set(photo.meta["clearance"]["transit_waypoints"])
    assert all(w.photo == (i not in transit) and w.hold_s == (0.0 if i in transit else 2.5)
               for i, w in enumerate(photo.waypoints))
    assert _plan(tmp_path, "--algorithm", "vwsga+", "--capture", "none", "--camera", "none") == 0
    bare = read_plan(tmp_path / "m.plan")
    assert bare.camera is None and bare.capture == Capture("none")
    assert all(i["command"] < 200 for i in mission_items(bare))


@pytest.mark.parametrize("args, message", [
    (["--algorithm", "vwsga+", "--hold", "3"], "--hold applies to --capture photo, not to --capture video"),
    (["--algorithm", "vwsga+", "--capture", "photo", "--hold", "-1"], "--hold must be within 0..3600 s"),
    (["--algorithm", "vwsga", "--capture", "distance"], "--capture distance triggers along lawnmower transects"),
])
def test_plan_refuses_bad_capture_options_with_exit_2(tmp_path, capsys, args, message):
    assert _plan(tmp_path, *args) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m.plan").exists()


def test_a_still_before_any_waypoint_is_refused(tmp_path):
    mission = camera_mission("photo")
    write_plan(mission, tmp_path / "m.plan")
    doc = json.loads((tmp_path / "m.plan").read_text())
    items = doc["mission"]["items"]
    still = next(i for i in items if i["command"] == IMAGE_START_CAPTURE)
    items.insert(1, dict(still))
    (tmp_path / "m.plan").write_text(json.dumps(doc))
    with pytest.raises(MissionError, match=r"mission.items\[1\]: a still \(command 2000\) before the first waypoint"):
        read_plan(tmp_path / "m.plan")
