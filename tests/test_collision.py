"""Trees in the simulator (issue 10, item 2): the map's polyhedra are solid in the embedded
SITL, and the harness fails a flight that flies into one — on real MAVSDK flights,
judged from the MCAP read back."""
import json
import subprocess
import sys

import numpy as np
import pytest

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.backends import sitl
from flighttest.cli import main
from flighttest.flight import fly_mission
from flighttest.obstacles import Obstacles, TrackWatch
from flighttest.recorder import read_recording
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import Polyhedron, ProxyMap
from planner.maps.mapfile import dumps_map, save_map
from planner.mission.missionfile import write_plan

SPEEDUP = 20.0


def one_tree_map() -> ProxyMap:
    """A 6 x 6 m, 15 m tall block standing across the x axis at x 20..26."""
    bottom = np.array([[20, -3, 0], [26, -3, 0], [26, 3, 0], [20, 3, 0]], dtype=float)
    top = bottom.copy()
    top[:, 2] = 15.0
    return ProxyMap(boundary=np.array([[-10, -20], [60, -20], [60, 20], [-10, 20]], dtype=float),
                    polyhedra=(Polyhedron(bottom, top, "oak-1"),), origin=MEADOWBROOK, name="one-tree")


def out_and_back(z: float):
    return local_mission(MEADOWBROOK, [[0, 0, z], [45, 0, z]], name=f"across-at-{z:g}", takeoff_alt_agl=z)


def events(recording, name):
    return [e for e in recording.topic("/flight/event") if e["event"] == name]


def test_obstacles_find_the_tree_a_segment_grazes():
    trees = Obstacles(one_tree_map())
    assert trees.hit([0, 0, 10], [10, 0, 10], 0.3) is None                 # far: the box test alone
    assert trees.hit([19.5, -10, 10], [19.5, 10, 10], 0.3) is None         # 0.5 m from the face
    graze = trees.hit([19.8, -10, 10], [19.8, 10, 10], 0.3)                 # 0.2 m from the face
    assert graze is not None and graze.name == "oak-1" and graze.index == 0
    assert trees.hit([10, 0, 15.5], [30, 0, 15.5], 0.3) is None            # 0.5 m over the top
    assert trees.hit([10, 0, 15.2], [30, 0, 15.2], 0.3) is not None


def test_track_watch_joins_fixes_and_keeps_the_first_collision():
    proxy = one_tree_map()
    watch = TrackWatch(proxy, radius_m=0.3)
    before, beyond = enu_to_geodetic(proxy.origin, np.array([[10.0, 0, 10], [40.0, 0, 10]]))
    assert watch.advance(0.0, *before) is None
    hit = watch.advance(0.5, *beyond)          # the stretch between the two fixes crosses the block
    assert hit is not None and hit.name == "oak-1"
    assert watch.advance(0.6, *before) is hit
    after_a_gap = TrackWatch(proxy)           # fixes 5 s apart (a lost link): no chord is invented
    assert after_a_gap.advance(0.0, *before) is None and after_a_gap.advance(5.0, *beyond) is None


@pytest.mark.slow
def test_flying_into_a_tree_is_a_crash_with_a_collision_event(tmp_path):
    save_map(one_tree_map(), tmp_path / "map.json")
    write_plan(out_and_back(10.0), tmp_path / "low.plan")
    out = tmp_path / "low.mcap"
    code = main(["fly", str(tmp_path / "low.plan"), "--map", str(tmp_path / "map.json"),
                 "--speedup", str(SPEEDUP), "--out", str(out)])
    assert code == 1
    recording = read_recording(out)
    outcome = recording.metadata["outcome"]
    assert outcome["status"] == "failed" and "collision" in outcome["reason"] and "oak-1" in outcome["reason"]
    (collision,) = events(recording, "collision")
    assert collision["polyhedron"] == "oak-1"
    assert 19.0 < collision["x_m"] < 20.5 and abs(collision["y_m"]) < 1.0 and 9.0 < collision["z_m"] < 11.0
    texts = [t["message"] for t in recording.topic("/vehicle/status_text")]
    assert any(t.startswith("Collision: hit polyhedron 'oak-1'") for t in texts), texts
    assert any("Crash detected" in t for t in texts), texts           # it fell, and the impact disarmed it
    east = [p["east_m"] for p in recording.topic("/vehicle/local_position")]
    assert max(east) < 20.0                                        # it never got through
    assert recording.topic("/vehicle/state")[-1] == {**recording.topic("/vehicle/state")[-1],
                                                     "armed": False, "landed_state": "ON_GROUND"}


@pytest.mark.slow
def test_the_same_line_over_the_tree_completes(tmp_path):
    save_map(one_tree_map(), tmp_path / "map.json")
    write_plan(out_and_back(20.0), tmp_path / "high.plan")
    out = tmp_path / "high.mcap"
    assert main(["fly", str(tmp_path / "high.plan"), "--map", str(tmp_path / "map.json"),
                 "--speedup", str(SPEEDUP), "--out", str(out)]) == 0
    recording = read_recording(out)
    assert recording.metadata["outcome"]["status"] == "completed"
    assert not events(recording, "collision")


@pytest.mark.slow
def test_ardupilot_persona_crashes_too(tmp_path):
    save_map(one_tree_map(), tmp_path / "map.json")
    write_plan(out_and_back(10.0), tmp_path / "low.plan")
    out = tmp_path / "low.mcap"
    assert main(["fly", str(tmp_path / "low.plan"), "--map", str(tmp_path / "map.json"), "--autopilot",
                 "ardupilot", "--speedup", str(SPEEDUP), "--out", str(out)]) == 1
    recording = read_recording(out)
    assert "collision" in recording.metadata["outcome"]["reason"]
    texts = [t["message"] for t in recording.topic("/vehicle/status_text")]
    assert any(t.startswith("Collision:") for t in texts) and any("Crash" in t for t in texts), texts


@pytest.mark.slow
async def test_harness_alone_fails_a_flight_through_a_tree_the_autopilot_cannot_see(tmp_path):
    """An autopilot without the trees (a PX4 SITL in an empty world, here the embedded
    simulator given no map): the harness's watch of the reported track still fails the
    flight, and the vehicle, unhurt, is brought home."""
    proxy = one_tree_map()
    mission = out_and_back(10.0)
    out = tmp_path / "blind.mcap"
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP, trees=proxy,
                                   process_exit=url.process_exit)
    assert result.status == "failed" and result.reason.startswith("mission_finished: collision"), result.reason
    recording = read_recording(out)
    assert len(events(recording, "collision")) == 1
    assert [e["detail"] for e in events(recording, "failsafe")] == ["commanded RTL"]
    assert events(recording, "landed") and events(recording, "disarmed")   # flown home, not crashed
    texts = [t["message"] for t in recording.topic("/vehicle/status_text")]
    assert not any("Crash" in t for t in texts)


def test_simulator_refuses_a_map_that_is_not_one(tmp_path):
    bad = tmp_path / "map.json"
    bad.write_text('{"version": 1, "boundary": []}')
    run = subprocess.run([sys.executable, "-m", "flighttest.sim", "--map", str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert "--map" in run.stderr and str(bad) in run.stderr and "Traceback" not in run.stderr


@pytest.mark.slow
async def test_report_finds_the_trees_a_flight_flew_through_when_nobody_watched(tmp_path):
    """A recording made without the tree watch (as of an old harness, or a flight flown by
    hand) that carries its map: the report measures the track's clearance after the
    fact — time inside, depth and the polyhedron entered — and flags the collision."""
    from logs.report import format_table, summarize, write_report
    mission = out_and_back(10.0)
    out = tmp_path / "unwatched.mcap"
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP,
                                   attachments={"map.json": dumps_map(one_tree_map()).encode()})
    assert result.status == "completed"
    summary = summarize(out)
    c = summary.clearance
    assert c is not None and c.penetrated and c.entered == ("oak-1",)
    # 6 m of block at the 5 m/s cruise speed, its middle 3 m from either face.
    assert 0.8 < c.inside_s < 2.0 and 2.5 < c.depth_m <= 3.0 and c.min_m == 0.0
    assert "COLLISION" in format_table([summary]) and "oak-1" in format_table([summary])
    table = json.loads(write_report([summary], tmp_path / "report")["table.json"].read_text())
    row = next(r for r in table["rows"] if r["key"] == "inside_trees_s")
    assert row["cells"][0]["value"] == pytest.approx(c.inside_s)
    over = tmp_path / "over.mcap"
    async with sitl("embedded", home=home, speedup=SPEEDUP) as url:
        await fly_mission(out_and_back(20.0), url=url, out=over, speedup=SPEEDUP,
                          attachments={"map.json": dumps_map(one_tree_map()).encode()})
    clear = summarize(over).clearance
    assert not clear.penetrated and 4.0 < clear.min_m < 5.5     # 20 m over a 15 m block


@pytest.mark.slow
def test_the_simulator_lands_on_the_maps_terrain_not_on_flat_ground_at_home(tmp_path):
    """Over a map with a terrain the simulated ground is the terrain: a mission that
    lands 60 m east, where the ground stands 15 m above home, touches down there."""
    import dataclasses
    from planner.geometry.terrain import Terrain
    gx, gy = np.meshgrid(-20.0 + 2.0 * np.arange(61), -20.0 + 2.0 * np.arange(21))
    terrain = Terrain(-20.0, -20.0, 2.0, MEADOWBROOK.ground_amsl_m + 0.25 * gx)
    proxy = ProxyMap(boundary=np.array([[-10, -10], [80, -10], [80, 10], [-10, 10]], dtype=float),
                     polyhedra=(), origin=MEADOWBROOK, name="slope", terrain=terrain)
    save_map(proxy, tmp_path / "slope.json")
    mission = local_mission(MEADOWBROOK, [[30, 0, 20], [60, 0, 20]], name="uphill", takeoff_alt_agl=20)
    mission = dataclasses.replace(mission, end="land", waypoints=tuple(
        dataclasses.replace(w, alt_amsl_m=MEADOWBROOK.ground_amsl_m + 0.25 * w.x + w.z) for w in mission.waypoints))
    write_plan(mission, tmp_path / "uphill.plan")
    out = tmp_path / "uphill.mcap"
    assert main(["fly", str(tmp_path / "uphill.plan"), "--map", str(tmp_path / "slope.json"),
                 "--speedup", str(SPEEDUP), "--out", str(out)]) == 0
    last = read_recording(out).topic("/vehicle/global_position")[-1]
    assert last["alt_amsl_m"] == pytest.approx(MEADOWBROOK.ground_amsl_m + 15.0, abs=0.5)
    from logs.report import summarize
    metrics = summarize(out, proxy=proxy).metrics     # heights above the terrain under the track
    # flat ground at home would give 35 m: 20 m over ground 15 m up (climbs run ahead: a little more)
    assert metrics.min_alt_agl_m == pytest.approx(0.0, abs=0.5) and 19.5 < metrics.max_alt_agl_m < 25.0
