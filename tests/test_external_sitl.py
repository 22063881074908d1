"""A planner mission flown on a real autopilot SITL (ArduCopter or PX4) given by URL.

Skipped unless FLIGHTTEST_SITL_URL is set, e.g. to an ArduCopter SITL started with
`arducopter --model + --speedup 10 --home LAT,LON,ALT,0 -w --defaults
<copter.parm>,docker/ardupilot/flighttest-copter.parm` (SERIAL0: tcpout://127.0.0.1:5760).
or to a PX4 SIH SITL started with `PX4_SIM_MODEL=sihsim_quadx PX4_SIM_SPEED_FACTOR=5
PX4_HOME_LAT=.. PX4_HOME_LON=.. PX4_HOME_ALT=.. PX4_PARAM_COM_RC_IN_MODE=4 px4 -d`
(its API link sends to udpin://0.0.0.0:14540, or answers udpout://127.0.0.1:14580).
FLIGHTTEST_SITL_SPEEDUP tells the harness the SITL's speed-up (default 1). One SITL
serves several flights in a row (this module, then tests/test_flight.py's external test).
"""
import asyncio
import json
import os

import numpy as np
import pymap3d
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync

from flighttest.adapter import adapter_for
from flighttest.cli import main
from flighttest.flight import fly_mission
from flighttest.mission_items import mission_items
from flighttest.recorder import read_recording
from planner.constraints import Constraints
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from planner.maps.generators import monte_carlo_map
from planner.maps.mapfile import dumps_map
from planner.mission.mission import Mission, Waypoint
from planner.pipeline import plan_mission
from test_flight import home_of

URL = os.environ.get("FLIGHTTEST_SITL_URL", "")
SPEEDUP = float(os.environ.get("FLIGHTTEST_SITL_SPEEDUP", "1"))
pytestmark = [
    pytest.mark.external_sitl,
    pytest.mark.skipif(not URL, reason="FLIGHTTEST_SITL_URL is not set: no PX4/ArduPilot SITL to fly against"),
]
# Slack on the acceptance radius for the 10 Hz track (half a step at the 5 m/s cruise).
TRACK_SLACK_M = 0.3
RADIUS_SETTINGS = {"set WP_RADIUS_M = 1", "set WPNAV_RADIUS = 100"}  # new / old ArduCopter


async def _connected(sdk: Mavsdk):
    await sdk.add_any_connection(URL)
    system = await sdk.first_autopilot(timeout_s=30.0)
    assert system is not None, f"no autopilot on {URL}"
    return system


async def autopilot_name() -> str:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        return (await (await _connected(sdk)).autopilot_type()).name.lower()


async def downloaded_mission() -> list:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        return await asyncio.wait_for(MissionRawAsync(await _connected(sdk)).download_mission(), 60.0)


def closest_approaches_m(recording, mission) -> list[float]:
    """Closest distance of the track to each waypoint, each searched after the previous
    waypoint's closest point (so they must be passed in order)."""
    track = np.array([[f["lat_deg"], f["lon_deg"], f["alt_amsl_m"]]
                      for f in recording.topic("/vehicle/global_position")])
    after, closest = 0, []
    for wp in mission.waypoints:
        e, n, u = pymap3d.geodetic2enu(track[after:, 0], track[after:, 1], track[after:, 2],
                                       wp.lat_deg, wp.lon_deg, wp.alt_amsl_m)
        distance = np.sqrt(e ** 2 + n ** 2 + u ** 2)
        k = int(np.argmin(distance))
        closest.append(float(distance[k]))
        after += k
    return closest


async def set_params(values: dict[str, int]) -> dict[str, int]:
    """Set integer parameters on the SITL; returns their previous values. One connection
    at a time: ArduPilot SITL's TCP port serves a single client."""
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        param = ParamAsync(await _connected(sdk))
        before = {name: await param.get_param_int(name) for name in values}
        for name, value in values.items():
            await param.set_param_int(name, value)
    return before


def hop_mission(home: GeoOrigin) -> Mission:
    lat, lon, alt = enu_to_geodetic(home, np.array([[0.0, 20.0, 20.0]]))[0]
    return Mission(name="hop", algorithm="test", launch_lat_deg=home.lat_deg,
                   launch_lon_deg=home.lon_deg, launch_amsl_m=home.ground_amsl_m,
                   takeoff_alt_agl=20.0, waypoints=(Waypoint(0.0, 20.0, 20.0, lat, lon, alt),))


async def test_arming_refusal_carries_the_autopilots_reason(tmp_path):
    """ArduPilot: a pre-arm check that fails (a fence enabled with no fence type) ends the
    flight at "armed", named with ArduPilot's own status text; nothing flies."""
    if (name := await autopilot_name()) != "ardupilot":
        pytest.skip(f"fence pre-arm check is ArduPilot's; the SITL is {name}")
    home = await home_of(URL)
    before = await set_params({"FENCE_ENABLE": 1, "FENCE_TYPE": 0})
    try:
        result = await fly_mission(hop_mission(home), url=URL, out=tmp_path / "refused.mcap",
                                   speedup=SPEEDUP)
    finally:
        await set_params(before)
    assert result.status == "failed"
    assert result.reason.startswith("armed: ") and "fence" in result.reason.lower(), result.reason
    recording = read_recording(tmp_path / "refused.mcap")
    assert [e["event"] for e in recording.topic("/flight/event")][-3:] == ["uploaded", "parameters", "error"]
    assert not any(s["armed"] for s in recording.topic("/vehicle/state"))


async def test_planner_mission_flies_on_external_sitl_and_reports(tmp_path):
    home = await home_of(URL)
    proxy = monte_carlo_map(3, origin=home)
    planned = plan_mission(proxy, Constraints(alpha_deg=60.0, z_min=30.0, z_max=40.0), "vwsga+")
    mission = planned.mission
    out = tmp_path / "flight.mcap"
    result = await fly_mission(mission, url=URL, out=out, speedup=SPEEDUP,
                               attachments={"map.json": dumps_map(proxy).encode()})
    assert result.status == "completed", result.reason
    assert result.waypoints_reached == mission.n

    recording = read_recording(out)
    assert recording.metadata["outcome"]["status"] == "completed"
    events = {e["event"]: e for e in recording.topic("/flight/event")}
    assert list(events) == ["connected", "healthy", "uploaded", "parameters", "armed", *list(events)[5:7],
                            "mission_finished", "landed", "disarmed"]
    assert int(recording.metadata["params"]["count"]) >= 300   # the SITL's own full list

    # Vehicle time: increasing per channel, and the flight's span is the vehicle clock's,
    # not the (sped-up) wall clock's.
    for topic, times in recording.log_times_ns.items():
        assert list(times) == sorted(times), topic
    fixes = recording.topic("/vehicle/global_position")
    assert fixes[-1]["t"] == pytest.approx(result.vehicle_time_s, abs=1.0)
    assert fixes[-1]["t"] - fixes[0]["t"] > 0.5 * result.wall_time_s * SPEEDUP
    assert all(f["lat_deg"] != 0.0 for f in fixes)  # no "no position yet" zeros

    closest = closest_approaches_m(recording, mission)
    worst = max(range(mission.n), key=lambda i: closest[i] - mission.waypoints[i].acceptance_m)
    assert closest[worst] <= mission.waypoints[worst].acceptance_m + TRACK_SLACK_M, (worst, closest)

    # Judged until landing: PX4 SITL's battery (a timer while armed) refills once disarmed.
    battery = [b["remaining_pct"] for b in recording.topic("/vehicle/battery")
               if b["t"] <= events["landed"]["t"]]
    assert None not in battery and battery[-1] < battery[0]
    assert all(b1 <= b0 for b0, b1 in zip(battery, battery[1:]))
    modes = [m["mode"] for m in recording.topic("/vehicle/flight_mode")]
    assert "MISSION" in modes
    final = recording.topic("/vehicle/state")[-1]
    assert (final["armed"], final["landed_state"]) == (False, "ON_GROUND")

    if result.autopilot == "ardupilot":
        # GUIDED takeoff (OFFBOARD to MAVSDK) before AUTO; the radius parameter was set.
        assert modes.index("OFFBOARD") < modes.index("MISSION")
        assert events["takeoff"]["t"] <= events["mission_started"]["t"]
        assert events["uploaded"]["detail"] in RADIUS_SETTINGS
        # What the autopilot stored: home as item 0, then our items (waypoints AMSL).
        stored = await downloaded_mission()
        sent = mission_items(mission, adapter_for("ardupilot")).items
        assert len(stored) == len(sent)
        assert stored[0].x == pytest.approx(round(home.lat_deg * 1e7), abs=100)  # within ~1 m
        assert [s.command for s in stored] == [s.command for s in sent]
        for seq in mission_items(mission, adapter_for("ardupilot")).waypoint_seqs:
            assert (stored[seq].x, stored[seq].y) == (sent[seq].x, sent[seq].y)
            assert stored[seq].z == pytest.approx(sent[seq].z, abs=0.01)

    # The recording feeds the report: distance about the planned route's length.
    report_dir = tmp_path / "report"
    assert main(["report", str(out), "--out", str(report_dir)]) == 0
    rows = {row["key"]: row["cells"][0]["value"] for row in
            json.loads((report_dir / "table.json").read_text())["rows"]}
    assert rows["distance_m"] == pytest.approx(planned.route_length_m, rel=0.15)
    assert rows["battery_used_pct"] > 0


async def test_a_second_flight_on_the_same_sitl_completes(tmp_path):
    """Run after the planner mission: ArduCopter then sits in AUTO, disarmed, which MAVSDK's
    arm() alone turned into BRAKE ("Brake mode not armable"); the harness arms in GUIDED."""
    result = await fly_mission(hop_mission(await home_of(URL)), url=URL, out=tmp_path / "again.mcap",
                               speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    modes = [m["mode"] for m in read_recording(tmp_path / "again.mcap").topic("/vehicle/flight_mode")]
    if result.autopilot == "ardupilot":
        assert modes[0] == "MISSION" and "OFFBOARD" in modes, modes
