"""The mission's geofence (issue 10, item 3): uploaded through MAVSDK's MissionRaw as
fence items, read back, enforced by the embedded SITL like PX4 (GF_ACTION) and
ArduCopter (FENCE_ENABLE / FENCE_ACTION), and watched by the harness on any autopilot."""
import asyncio
import dataclasses

import numpy as np
import pytest
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.backends import sitl
from flighttest.flight import fly_mission
from flighttest.geofence import POLYGON_INCLUSION, fence_items
from flighttest.recorder import read_recording
from flighttest.sim.frame import LocalFrame
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from test_sim_mavsdk import GUARD_S, HOME, config, vehicle, wait_healthy

SPEEDUP = 20.0
# A U: the notch x 10..20, y > 10 is outside.
U_FENCE = np.array([[-5, -5], [35, -5], [35, 35], [20, 35], [20, 10], [10, 10], [10, 35], [-5, 35]], float)


def fenced(points, fence=U_FENCE, origin=MEADOWBROOK):
    mission = local_mission(origin, points, name="fenced", takeoff_alt_agl=10.0)
    lla = enu_to_geodetic(origin, np.column_stack([fence, np.zeros(len(fence))]))
    return dataclasses.replace(mission, fence=tuple((float(a), float(b)) for a, b, _ in lla))


def events(path, name):
    return [e for e in read_recording(path).topic("/flight/event") if e["event"] == name]


async def fly(mission, out, autopilot="px4"):
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=SPEEDUP, autopilot=autopilot) as url:
        return await fly_mission(mission, url=url, out=out, speedup=SPEEDUP, autopilot=autopilot,
                                 process_exit=url.process_exit)


def test_fence_items_carry_the_polygon_as_mavlink_does():
    mission = fenced([[0, 0, 10]])
    items = fence_items(mission)
    assert len(items) == len(U_FENCE)
    assert {i.command for i in items} == {POLYGON_INCLUSION}
    assert {i.mission_type for i in items} == {1} and {i.param1 for i in items} == {float(len(U_FENCE))}
    assert [(i.x, i.y) for i in items] == [(round(a * 1e7), round(b * 1e7)) for a, b in mission.fence]
    assert fence_items(dataclasses.replace(mission, fence=())) == []


async def test_uploaded_fence_reads_back_and_a_goto_outside_it_is_refused():
    origin = GeoOrigin(*HOME)
    mission = fenced([[0, 0, 10]], origin=origin)
    async with vehicle(config()) as (_, drone):
        raw, action, telemetry = MissionRawAsync(drone), ActionAsync(drone), TelemetryAsync(drone)
        await raw.upload_geofence(fence_items(mission))
        back = await raw.download_geofence()
        assert [(i.command, i.x, i.y, i.param1) for i in back] == \
            [(i.command, i.x, i.y, i.param1) for i in fence_items(mission)]
        await asyncio.wait_for(wait_healthy(telemetry), GUARD_S)
        await action.set_takeoff_altitude(8.0)
        await action.arm()
        await action.takeoff()

        async def until_hold():
            async for p in telemetry.subscribe_position():
                if await telemetry.flight_mode() == FlightMode.HOLD and p.relative_altitude_m > 7.5:
                    return
        await asyncio.wait_for(until_hold(), GUARD_S)
        frame = LocalFrame(*HOME)
        lat, lon, amsl = frame.to_geodetic(15.0, 25.0, 10.0)   # in the notch: outside
        with pytest.raises(ActionError):
            await action.goto_location(lat, lon, amsl, 0.0)
        lat, lon, amsl = frame.to_geodetic(25.0, 25.0, 10.0)   # in the right arm: inside
        await action.goto_location(lat, lon, amsl, 0.0)
        await action.land()


@pytest.mark.slow
async def test_a_leg_across_the_notch_breaches_the_fence_px4_holds_and_the_flight_fails(tmp_path):
    out = tmp_path / "px4.mcap"
    # Every waypoint is inside the U; the leg from (30, 30) to (0, 30) crosses the notch.
    result = await fly(fenced([[0, 0, 10], [30, 0, 10], [30, 30, 10], [0, 30, 10]]), out)
    assert result.status == "failed" and "geofence breach" in result.reason, result.reason
    (breach,) = events(out, "geofence_breach")
    assert 0.0 <= breach["outside_m"] < 1.0
    texts = [t["message"] for t in read_recording(out).topic("/vehicle/status_text")]
    assert "Geofence violation, holding" in texts
    assert "geofence: 1 inclusion polygon" in events(out, "uploaded")[0]["detail"]
    # As real PX4 v1.16 did (tests/data/reference/README.md): the harness's RTL is taken back
    # to Hold while still outside; the harness then lands it there instead of waiting it out.
    commanded = [e["detail"] for e in events(out, "failsafe")]
    assert commanded[0] == "commanded RTL" and "commanded LAND: the return was taken over (mode HOLD)" in commanded
    assert events(out, "landed") and events(out, "disarmed")      # on the ground after the breach


@pytest.mark.slow
async def test_ardupilot_enforces_the_fence_once_the_harness_enables_it(tmp_path):
    out = tmp_path / "ardupilot.mcap"
    result = await fly(fenced([[0, 0, 10], [30, 0, 10], [30, 30, 10], [0, 30, 10]]), out, "ardupilot")
    assert result.status == "failed" and "geofence breach" in result.reason, result.reason
    texts = [t["message"] for t in read_recording(out).topic("/vehicle/status_text")]
    assert "Fence Breached" in texts
    modes = {m["mode"] for m in read_recording(out).topic("/vehicle/flight_mode")}
    assert "RETURN_TO_LAUNCH" in modes


@pytest.mark.slow
async def test_a_mission_inside_its_fence_flies_clean(tmp_path):
    out = tmp_path / "inside.mcap"
    result = await fly(fenced([[0, 0, 10], [30, 0, 10], [30, 30, 10], [30, 0, 10]]), out)
    assert result.status == "completed", result.reason
    assert not events(out, "geofence_breach")


def test_a_mission_with_a_waypoint_or_home_outside_its_fence_is_refused_before_flight(tmp_path):
    from flighttest.cli import main
    from planner.mission.missionfile import MissionError, write_plan
    from flighttest.mission_check import check_mission_flyable
    outside = fenced([[0, 0, 10], [15, 25, 10]])          # the second waypoint is in the notch
    with pytest.raises(MissionError, match=r"item \d+ \(NAV_WAYPOINT\): position .* 5\.0 m outside the mission's geofence"):
        check_mission_flyable(outside)
    away = fenced([[0, 0, 10]], fence=U_FENCE + 10.0)     # home (0, 0) is 5 m outside the shifted fence
    with pytest.raises(MissionError, match="home position: .* outside the mission's geofence"):
        check_mission_flyable(away)
    bowtie = fenced([[0, 0, 10]], fence=np.array([[-5, -5], [5, 5], [5, -5], [-5, 5]], float))
    with pytest.raises(MissionError, match="geofence: the polygon is not simple"):
        check_mission_flyable(bowtie)
    write_plan(outside, tmp_path / "outside.plan")      # through the CLI: exit 2, nothing recorded
    assert main(["fly", str(tmp_path / "outside.plan"), "--out", str(tmp_path / "x.mcap")]) == 2
    assert not (tmp_path / "x.mcap").exists()
