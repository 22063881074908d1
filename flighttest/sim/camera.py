"""The embedded simulator's gimbal and camera: what a camera manager does with a
mission's camera items (or the same commands sent as COMMAND_LONG).

The gimbal is stabilised (roll and pitch held to the horizon, yaw following the
vehicle): DO_GIMBAL_MANAGER_PITCHYAW / DO_MOUNT_CONTROL set its pitch. A still comes
from IMAGE_START_CAPTURE (single shot) or DO_DIGICAM_CONTROL (shoot), or from
DO_SET_CAM_TRIGG_DIST: once each time the ground distance flown since the last still
passes the spacing (and at once when its "trigger once" parameter is set).
VIDEO_START_CAPTURE / VIDEO_STOP_CAPTURE switch recording on and off.

The personas hand it their mission items (`run_item`), the link calls `follow` after
every physics step and sends what `drain` returns: each still as CAMERA_TRIGGER and
CAMERA_IMAGE_CAPTURED, each change of the video state as CAMERA_CAPTURE_STATUS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

DO_DIGICAM_CONTROL, DO_MOUNT_CONTROL = mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_DO_MOUNT_CONTROL
DO_SET_CAM_TRIGG_DIST, DO_GIMBAL_MANAGER_PITCHYAW = (mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
                                                     mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)
IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE = mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE
VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE = mavlink.MAV_CMD_VIDEO_START_CAPTURE, mavlink.MAV_CMD_VIDEO_STOP_CAPTURE
CAMERA_COMMANDS = frozenset((DO_DIGICAM_CONTROL, DO_MOUNT_CONTROL, DO_SET_CAM_TRIGG_DIST,
                             DO_GIMBAL_MANAGER_PITCHYAW, IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE,
                             VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE))
GIMBAL_PITCH_LIMITS_DEG = (-90.0, 30.0)   # a survey gimbal: straight down to a little above the horizon


@dataclass(frozen=True)
class Still:
    """One image taken: its index (from 0), vehicle time, true position (local ENU, m)
    and the camera's attitude: compass yaw (rad) and gimbal pitch (deg, -90 nadir)."""

    index: int
    time_s: float
    position: tuple[float, float, float]
    yaw: float
    pitch_deg: float


@dataclass(frozen=True)
class VideoChange:
    time_s: float
    recording: bool
    image_count: int


class SimCamera:
    """Gimbal pitch, video state, distance trigger and the stills taken. Mutable."""

    def __init__(self):
        self.pitch_deg = 0.0
        self.recording = False
        self.trigger_distance_m = 0.0
        self.image_count = 0
        self._flown_m = 0.0                  # ground distance since the last distance still
        self._last_xy: tuple[float, float] | None = None
        self._outbox: list[Still | VideoChange] = []

    def run_item(self, command: int, params: tuple[float, ...], time_s: float, state) -> bool:
        """Act on a camera command (p1..p7); False when it is none of the camera's."""
        if command not in CAMERA_COMMANDS:
            return False
        p = [v if math.isfinite(v) else 0.0 for v in params]
        if command in (DO_GIMBAL_MANAGER_PITCHYAW, DO_MOUNT_CONTROL):
            low, high = GIMBAL_PITCH_LIMITS_DEG
            self.pitch_deg = min(high, max(low, p[0]))
        elif command == IMAGE_START_CAPTURE or (command == DO_DIGICAM_CONTROL and p[4] >= 0.5):
            self._still(time_s, state)
        elif command == DO_SET_CAM_TRIGG_DIST:
            self.trigger_distance_m = max(0.0, p[0])
            self._flown_m, self._last_xy = 0.0, (state.east, state.north)
            if self.trigger_distance_m > 0 and p[2] >= 0.5:
                self._still(time_s, state)
        elif command in (VIDEO_START_CAPTURE, VIDEO_STOP_CAPTURE):
            recording = command == VIDEO_START_CAPTURE
            if recording != self.recording:
                self.recording = recording
                self._outbox.append(VideoChange(time_s, recording, self.image_count))
        return True

    def run_mission_item(self, item, time_s: float, state) -> bool:
        """`run_item` on an uploaded MissionItem (x, y: params 5, 6 as integers, FRAME_MISSION)."""
        return self.run_item(item.command, (item.param1, item.param2, item.param3, item.param4,
                                            float(item.x), float(item.y), item.z), time_s, state)

    def follow(self, time_s: float, state) -> None:
        """After a physics step: a still each time the distance flown passes the spacing."""
        if self.trigger_distance_m <= 0:
            return
        xy = (state.east, state.north)
        if self._last_xy is not None:
            self._flown_m += math.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1])
        self._last_xy = xy
        if self._flown_m >= self.trigger_distance_m:
            # One still per step at most: a step flies far less than any sane spacing.
            self._flown_m %= self.trigger_distance_m
            self._still(time_s, state)

    def drain(self) -> list[Still | VideoChange]:
        out, self._outbox = self._outbox, []
        return out

    def _still(self, time_s: float, state) -> None:
        self._outbox.append(Still(self.image_count, time_s, (state.east, state.north, state.up), state.yaw,
                                  self.pitch_deg))
        self.image_count += 1
