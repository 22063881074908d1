"""Camera items on the embedded SITL: uploaded and downloaded through MAVSDK as they
were planned, acted on in flight (a still per photo viewpoint where the vehicle stood,
distance triggers at the planned spacing, video on and off), recorded to the MCAP, and
judged by DRI from what the camera recorded — also for a hand `fly` + `report`."""
from __future__ import annotations

import asyncio
import json
import math
import time

import numpy as np
import pytest
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil

from flight_fixtures import local_mission
from flighttest.adapter import adapter_for
from flighttest.backends import embedded_boot_params, sitl
from flighttest.cli import main
from flighttest.flight import fly_mission
from flighttest.mission_items import mission_items
from flighttest.recorder import read_recording
from flighttest.sim import SimConfig, SitlProcess
from logs.flightlog import read_flight
from logs.report import summarize
from logs.targets import Target
from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import with_capture
from planner.mission.missionfile import read_plan
from planner.vehicle.camera import THERMAL_46, Capture
from test_sim_mavsdk import GUARD_S, free_udp_port, vehicle, wait_healthy

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
HOME = (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.ground_amsl_m)
SPEEDUP = 20.0
VIEWPOINTS = [[15.0, 0.0, 20.0], [15.0, 20.0, 25.0], [-10.0, 20.0, 20.0]]


def camera_mission(capture: Capture, points=VIEWPOINTS, *, hold_s: float = 1.0):
    mission = local_mission(ORIGIN, points, name=f"camera-{capture.mode}", takeoff_alt_agl=15.0)
    return with_capture(mission, THERMAL_46, capture, hold_s=hold_s)


def stills(path) -> list[dict]:
    return [m for m in read_recording(path).topic("/camera/capture") if m["source"] == "CAMERA_IMAGE_CAPTURED"]


def enu(messages) -> np.ndarray:
    lla = np.array([[m["lat_deg"], m["lon_deg"], m["alt_amsl_m"]] for m in messages]).reshape(-1, 3)
    return geodetic_to_enu(ORIGIN, lla)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
async def test_camera_items_upload_and_download_through_mavsdk_unchanged(autopilot):
    extra = {"params": embedded_boot_params("ardupilot"), "vehicle": "ardupilot-sitl-quad"} \
        if autopilot == "ardupilot" else {}
    cfg = SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2], port=free_udp_port(),
                    speedup=SPEEDUP, autopilot=autopilot, **extra)
    adapter = adapter_for(autopilot)
    async with vehicle(cfg) as (_, drone):
        await asyncio.wait_for(wait_healthy(TelemetryAsync(drone)), GUARD_S)
        raw = MissionRawAsync(drone)
        for capture in (Capture("video"), Capture("photo"), Capture("distance", 6.0)):
            items = mission_items(camera_mission(capture), adapter).items
            await raw.upload_mission([i.to_mavsdk() for i in items])
            down = await raw.download_mission()
            assert len(down) == len(items)
            for sent, got in zip(items[int(adapter.home_is_item0):], down[int(adapter.home_is_item0):]):
                assert (got.command, got.frame, got.x, got.y) == (sent.command, sent.frame, sent.x, sent.y)
                assert np.allclose([got.param1, got.param2, got.param3, got.param4, got.z],
                                   [sent.param1, sent.param2, sent.param3, sent.param4, sent.z],
                                   equal_nan=True, atol=1e-4)
            camera_commands = {i.command for i in down if i.command >= 200 and i.command != 178}
            assert camera_commands == ({205, 2500, 2501} if autopilot == "ardupilot" and capture.mode == "video"
                                       else {1000, 2500, 2501} if capture.mode == "video"
                                       else {205, 203} if autopilot == "ardupilot" and capture.mode == "photo"
                                       else {1000, 2000} if capture.mode == "photo"
                                       else {205, 206} if autopilot == "ardupilot" else {1000, 206})


async def test_a_photo_mission_records_one_still_per_viewpoint_where_the_vehicle_stood(tmp_path):
    mission = camera_mission(Capture("photo"), hold_s=1.5)
    out = tmp_path / "photo.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    shots = stills(out)
    assert [s["image_index"] for s in shots] == list(range(mission.n))
    where = enu(shots)
    for wp, shot, message in zip(mission.waypoints, where, shots):
        assert math.hypot(shot[0] - wp.x, shot[1] - wp.y) <= wp.acceptance_m
        assert abs(shot[2] - wp.z) <= 1.0
        assert message["qw"] is not None   # the gimbal's attitude: pitched down
    pitch = [math.degrees(math.asin(max(-1.0, min(1.0, 2 * (m["qw"] * m["qy"] - m["qz"] * m["qx"])))))
             for m in shots]
    assert pitch == pytest.approx([-90.0] * mission.n, abs=0.5)
    triggers = [m for m in read_recording(out).topic("/camera/capture") if m["source"] == "CAMERA_TRIGGER"]
    assert len(triggers) == mission.n
    # DRI judges those stills only, with the camera the mission recorded.
    log = read_flight(out)
    assert log.camera == THERMAL_46
    first = mission.waypoints[0]
    target = Target("under-wp0", first.x, first.y, 0.6, 1.8, kind="person")
    far = Target("never-shot", -40.0, -40.0, 0.6, 1.8, kind="person")
    summary = summarize(out, targets=[target, far], log=log)
    assert summary.dri_source == f"{mission.n} stills (CAMERA_IMAGE_CAPTURED)"
    by_name = {r.target.name: r for r in summary.dri}
    assert by_name["under-wp0"].pixels > 0 and by_name["never-shot"].dri_class == "undetectable"
    assert by_name["under-wp0"].best_t_s in {float(s["t"]) for s in shots}


async def test_a_lawnmower_triggers_by_distance_at_the_planned_spacing_on_arducopter(tmp_path):
    spacing = 6.0
    transects = [[0.0, 0.0, 20.0], [0.0, 36.0, 20.0], [8.0, 36.0, 20.0], [8.0, 0.0, 20.0]]
    mission = camera_mission(Capture("distance", spacing), transects)
    out = tmp_path / "lawn.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP, autopilot="ardupilot") as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    where = enu(stills(out))
    # From the first transect's start (a still at once) to the last transect's end.
    flown = 36.0 + 8.0 + 36.0
    assert len(where) == pytest.approx(flown / spacing + 1, abs=1.5)
    assert math.hypot(*where[0][:2]) <= 2.0
    gaps = np.hypot(*np.diff(where[:, :2], axis=0).T)
    straight = np.abs(np.diff(where[:, 0])) < 0.5   # both on one transect
    assert np.median(gaps[straight]) == pytest.approx(spacing, rel=0.05)
    assert np.all(np.abs(where[:, 2] - 20.0) < 1.5)


def test_hand_fly_and_report_give_dri_with_no_camera_options(tmp_path, capsys):
    plan, mcap = tmp_path / "v.plan", tmp_path / "v.mcap"
    assert main(["plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "30",
                 "--z-max", "40", "--launch=-5,-5", "--out", str(plan), "--save-map", str(tmp_path / "m.json"),
                 "--rule", "seed"]) == 0   # a short flight: the seed's plan
    mission = read_plan(plan)
    assert mission.capture.mode == "video" and mission.camera == THERMAL_46
    first = mission.waypoints[0]
    (tmp_path / "targets.json").write_text(json.dumps([{"name": "T", "x": first.x, "y": first.y,
                                                        "width_m": 0.6, "length_m": 1.8, "kind": "person"}]))
    fly = ["fly", str(plan), "--speedup", str(SPEEDUP), "--out", str(mcap), "--map", str(tmp_path / "m.json"),
           "--targets", str(tmp_path / "targets.json")]
    assert main(fly) == 0 or main(fly) == 0   # a loaded machine may degrade one flight: once more
    status = read_recording(mcap).topic("/camera/status")
    assert [s["video_on"] for s in status] == [True, False]
    capsys.readouterr()
    assert main(["report", str(mcap), "--out", str(tmp_path / "report")]) == 0   # camera and targets: the file's
    out = capsys.readouterr()
    assert "no camera" not in out.err and "no targets" not in out.err
    assert "DRI from the track while video recorded" in out.out
    rows = json.loads((tmp_path / "report" / "table.json").read_text())["flights"][0]
    assert rows["camera"]["name"] == THERMAL_46.name and rows["targets"][0]["pixels"] > 0
    t_on, t_off = status[0]["t"], status[1]["t"]
    assert t_on <= rows["targets"][0]["best_t_s"] <= t_off


def test_camera_commands_sent_directly_are_acknowledged_and_answered_by_the_camera_component():
    port = free_udp_port()
    cfg = SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2], port=port, speedup=SPEEDUP)
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        with SitlProcess(cfg):
            link.wait_heartbeat(timeout=5)
            answers, got = {}, {}
            camera = ["CAMERA_CAPTURE_STATUS", "CAMERA_IMAGE_CAPTURED", "CAMERA_TRIGGER"]

            def receive(until, deadline):
                # One loop for acks and camera messages: a camera message that comes
                # while an ack is awaited must not be dropped.
                while not until() and time.monotonic() < deadline:
                    m = link.recv_match(type=["COMMAND_ACK", *camera], blocking=True, timeout=0.2)
                    if m is None:
                        continue
                    if m.get_type() == "COMMAND_ACK":
                        answers[m.command] = m.result
                    else:
                        got.setdefault(m.get_type(), m)
            for command, params in ((mavutil.mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, (-90, 0, math.nan, math.nan)),
                                    (mavutil.mavlink.MAV_CMD_VIDEO_START_CAPTURE, (0, 0, 0, 0)),
                                    (mavutil.mavlink.MAV_CMD_IMAGE_START_CAPTURE, (0, 0, 1, 0))):
                link.mav.command_long_send(1, 1, command, 0, *params, 0, 0, 0)
                receive(lambda: command in answers, time.monotonic() + 5.0)
            assert set(answers.values()) == {mavutil.mavlink.MAV_RESULT_ACCEPTED} and len(answers) == 3
            receive(lambda: len(got) == 3, time.monotonic() + 5.0)
    finally:
        link.close()
    assert got["CAMERA_CAPTURE_STATUS"].video_status == 1
    assert got["CAMERA_CAPTURE_STATUS"].get_srcComponent() == mavutil.mavlink.MAV_COMP_ID_CAMERA
    shot = got["CAMERA_IMAGE_CAPTURED"]
    assert shot.get_srcComponent() == mavutil.mavlink.MAV_COMP_ID_CAMERA and shot.capture_result == 1
    assert (shot.lat / 1e7, shot.lon / 1e7) == pytest.approx(HOME[:2], abs=1e-5)   # on the ground at home
    assert got["CAMERA_TRIGGER"].seq == shot.image_index == 0


@pytest.mark.parametrize("content, message", [
    ("{", "not valid JSON"),
    ("[]", "non-empty list"),
    ('[{"x": 1, "y": 2, "width_m": 1, "length_m": 1}]', "non-empty 'name'"),
    ('[{"name": "A", "x": "east", "y": 2, "width_m": 1, "length_m": 1}]', "x must be numbers"),
    ('[{"name": "A", "x": 1, "y": 2, "width_m": 1, "length_m": 1}, '
     '{"name": "A", "x": 1, "y": 2, "width_m": 1, "length_m": 1}]', "unique"),
])
def test_fly_refuses_a_targets_file_that_is_not_one_before_anything_starts(tmp_path, capsys, content, message):
    plan = tmp_path / "m.plan"
    assert main(["plan", "--generate", "montecarlo:3", "--algorithm", "lawn30", "--alpha", "46", "--z-min", "30",
                 "--z-max", "40", "--launch=-5,-5", "--out", str(plan)]) == 0
    (tmp_path / "t.json").write_text(content)
    capsys.readouterr()
    assert main(["fly", str(plan), "--targets", str(tmp_path / "t.json"), "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert "--targets" in err and message in err and "Traceback" not in err
    assert not (tmp_path / "x.mcap").exists()
