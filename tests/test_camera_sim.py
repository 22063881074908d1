"""The embedded simulator's camera on its own: gimbal pitch, stills, distance triggers and video state."""
from dataclasses import dataclass

import pytest

from flighttest.sim.camera import (DO_GIMBAL_MANAGER_PITCHYAW, DO_MOUNT_CONTROL, DO_SET_CAM_TRIGG_DIST,
                                   IMAGE_START_CAPTURE, VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE, SimCamera, Still,
                                   VideoChange)


@dataclass
class State:
    east: float = 0.0
    north: float = 0.0
    up: float = 30.0
    yaw: float = 0.5


def test_distance_triggers_one_still_per_spacing_flown_and_stop_at_zero():
    camera, s = SimCamera(), State()
    assert camera.run_item(DO_GIMBAL_MANAGER_PITCHYAW, (-90, 0, 0, 0, 12, 0, 0), 0.0, s)
    assert camera.run_item(DO_SET_CAM_TRIGG_DIST, (5.0, 0, 1, 0, 0, 0, 0), 0.0, s)   # trigger once at once
    for i in range(1, 501):   # 50 m north in 0.1 m steps
        s.north = i * 0.1
        camera.follow(i * 0.02, s)
    camera.run_item(DO_SET_CAM_TRIGG_DIST, (0.0, 0, 0, 0, 0, 0, 0), 10.0, s)
    for i in range(501, 700):
        s.north = i * 0.1
        camera.follow(i * 0.02, s)
    stills = camera.drain()
    assert all(isinstance(x, Still) for x in stills) and len(stills) == 11
    assert [round(x.position[1], 1) for x in stills] == [5.0 * k for k in range(11)]
    assert {x.pitch_deg for x in stills} == {-90.0} and stills[-1].index == 10


def test_single_stills_video_state_and_gimbal_limits():
    camera, s = SimCamera(), State()
    camera.run_item(DO_MOUNT_CONTROL, (-120.0, 0, 0, 0, 0, 0, 2), 0.0, s)
    assert camera.pitch_deg == -90.0                     # the gimbal stops at straight down
    camera.run_item(VIDEO_START_CAPTURE, (0,) * 7, 1.0, s)
    camera.run_item(IMAGE_START_CAPTURE, (0, 0, 1, 0, 0, 0, 0), 2.0, s)
    camera.run_item(VIDEO_STOP_CAPTURE, (0,) * 7, 3.0, s)
    camera.run_item(VIDEO_STOP_CAPTURE, (0,) * 7, 4.0, s)   # already off: no change to announce
    out = camera.drain()
    assert [type(x) for x in out] == [VideoChange, Still, VideoChange]
    assert (out[0].recording, out[2].recording, out[2].image_count) == (True, False, 1)
    assert out[1].time_s == 2.0 and out[1].yaw == pytest.approx(0.5)
    assert not camera.run_item(16, (0,) * 7, 5.0, s) and camera.drain() == []
