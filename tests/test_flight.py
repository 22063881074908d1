"""Flights through real MAVSDK on the embedded SITL, judged by the MCAP read back.

Set FLIGHTTEST_SITL_URL (e.g. udpin://0.0.0.0:14540 for PX4 SITL, tcpout://127.0.0.1:5760
for ArduPilot SITL) to fly the same end-to-end test against a real autopilot too.
"""
import asyncio
import dataclasses
import json
import math
import re
import os
import signal
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pymap3d
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from flight_fixtures import flight_events, local_mission
from flighttest.backends import free_udp_port, sitl
from flighttest.cli import main
from flighttest.flight import Deadlines, fly_mission
from flighttest.progress import battery_used_pct, distance_flown_m, flight_summary, link_outages
from flighttest.recorder import read_recording
from planner.vehicle.paramfile import read_params
from flighttest.sim import Fault, SimConfig, start_sitl
from planner.constraints import Constraints
from planner.geometry.proxy import GeoOrigin
from planner.maps.generators import monte_carlo_map
from planner.maps.mapfile import dumps_map
from planner.mission.mission import Mission
from planner.mission.missionfile import read_plan, write_plan
from planner.pipeline import plan_mission

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
HOME = (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.ground_amsl_m)
SPEEDUP = 20.0
FOXGLOVE = Path(__file__).resolve().parents[2] / "shared" / "data" / "foxglove-schemas"   # ../shared beside the repository


def square_mission(origin: GeoOrigin = ORIGIN, acceptance_m=2.0) -> Mission:
    """A small survey: four corners at different heights, a sharp turn at each."""
    enu = [[30.0, 0.0, 25.0], [30.0, 40.0, 30.0], [-20.0, 40.0, 20.0], [-20.0, 10.0, 25.0]]
    return local_mission(origin, enu, name="square", takeoff_alt_agl=20.0, acceptance_m=acceptance_m)


async def home_of(url: str) -> GeoOrigin:
    """The home position an (external) autopilot reports, to plan the mission there
    (MAVSDK answers NaN until there is one: ArduCopter sets it once its EKF has GPS)."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=30.0)
        assert system is not None, f"no autopilot on {url}"
        telemetry = TelemetryAsync(system)
        await telemetry.set_rate_home(1.0)
        for _ in range(120):
            home = await asyncio.wait_for(telemetry.home(), 30.0)
            if math.isfinite(home.latitude_deg):
                return GeoOrigin(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
            await asyncio.sleep(0.5)
    raise AssertionError(f"the autopilot on {url} reported no home within a minute")


def assert_flown_as_planned(mission: Mission, path: Path, *, autopilot: str) -> None:
    recording = read_recording(path)
    assert recording.metadata["outcome"] == {"status": "completed", "reason": ""}
    assert recording.metadata["flight"]["autopilot"] == autopilot
    assert read_plan_bytes(recording.attachments["mission.plan"]).n == mission.n

    # Stamps increasing on every channel; log time is UTC, payload "t" the vehicle time
    # that log time minus the clock record's zero gives back.
    zero = recording.utc_at_zero_ns
    assert zero > 1.7e18   # a real date (after 2023), not time since boot
    for topic, times in recording.log_times_ns.items():
        assert list(times) == sorted(times), topic
        assert all(abs(m["t"] - (ns - zero) / 1e9) < 1e-6 for m, ns in zip(recording.topic(topic), times))
    fixes = recording.topic("/vehicle/global_position")
    fix_times = np.array(recording.log_times_ns["/vehicle/global_position"])
    assert len(fixes) > 100 and np.all(np.diff(fix_times) > 0)

    # Every waypoint passed within its acceptance radius, in order (closest approach
    # after the previous one; half a sample step of slack at 10 Hz and 5 m/s).
    track = np.array([[f["lat_deg"], f["lon_deg"], f["alt_amsl_m"]] for f in fixes])
    after = 0
    for i, wp in enumerate(mission.waypoints):
        e, n, u = pymap3d.geodetic2enu(track[after:, 0], track[after:, 1], track[after:, 2],
                                       wp.lat_deg, wp.lon_deg, wp.alt_amsl_m)
        distance = np.sqrt(e ** 2 + n ** 2 + u ** 2)
        inside = np.nonzero(distance <= wp.acceptance_m + 0.3)[0]
        assert len(inside), f"waypoint {i} never within {wp.acceptance_m} m (closest {distance.min():.1f} m)"
        after += int(inside[0])

    battery = [b["remaining_pct"] for b in recording.topic("/vehicle/battery")]
    assert battery[-1] < battery[0] and all(b1 <= b0 for b0, b1 in zip(battery, battery[1:]))
    final = recording.topic("/vehicle/state")[-1]
    assert (final["armed"], final["in_air"], final["landed_state"]) == (False, False, "ON_GROUND")
    events = [e["event"] for e in flight_events(recording)]
    assert events == ["connected", "healthy", "uploaded", "parameters", "armed"] + events[5:7] + [
        "mission_finished", "landed", "disarmed"]
    assert set(events[5:7]) == {"takeoff", "mission_started"}
    assert int(recording.metadata["params"]["count"]) == len(read_params(recording.attachments["autopilot.params"].decode())) >= 100
    for topic, name in (("/vehicle/location_fix", "LocationFix"), ("/vehicle/status_text", "Log"),
                        ("/tf", "FrameTransform"), ("/vehicle/pose", "PoseInFrame"),
                        ("/map/scene", "SceneUpdate"), ("/mission/geojson", "GeoJSON")):
        schema = json.loads((FOXGLOVE / f"{name}.json").read_text())
        assert recording.topic(topic), topic
        for message in recording.topic(topic)[:20]:
            jsonschema.validate(message, schema)
    assert_foxglove_scene(mission, recording)


def assert_foxglove_scene(mission: Mission, recording) -> None:
    """Foxglove's 3D panel has a frame tree (map -> home -> base_link) that follows the
    local position, and its Map panel the planned route."""
    tf = recording.topic("/tf")
    assert (tf[0]["parent_frame_id"], tf[0]["child_frame_id"]) == ("map", "home")
    body = [m for m in tf if m["child_frame_id"] == "base_link"]
    local = recording.topic("/vehicle/local_position")
    assert body and len(body) == len(local) - sum(1 for m in local if m["t"] < tf[0]["t"])
    by_t = {m["t"]: m for m in local}
    for m in body[::25]:
        p = by_t[m["t"]]
        assert (m["translation"]["x"], m["translation"]["y"], m["translation"]["z"]) == pytest.approx(
            (p["east_m"], p["north_m"], -p["down_m"]), abs=1e-9)
        q = m["rotation"]
        assert q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 == pytest.approx(1.0)
    geo = json.loads(recording.topic("/mission/geojson")[0]["geojson"])
    route = next(f for f in geo["features"] if f["geometry"]["type"] == "LineString")
    assert len(route["geometry"]["coordinates"]) == mission.n + 1 + (mission.end == "rtl")
    scene = recording.topic("/map/scene")[0]
    assert "planned_route" in {e["id"] for e in scene["entities"]}


def read_plan_bytes(data: bytes) -> Mission:
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"attached-{os.getpid()}.plan"
    path.write_bytes(data)
    try:
        return read_plan(path)
    finally:
        path.unlink()


@pytest.mark.slow
async def test_planner_mission_flies_end_to_end_on_embedded_sitl(tmp_path):
    proxy = monte_carlo_map(3)
    planned = plan_mission(proxy, Constraints(alpha_deg=46.0, z_min=30.0, z_max=60.0), "vwsga+")
    mission = planned.mission
    out = tmp_path / "flight.mcap"
    seen = []
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    map_json = dumps_map(proxy).encode()
    async with sitl("embedded", home=home, speedup=30.0) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=30.0, trees=proxy,
                                   attachments={"map.json": map_json},
                                   metadata={"backend": "embedded"}, progress=seen.append)
    assert result.status == "completed", result.reason
    assert (result.waypoints_reached, result.waypoints_total, result.autopilot) == (mission.n, mission.n, "px4")
    # Stop-and-go: longer than flying the route's length at cruise speed.
    assert result.vehicle_time_s > planned.route_length_m / mission.cruise_speed_ms
    assert [e.waypoint for e in seen] == sorted(e.waypoint for e in seen)
    assert {"MISSION", "RTL"} <= {e.mode for e in seen}
    assert_flown_as_planned(mission, out, autopilot="px4")
    recording = read_recording(out)
    truth = recording.topic("/sim/truth")
    assert all(t["power_w"] > 0 for t in truth)
    assert max(t["thrust_n"] or 0.0 for t in truth) > 0.909 * 9.81 * 0.9  # ~ the weight in hover
    assert recording.attachments["map.json"] == map_json
    assert recording.metadata["flight"]["algorithm"] == mission.algorithm
    trees = next(e for e in recording.topic("/map/scene")[0]["entities"] if e["id"] == "trees")
    assert len(trees["triangles"][0]["points"]) == sum(9 * p.n - 6 for p in proxy.polyhedra)


@pytest.mark.slow
async def test_a_long_hold_at_the_last_waypoint_is_waited_for(tmp_path):
    """MISSION_ITEM_REACHED comes on arrival: the landing deadline must start after the
    last waypoint's hold (a 200 s hold once failed the flight as 'did not land')."""
    square = square_mission()
    last = dataclasses.replace(square.waypoints[-1], hold_s=200.0)
    mission = dataclasses.replace(square, waypoints=(*square.waypoints[:-1], last))
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=tmp_path / "hold.mcap", speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    assert result.vehicle_time_s > 200.0


@pytest.mark.slow
async def test_mission_ending_in_land_lands_at_the_last_waypoint(tmp_path):
    mission = dataclasses.replace(square_mission(), end="land")
    out = tmp_path / "land.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    last_fix = read_recording(out).topic("/vehicle/global_position")[-1]
    wp = mission.waypoints[-1]
    e, n, _ = pymap3d.geodetic2enu(last_fix["lat_deg"], last_fix["lon_deg"], 0.0, wp.lat_deg, wp.lon_deg, 0.0)
    assert math.hypot(e, n) < 2.0 and last_fix["alt_rel_m"] < 0.5


@pytest.mark.slow
async def test_recorded_flight_does_not_depend_on_the_speedup(tmp_path):
    """Vehicle-time stamps: the same mission at 10x and 30x records the same flight."""
    figures = []
    for speedup in (10.0, 30.0):
        out = tmp_path / f"x{speedup:g}.mcap"
        async with sitl("embedded", home=HOME, speedup=speedup) as url:
            result = await fly_mission(square_mission(), url=url, out=out, speedup=speedup)
        assert result.status == "completed", result.reason
        recording = read_recording(out)
        events = {e["event"]: e["t"] for e in recording.topic("/flight/event")}
        figures.append((events["landed"] - events["takeoff"], distance_flown_m(recording),
                        battery_used_pct(recording)))
    (time10, dist10, bat10), (time30, dist30, bat30) = figures
    assert time30 == pytest.approx(time10, rel=0.05)
    assert dist30 == pytest.approx(dist10, rel=0.05)
    assert abs(bat30 - bat10) <= 1.0  # integer percent from the autopilot


@pytest.mark.external_sitl
@pytest.mark.skipif(not os.environ.get("FLIGHTTEST_SITL_URL"),
                    reason="FLIGHTTEST_SITL_URL is not set: no PX4/ArduPilot SITL to fly against")
async def test_mission_flies_end_to_end_on_external_sitl(tmp_path):
    url = os.environ["FLIGHTTEST_SITL_URL"]
    mission = square_mission(await home_of(url))  # flown where the SITL's home is
    result = await fly_mission(mission, url=url, out=tmp_path / "ext.mcap",
                               speedup=float(os.environ.get("FLIGHTTEST_SITL_SPEEDUP", "1")))
    assert result.status == "completed", result.reason
    assert_flown_as_planned(mission, tmp_path / "ext.mcap", autopilot=result.autopilot)


@pytest.mark.slow
async def test_two_flights_side_by_side(tmp_path):
    # Two simulators and two harnesses share the machine's cores: half the speed-up keeps
    # the harness's 15 s (vehicle time) step deadlines honest on a slow or busy machine,
    # and each vehicle sends half the telemetry one harness process takes in.
    speedup = SPEEDUP / 2

    async def fly(instance):
        async with sitl("embedded", home=HOME, speedup=speedup, instance=instance, stream_share=0.5) as url:
            return url, await fly_mission(square_mission(), url=url, out=tmp_path / f"{instance}.mcap",
                                          speedup=speedup)
    (url0, first), (url1, second) = await asyncio.gather(fly(0), fly(1))
    assert url0 != url1
    assert (first.status, second.status) == ("completed", "completed"), (first.reason, second.reason)
    for instance in (0, 1):
        assert read_recording(tmp_path / f"{instance}.mcap").metadata["outcome"]["status"] == "completed"


async def test_unreachable_url_fails_with_a_clear_error(tmp_path):
    out = tmp_path / "none.mcap"
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    result = await fly_mission(square_mission(), url=url, out=out,
                               deadlines=Deadlines(connect_s=1.0))
    assert result.status == "failed"
    assert result.reason.startswith("connect: no autopilot heartbeat on " + url)
    assert read_recording(out).metadata["outcome"]["status"] == "failed"


async def test_refused_tcp_connection_names_the_cause(tmp_path):
    result = await fly_mission(square_mission(), url="tcpout://127.0.0.1:9", out=tmp_path / "t.mcap",
                               deadlines=Deadlines(connect_s=1.0))
    assert result.status == "failed" and "Connection refused" in result.reason


async def test_vehicle_that_refuses_to_arm(tmp_path):
    out = tmp_path / "noarm.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("battery_low", at_s=0.0, value=5.0),)) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP)
    assert result.status == "failed"
    assert result.reason.startswith("armed: arm failed: COMMAND_DENIED")
    assert 'last status text: "Arming denied: battery level too low"' in result.reason
    assert result.waypoints_reached == 0
    recording = read_recording(out)
    assert [e["event"] for e in recording.topic("/flight/event")][-1] == "error"
    assert recording.topic("/vehicle/state")[-1]["armed"] is False


@pytest.mark.slow
async def test_missed_deadline_names_the_step_and_brings_the_vehicle_back(tmp_path):
    out = tmp_path / "late.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP,
                                   deadlines=Deadlines(mission_s=25.0))
    assert result.status == "failed"
    assert result.reason.startswith("mission_finished: did not happen within 25 s of vehicle time")
    assert "last state: mode MISSION, armed" in result.reason
    recording = read_recording(out)
    events = [(e["event"], e["detail"]) for e in flight_events(recording)]
    assert events[-4:-2] == [("error", result.reason), ("failsafe", "commanded RTL")]
    assert [e for e, _ in events[-2:]] == ["landed", "disarmed"]
    assert recording.topic("/vehicle/flight_mode")[-1]["mode"] == "RETURN_TO_LAUNCH"
    assert recording.topic("/vehicle/state")[-1]["landed_state"] == "ON_GROUND"


@pytest.mark.slow
async def test_battery_failsafe_in_flight_is_reported(tmp_path):
    out = tmp_path / "lowbat.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("battery_low", at_s=25.0),)) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP)
    assert result.status == "failed"
    assert "vehicle switched to RTL (failsafe)" in result.reason
    assert result.waypoints_reached < result.waypoints_total
    recording = read_recording(out)
    assert "failsafe" in [e["event"] for e in recording.topic("/flight/event")]
    assert recording.topic("/vehicle/state")[-1] == {**recording.topic("/vehicle/state")[-1],
                                                     "armed": False, "landed_state": "ON_GROUND"}


@pytest.mark.slow
async def test_cancelled_flight_sends_the_vehicle_home_and_records_aborted(tmp_path):
    out = tmp_path / "aborted.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        flight = None

        def cancel_in_the_air(event):
            if event.step == "mission_finished" and event.alt_rel_m > 15.0:
                flight.cancel()
        flight = asyncio.ensure_future(fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP,
                                                   progress=cancel_in_the_air))
        with pytest.raises(asyncio.CancelledError):
            await flight
    recording = read_recording(out)
    assert recording.metadata["outcome"] == {"status": "aborted", "reason": "cancelled by the user"}
    assert recording.topic("/flight/event")[-1] == {
        **recording.topic("/flight/event")[-1], "event": "failsafe",
        "detail": "commanded RTL: flight aborted by the user"}


@pytest.mark.slow
async def test_simulator_killed_mid_flight_is_reported_and_recorded(tmp_path):
    out = tmp_path / "killed.mcap"
    process = await asyncio.to_thread(
        start_sitl, SimConfig(*HOME, port=free_udp_port(), speedup=SPEEDUP))
    try:
        def kill_after_first_waypoint(event):
            if event.waypoint >= 1 and process.alive:
                process.kill()
        # wait_for only keeps a broken harness from hanging the suite.
        result = await asyncio.wait_for(
            fly_mission(square_mission(), url=process.url, out=out, speedup=SPEEDUP,
                        progress=kill_after_first_waypoint, process_exit=process.exit_reason),
            timeout=120)
    finally:
        process.stop()
    assert result.status == "failed"
    assert result.reason.startswith("mission_finished: no telemetry for")
    assert "stopped responding (SITL process killed by signal 9)" in result.reason
    assert "last state: mode MISSION" in result.reason
    recording = read_recording(out)
    events = flight_events(recording)
    assert [e["event"] for e in events[-2:]] == ["link_lost", "error"]
    assert events[-2]["detail"] == "SITL process killed by signal 9"
    last_fix = recording.topic("/vehicle/global_position")[-1]
    assert last_fix["alt_rel_m"] > 10.0  # the data run up to the kill, in the air
    assert recording.metadata["outcome"]["status"] == "failed"


def out_and_back_mission() -> Mission:
    """150 m out, across and back: far enough that a return takes a while."""
    return local_mission(ORIGIN, [[0.0, 150.0, 25.0], [100.0, 150.0, 25.0], [100.0, 0.0, 25.0]],
                         name="out-and-back", takeoff_alt_agl=20.0)


@pytest.mark.slow
async def test_link_loss_is_noticed_and_the_failsafe_return_recorded_to_the_landing(tmp_path):
    """40 s without a radio link (both ways) on the way out: the harness records link_lost
    and waits; the vehicle's data-link failsafe (COM_DL_LOSS_T = 10 s) turns it home; the
    link comes back, the harness records link_regained, sees the return and follows it
    to the landing at home."""
    out = tmp_path / "link.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("link_loss", at_s=20.0, duration_s=40.0),)) as url:
        result = await fly_mission(out_and_back_mission(), url=url, out=out, speedup=SPEEDUP,
                                   process_exit=url.process_exit)
    assert result.status == "failed"
    assert result.reason.startswith("mission_finished: vehicle switched to RTL (failsafe)")
    recording = read_recording(out)
    events = {e["event"]: e["t"] for e in recording.topic("/flight/event")}
    assert events["takeoff"] < events["link_lost"] < events["link_regained"] < events["failsafe"] \
        < events["landed"] < events["disarmed"]
    # Nothing came down while the link was cut (the simulator's downlink is cut too).
    fixes = recording.topic("/vehicle/global_position")
    times = np.array([f["t"] for f in fixes])
    gap = np.diff(times).max()
    assert 35.0 < gap < 45.0 and times[np.argmax(np.diff(times))] == pytest.approx(events["link_lost"], abs=1.0)
    # The return was the vehicle's own failsafe, and the recording kept going to the ground.
    modes = [(m["t"], m["mode"]) for m in recording.topic("/vehicle/flight_mode")]
    assert modes[-1][1] == "RETURN_TO_LAUNCH" and events["link_lost"] < modes[-1][0] <= events["failsafe"]
    assert "Data link regained" in [m["message"] for m in recording.topic("/vehicle/status_text")]
    after = [f for f in fixes if f["t"] >= events["link_regained"]]
    # PX4's slower climb-out keeps the vehicle near home when the failsafe turns it, so the
    # landing follows soon after the link returns: seconds of positions, down to the ground.
    assert len(after) > 30 and after[-1]["t"] >= events["landed"]
    last = after[-1]
    e, n, _ = pymap3d.geodetic2enu(last["lat_deg"], last["lon_deg"], 0.0, HOME[0], HOME[1], 0.0)
    assert math.hypot(e, n) < 2.0 and last["alt_rel_m"] < 0.5
    assert recording.topic("/vehicle/state")[-1]["landed_state"] == "ON_GROUND"
    (lost, regained), = link_outages(recording)
    assert 38.0 < regained - lost < 44.0
    # The summary tells the same outage (its clock is the recording's; on a loaded machine
    # the fault at 20 s of vehicle time can fall later on it, so compare with the events).
    said = re.fullmatch(r"at (\d+):(\d\d), back after (\d+) s", dict(flight_summary(result))["link lost"])
    assert said, dict(flight_summary(result))["link lost"]
    minutes, seconds, back = map(int, said.groups())
    assert abs(60 * minutes + seconds - events["link_lost"]) <= 1.5 and 38 <= back <= 44


@pytest.mark.slow
async def test_vehicle_that_returned_and_landed_out_of_contact_is_a_failsafe(tmp_path):
    out = tmp_path / "landed-away.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("link_loss", at_s=20.0, duration_s=60.0),)) as url:
        result = await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP,
                                   process_exit=url.process_exit)
    assert result.status == "failed"
    assert result.reason.startswith("mission_finished: vehicle switched to RTL (failsafe) and landed")
    recording = read_recording(out)
    events = [e["event"] for e in recording.topic("/flight/event")]
    after = events[events.index("link_lost"):]
    # (the harness may still confirm the landing its landed-state message reports late)
    assert after[:4] == ["link_lost", "link_regained", "failsafe", "error"]
    assert set(after[4:]) <= {"landed", "disarmed"}
    final = recording.topic("/vehicle/state")[-1]
    assert (final["armed"], final["landed_state"]) == (False, "ON_GROUND")


@pytest.mark.slow
async def test_link_lost_for_good_gives_up_after_the_grace_period(tmp_path):
    """An autopilot by URL (no process to probe) goes silent for good: the flight ends
    after the grace period with a reason naming the link loss and the last state."""
    out = tmp_path / "gone.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP,
                    faults=(Fault("link_loss", at_s=20.0),)) as url:
        result = await fly_mission(square_mission(), url=str(url), out=out, speedup=SPEEDUP,
                                   deadlines=Deadlines(link_loss_grace_s=2.0))
    assert result.status == "failed"
    assert result.reason.startswith("mission_finished: link lost: no telemetry for 2 s (more than "
                                    "the 2 s link-loss grace period)")
    assert "last state: mode MISSION, armed" in result.reason and "last status text:" in result.reason
    recording = read_recording(out)
    assert [e["event"] for e in recording.topic("/flight/event")][-2:] == ["link_lost", "error"]
    assert recording.metadata["outcome"]["status"] == "failed"
    assert dict(flight_summary(result))["link lost"].endswith("never regained")


GROUND_STATION = """
import asyncio, sys
sys.path.insert(0, sys.argv[3])
from pathlib import Path
from flighttest.flight import fly_mission
from test_flight import square_mission
asyncio.run(fly_mission(square_mission(), url=sys.argv[1], out=Path(sys.argv[2]), speedup=8.0))
"""


@pytest.mark.slow
async def test_ground_station_killed_mid_flight_leaves_a_readable_recording(tmp_path):
    out = tmp_path / "gcs-killed.mcap"
    # 8x, not SPEEDUP: on a loaded machine the square was flown before the loop below,
    # which reads the growing file, had seen 200 fixes.
    process = await asyncio.to_thread(start_sitl, SimConfig(*HOME, port=free_udp_port(), speedup=8.0))
    try:
        gcs = await asyncio.create_subprocess_exec(
            sys.executable, "-c", GROUND_STATION, process.url, str(out), str(Path(__file__).parent))
        fixes = 0
        for _ in range(300):  # until the vehicle is well up (bounded so a broken run ends)
            await asyncio.sleep(0.1)
            if out.exists() and out.stat().st_size > 20_000:
                fixes = len(read_recording(out).topic("/vehicle/global_position"))
                if fixes > 200:
                    break
        gcs.kill()
        await gcs.wait()
    finally:
        process.stop()
    assert gcs.returncode == -signal.SIGKILL and fixes > 200
    recording = read_recording(out)
    assert "outcome" not in recording.metadata  # it never got to write one...
    assert len(recording.topic("/vehicle/global_position")) >= fixes  # ...but all flushed data reads
    assert recording.attachments["mission.plan"] and recording.metadata["flight"]["autopilot"] == "px4"
    assert "takeoff" in [e["event"] for e in recording.topic("/flight/event")]


def test_cli_rejects_a_corrupted_mission_file(tmp_path, capsys):
    bad = tmp_path / "broken.plan"
    write_plan(square_mission(), bad)
    bad.write_text(bad.read_text()[:-40])  # truncated mid-file
    assert main(["fly", str(bad), "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flighttest fly: error: {bad}: not valid JSON")
    assert not (tmp_path / "x.mcap").exists()


def test_cli_rejects_bad_backend_and_options(tmp_path, capsys):
    plan = tmp_path / "ok.plan"
    write_plan(square_mission(), plan)
    assert main(["fly", str(plan), "--sitl", "bogus://x"]) == 2
    assert "connection URL 'bogus://x' is not one of" in capsys.readouterr().err
    assert main(["fly", str(plan), "--fault", "meteor@3"]) == 2
    assert "fault kind 'meteor'" in capsys.readouterr().err
    assert main(["fly", str(plan), "--sitl", "px4", "--wind", "5@90"]) == 2
    assert "embedded simulator only" in capsys.readouterr().err
    assert main(["fly", str(plan), "--out", "/proc/nowhere/x.mcap"]) == 2
    assert "--out /proc/nowhere/x.mcap: cannot write" in capsys.readouterr().err
    assert main(["fly", str(plan), "--out", "/dev/full"]) == 2
    assert "--out /dev/full: cannot write: No space left on device" in capsys.readouterr().err
    assert main(["fly", str(plan), "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main(["fly", str(plan), "--map", str(plan.with_suffix(".missing"))]) == 2
    assert "--map" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_flies_a_plan_file(tmp_path, capsys):
    plan = tmp_path / "square.plan"
    write_plan(square_mission(), plan)
    out = tmp_path / "cli.mcap"
    assert main(["fly", str(plan), "--speedup", str(SPEEDUP), "--out", str(out),
                 "--wind", "3@270"]) == 0
    summary = capsys.readouterr().out
    assert "completed" in summary and "4 of 4" in summary and "cli.mcap" in summary
    assert read_recording(out).metadata["flight"]["backend"] == "embedded"


@pytest.mark.slow
async def test_a_harness_that_cannot_keep_up_records_mavsdk_dropping_its_callbacks(tmp_path):
    # Streams far over the budget, and a position watcher that holds the GIL for a while
    # (one long C call: MAVSDK's thread cannot hand a single message to Python meanwhile).
    speedup = 60.0
    process = await asyncio.to_thread(start_sitl, SimConfig(*HOME, port=free_udp_port(), speedup=speedup,
                                                            stream_budget_hz=50_000.0))
    fixes = []

    def stall_once(state) -> None:
        fixes.append(state.t_s)
        if len(fixes) == 30:
            sum(range(60_000_000))

    out = tmp_path / "stalled.mcap"
    try:
        await asyncio.wait_for(fly_mission(
            square_mission(), url=process.url, out=out, speedup=speedup, process_exit=process.exit_reason,
            telemetry_hook=lambda telemetry: telemetry.position_watchers.append(stall_once)), timeout=120)
    finally:
        process.stop()
    dropped = [e for e in read_recording(out).topic("/flight/event") if e["event"] == "callbacks_dropped"]
    assert dropped, "MAVSDK's overflow was not recorded"
    assert dropped[0]["detail"].startswith("MAVSDK (this ground-station process): Dropping subscription callbacks (")
