"""Operations: several missions flown as one — two vehicles at once on their own
embedded SITLs or autopilot URLs, one vehicle with a battery swap between two
missions, a SITL killed part way — with the separation monitor watching every pair
of vehicles.

The missions are short and built by hand in one local frame around ORIGIN; the
vehicles launch from their own homes in it."""
import asyncio
import dataclasses
import json
import math
import os
import signal

import numpy as np
import pytest

from flight_fixtures import local_mission
from flighttest import cli
from flighttest.backends import simulator_log
from flighttest.operation_flight import OperationError, OperationFlight, fly_operation, vehicle_lanes
from flighttest.recorder import read_recording
from flighttest.separation import SeparationMonitor, Thresholds
from flighttest.sim import SimConfig, start_sitl
from flighttest.telemetry import VehicleState
from planner.geometry.geodesy import enu_to_geodetic, geodetic_to_enu
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
from planner.maps.mapfile import dumps_map
from planner.mission.missionfile import write_plan

SPEEDUP = 20.0   # two simulators and harnesses share two cores: a speed-up the step deadlines survive on a busy machine
ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
ALT_M = 15.0


def home(x: float, y: float) -> GeoOrigin:
    lat, lon, amsl = enu_to_geodetic(ORIGIN, [[x, y, 0.0]])[0]
    return GeoOrigin(float(lat), float(lon), float(amsl))


def mission(name: str, launch_xy, points, *, hold_last_s: float = 0.0, alt_m: float = ALT_M):
    """Fly `points` ((x, y) in ORIGIN's frame, at `alt_m`) from a launch at `launch_xy`."""
    x0, y0 = launch_xy
    m = local_mission(home(x0, y0), [[x - x0, y - y0, alt_m] for x, y in points], name=name,
                      takeoff_alt_agl=alt_m)
    last = dataclasses.replace(m.waypoints[-1], hold_s=hold_last_s)
    return dataclasses.replace(m, waypoints=(*m.waypoints[:-1], last))


# Two halves of a 100 m square: west of x = -10 and east of x = +10, each vehicle from
# its own launch point in its half.
WEST = mission("west", (-20.0, 0.0), [(-30.0, -10.0), (-30.0, 10.0)])
EAST = mission("east", (20.0, 0.0), [(30.0, -10.0), (30.0, 10.0)])


def events(path, name: str) -> list[dict]:
    return [e for e in read_recording(path).topic("/flight/event") if e["event"] == name]


def track_xy(path) -> np.ndarray:
    fixes = read_recording(path).topic("/vehicle/global_position")
    lla = np.array([[f["lat_deg"], f["lon_deg"], f["alt_amsl_m"]] for f in fixes])
    return geodetic_to_enu(ORIGIN, lla)[:, :2]


@pytest.mark.slow
def test_two_vehicles_on_disjoint_halves_fly_at_once_with_no_separation_event(tmp_path, capsys):
    tree = Polyhedron(np.array([[-3, 37, 0], [3, 37, 0], [3, 43, 0], [-3, 43, 0]], dtype=float),
                      np.array([[-1, 39, 12], [1, 39, 12], [1, 41, 12], [-1, 41, 12]], dtype=float), "tree-1")
    area = np.array([[-50, -50], [50, -50], [50, 50], [-50, 50]], dtype=float)
    (tmp_path / "map.json").write_text(dumps_map(ProxyMap(area, (tree,), ORIGIN, epsilon=0.5, name="halves")))
    plans = []
    for m in (WEST, EAST):
        write_plan(m, tmp_path / f"{m.name}.plan")
        plans.append(str(tmp_path / f"{m.name}.plan"))
    out = tmp_path / "op"
    code = cli.main(["fly-operation", *plans, "--mode", "concurrent", "--speedup", f"{SPEEDUP:g}",
                     "--start-s", "0,40", "--map", str(tmp_path / "map.json"), "--out", str(out)])
    printed = capsys.readouterr().out
    summary = json.loads((out / "operation-summary.json").read_text())
    assert code == 0, summary["failures"]
    assert summary["passed"] and summary["mode"] == "concurrent" and summary["vehicles"] == [1, 2]
    assert summary["origin"] == {"lat_deg": ORIGIN.lat_deg, "lon_deg": ORIGIN.lon_deg,
                                 "ground_amsl_m": ORIGIN.ground_amsl_m}   # the map's frame
    flights = {f["name"]: f for f in summary["flights"]}
    assert set(flights) == {"west", "east"}
    for name, side in (("west", -1), ("east", 1)):
        f = flights[name]
        assert f["status"] == "completed" and f["waypoints_reached"] == f["waypoints_total"] == 2
        assert f["mcap"] in printed and str(out / "operation-summary.json") in printed
        recording = read_recording(f["mcap"])
        assert recording.metadata["outcome"]["status"] == "completed"
        assert recording.metadata["flight"]["operation_vehicle"] == str(f["vehicle"])
        assert recording.metadata["flight"]["operation"] == "op" and "map.json" in recording.attachments
        xy = track_xy(f["mcap"])
        assert np.all(side * xy[:, 0] > 10.0), f"{name} left its half"   # each stayed in its half
        assert not events(f["mcap"], "separation")
        assert f["battery_start_pct"] == recording.topic("/vehicle/battery")[0]["remaining_pct"]
        assert f["battery_landing_pct"] < f["battery_start_pct"]
    # East held on the ground until its start time; at once all the same: each vehicle in
    # the air while the other flew.
    w, e = flights["west"], flights["east"]
    assert e["start_s"] == 40.0 <= e["started_op_s"] and w["start_s"] == 0.0
    assert w["started_op_s"] < e["ended_op_s"] and e["started_op_s"] < w["ended_op_s"]
    sep = summary["separation"]
    assert sep["losses"] == 0 and sep["events"] == []
    assert sep["thresholds"] == {"horizontal_m": 10.0, "vertical_m": 5.0}
    assert sep["least"]["horizontal_m"] > 10.0 and sorted(sep["least"]["vehicles"]) == [1, 2]


@pytest.mark.slow
def test_crossing_routes_at_one_altitude_are_one_loss_of_separation_in_both_recordings(tmp_path, capsys):
    """Two vehicles from homes 30 m south and 30 m west of a crossing point fly to it at
    one altitude, from the same start time, and hold there: the monitor sees them meet.
    They fly above PX4's return altitude (RTL_RETURN_ALT 30 m), so that each returns
    home straight away from the other instead of climbing through the other's height
    (a second, real, encounter when one climbs while the other still holds)."""
    plans = []
    for m in (mission("north", (0.0, -30.0), [(0.0, -1.0)], hold_last_s=40.0, alt_m=32.0),
              mission("east", (-30.0, 0.0), [(-1.0, 0.0)], hold_last_s=40.0, alt_m=32.0)):
        write_plan(m, tmp_path / f"{m.name}.plan")
        plans.append(str(tmp_path / f"{m.name}.plan"))
    out = tmp_path / "op"
    # 20x: the holds outlast the two SITLs' start-up skew (wall seconds x speed-up)
    code = cli.main(["fly-operation", *plans, "--mode", "concurrent", "--speedup", "20", "--out", str(out)])
    err = capsys.readouterr().err
    summary = json.loads((out / "operation-summary.json").read_text())
    assert code == 1 and not summary["passed"]
    assert [f["status"] for f in summary["flights"]] == ["completed", "completed"], summary["failures"]
    sep = summary["separation"]
    assert sep["losses"] == 1, sep["events"]
    encounter = sep["events"][0]
    assert encounter["vehicles"] == [1, 2] and encounter["ended_op_s"] is not None
    assert encounter["closest"]["horizontal_m"] < 10.0 and encounter["closest"]["vertical_m"] < 5.0
    assert sep["least"]["horizontal_m"] < 10.0 and sep["least"]["vertical_m"] < 5.0
    assert sep["least"]["distance_m"] <= encounter["first"]["distance_m"]
    for flown, other in zip(summary["flights"], (2, 1)):
        [event] = events(flown["mcap"], "separation")   # once, not once per sample
        assert event["other_vehicle"] == other
        assert event["horizontal_m"] < 10.0 and event["vertical_m"] < 5.0
        own = geodetic_to_enu(ORIGIN, [[event["lat_deg"], event["lon_deg"], event["alt_amsl_m"]]])[0]
        theirs = geodetic_to_enu(ORIGIN, [[event["other_lat_deg"], event["other_lon_deg"],
                                           event["other_alt_amsl_m"]]])[0]
        assert math.isclose(math.hypot(*(own - theirs)[:2]), event["horizontal_m"], abs_tol=0.01)
        assert len(events(flown["mcap"], "separation_regained")) == 1
    assert "loss of separation: vehicles 1 (north) and 2 (east)" in err   # live, as it began
    assert "flighttest fly-operation: vehicles 1 and 2: loss of separation" in err   # and at the end


@pytest.mark.slow
async def test_sequential_flights_swap_the_battery_and_start_at_the_next_home(tmp_path):
    flights = [OperationFlight("first", 1, WEST), OperationFlight("second", 1, EAST)]
    result = await fly_operation(flights, mode="sequential", out_dir=tmp_path, speedup=SPEEDUP)
    assert result.passed, result.failures
    first, second = result.flights
    assert first.ended_op_s <= second.started_op_s   # one after the other
    assert first.battery_landing_pct < 100.0
    battery = read_recording(second.mcap_path).topic("/vehicle/battery")
    assert battery[0]["remaining_pct"] == 100.0 == second.battery_start_pct   # charged again
    assert second.battery_landing_pct < 100.0
    start = track_xy(second.mcap_path)[0]
    assert np.hypot(start[0] - 20.0, start[1]) < 1.0   # the fresh SITL stood at the second home
    assert all(simulator_log(f.mcap_path).exists() for f in (first, second))   # a SITL each
    assert result.separation["least"] is None   # one vehicle: nobody to meet


@pytest.mark.slow
async def test_a_sitl_killed_mid_operation_fails_its_vehicle_and_the_other_finishes(tmp_path):
    flights = [OperationFlight("west", 1, WEST), OperationFlight("east", 2, EAST),
               OperationFlight("east-again", 2, EAST, start_s=1.0)]
    pids = {}
    killed = []

    def kill_vehicle_2(flight, event):
        if flight.vehicle == 2 and event.waypoint >= 1 and not killed:
            killed.append(event.t_s)
            os.kill(pids[2], signal.SIGKILL)

    result = await fly_operation(flights, mode="concurrent", out_dir=tmp_path, speedup=SPEEDUP,
                                 on_sitl=lambda vehicle, url: pids.__setitem__(vehicle, url.pid),
                                 progress=kill_vehicle_2)
    assert killed
    by_name = {f.flight.name: f for f in result.flights}
    assert by_name["west"].status == "completed"
    assert read_recording(by_name["west"].mcap_path).metadata["outcome"]["status"] == "completed"
    dead = by_name["east"]
    assert dead.status == "failed" and "SITL process killed by signal 9" in dead.reason
    recording = read_recording(dead.mcap_path)   # readable, up to the kill
    assert recording.metadata["outcome"]["status"] == "failed"
    assert recording.topic("/vehicle/global_position")[-1]["alt_rel_m"] > 5.0
    assert by_name["east-again"].status == "skipped" and by_name["east-again"].mcap_path is None
    assert not result.passed
    assert any(line.startswith("vehicle 2 flight east: failed") for line in result.failures)
    assert not any(line.startswith("vehicle 1") for line in result.failures)


@pytest.mark.slow
async def test_autopilots_given_by_url_fly_a_vehicle_each_and_keep_their_battery_between_flights(tmp_path):
    """URLs cannot be restarted: vehicle 1's second flight connects to the same autopilot
    once the first has landed, on the battery it has left."""
    sitls = [await asyncio.to_thread(start_sitl, SimConfig(m.launch_lat_deg, m.launch_lon_deg, m.launch_amsl_m,
                                                            port=0, speedup=SPEEDUP, system_id=sysid))
             for m, sysid in ((WEST, 61), (EAST, 62))]
    try:
        flights = [OperationFlight("west", 1, WEST), OperationFlight("east", 2, EAST),
                   OperationFlight("west-again", 1, WEST, start_s=1.0)]
        news = []
        result = await fly_operation(flights, mode="concurrent", out_dir=tmp_path, speedup=SPEEDUP,
                                     backend=[p.url for p in sitls], say=news.append)
    finally:
        for p in sitls:
            p.stop()
    assert result.passed, result.failures
    by_name = {f.flight.name: f for f in result.flights}
    first, again = by_name["west"], by_name["west-again"]
    assert first.sitl == again.sitl == sitls[0].url and by_name["east"].sitl == sitls[1].url
    assert again.started_op_s >= first.ended_op_s
    assert again.battery_start_pct <= first.battery_landing_pct < 100.0   # no swap
    assert "vehicle 1: west-again on the same autopilot" in " ".join(news)


def _state(x: float, y: float, z: float, *, t_s: float, in_air: bool = True) -> VehicleState:
    lat, lon, amsl = enu_to_geodetic(ORIGIN, [[x, y, z]])[0]
    return VehicleState(t_s=t_s, lat_deg=lat, lon_deg=lon, alt_amsl_m=amsl,
                        landed_state="IN_AIR" if in_air else "ON_GROUND")


def test_a_loss_is_closer_than_both_thresholds_and_one_encounter_lasts_until_clear_of_them():
    recorded = {1: [], 2: []}
    monitor = SeparationMonitor(ORIGIN, Thresholds(10.0, 5.0))
    feed = {v: monitor.join(v, f"f{v}", lambda name, detail, v=v, **fields: recorded[v].append((name, fields)))
            for v in (1, 2)}
    feed[1](_state(0, 0, 20, t_s=1))
    for t, (x, z) in enumerate([(30, 20), (8, 30), (8, 24.5), (6, 22), (9, 24), (10.5, 20), (11.5, 20), (3, 20)]):
        feed[2](_state(x, 0, z, t_s=t))   # apart; above (10 m up); in; closer; still in; at the edge; clear; in again
    names = [name for name, _ in recorded[1]]
    assert names == ["separation", "separation_regained", "separation"] == [n for n, _ in recorded[2]]
    first = monitor.encounters[0]
    assert math.isclose(first.first.horizontal_m, 8.0, abs_tol=0.01)
    assert math.isclose(first.closest.horizontal_m, 6.0, abs_tol=0.01) and first.ended
    assert recorded[1][0][1]["other_vehicle"] == 2 and recorded[2][0][1]["other_vehicle"] == 1
    assert math.isclose(monitor.least.distance_m, 3.0, abs_tol=0.01)
    assert monitor.report()["losses"] == 2


def test_vehicles_on_the_ground_are_not_an_encounter_and_a_silent_vehicle_is_not_compared():
    recorded = []
    monitor = SeparationMonitor(ORIGIN, Thresholds(), speedup=1.0)
    feed = {v: monitor.join(v, f"f{v}", lambda name, detail, **f: recorded.append(name)) for v in (1, 2, 3)}
    feed[1](_state(0, 0, 0, t_s=1, in_air=False))
    feed[2](_state(2, 0, 0, t_s=1, in_air=False))
    assert recorded == [] and monitor.least is None   # parked side by side
    monitor.leave(2)
    feed[3](_state(1, 0, 1, t_s=1))
    assert recorded == ["separation", "separation"]   # 3 (airborne) over 1; 2 left the board


def test_fly_operation_bad_input_exits_2_naming_the_option(tmp_path, capsys):
    write_plan(WEST, tmp_path / "w.plan")
    write_plan(EAST, tmp_path / "e.plan")
    plans = [str(tmp_path / "w.plan"), str(tmp_path / "e.plan")]
    cases = [(["--start-s", "0"], "--start-s '0': 1 value(s) for 2 mission(s)"),
             (["--separation-horizontal", "-1"], "--separation-horizontal must be a positive number of metres, got -1"),
             (["--mode", "concurrent", "--sitl", "udpin://0.0.0.0:14540"], "one URL per vehicle"),
             (["--mode", "concurrent", "--vehicles", "1,x"], "--vehicles '1,x'"),
             (["--map", str(tmp_path / "missing.json")], f"--map {tmp_path / 'missing.json'}: cannot read")]
    for extra, message in cases:
        assert cli.main(["fly-operation", *plans, "--out", str(tmp_path / "op"), *extra]) == 2, extra
        assert message in capsys.readouterr().err
    assert not (tmp_path / "op" / "operation-summary.json").exists()


def test_concurrent_vehicles_fly_their_own_flights_in_start_order_and_sequential_flies_all_on_one():
    a, b, c = (OperationFlight("a", 2, WEST, 60.0), OperationFlight("b", 1, EAST), OperationFlight("c", 2, EAST, 0.0))
    lanes = vehicle_lanes([a, b, c], "concurrent")
    assert list(lanes) == [1, 2] and lanes[1] == [b] and lanes[2] == [c, a]
    assert vehicle_lanes([a, b, c], "sequential") == {1: [b, c, a]}
    for flights, message in (([a, OperationFlight("a", 1, EAST)], "flight names must be unique"),
                             ([OperationFlight("z", 0, WEST)], "flight z: vehicle must be a number 1, 2, ..."),
                             ([OperationFlight("z", 1, WEST, math.nan)], "flight z: start_s must be"),
                             ([], "at least one flight")):
        with pytest.raises(OperationError, match=message):
            vehicle_lanes(flights, "concurrent")


@pytest.mark.slow
def test_a_planned_operation_flies_with_one_command_from_its_operation_file(tmp_path, capsys):
    """`flighttest plan --sorties 2 --vehicles 2 --out DIR` then `flighttest fly-operation
    DIR`: each sortie on its vehicle at its planned start, concurrent because planned so."""
    out = tmp_path / "op"
    assert cli.main(["plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "85", "--z-min", "30",
                     "--z-max", "40", "--sorties", "2", "--vehicles", "2", "--homes=-20,-20;20,20",
                     "--out", str(out)]) == 0
    planned = json.loads((out / "operation.json").read_text())
    assert len(planned["sorties"]) == 2
    capsys.readouterr()
    code = cli.main(["fly-operation", str(out), "--speedup", f"{SPEEDUP:g}", "--out", str(tmp_path / "flown")])
    summary = json.loads((tmp_path / "flown" / "operation-summary.json").read_text())
    assert code == 0, summary["failures"]
    assert summary["mode"] == "concurrent"
    assert sorted((f["name"], f["vehicle"], f["start_s"]) for f in summary["flights"]) == sorted(
        (s["plan"].removesuffix(".plan"), s["vehicle"], s["start_s"]) for s in planned["sorties"])
    assert all(f["status"] == "completed" for f in summary["flights"])
    assert cli.main(["fly-operation", str(out), "--vehicles", "1,2"]) == 2
    assert "come from the operation file" in capsys.readouterr().err


@pytest.mark.slow
async def test_a_vehicle_whose_sitl_dies_before_connecting_does_not_hold_the_others(tmp_path):
    """Issue 23.8: vehicle 1's SITL is killed as it starts (no heartbeat ever); vehicle 2,
    due 100 s after the first takeoff, waited for a takeoff that never came (20 minutes,
    until killed). Now the failed vehicle ends its part and the other flies."""
    flights = [OperationFlight("west", 1, WEST), OperationFlight("east", 2, EAST, start_s=100.0)]
    said = []

    def kill_at_once(vehicle, url):
        if vehicle == 1:
            os.kill(url.pid, signal.SIGKILL)

    result = await asyncio.wait_for(fly_operation(flights, mode="concurrent", out_dir=tmp_path, speedup=SPEEDUP,
                                                  on_sitl=kill_at_once, say=said.append), timeout=600)
    by_name = {f.flight.name: f for f in result.flights}
    assert by_name["west"].status in ("failed", "error")
    assert by_name["east"].status == "completed", by_name["east"].reason
    assert any("ended before any vehicle took off" in line for line in said)
    assert not result.passed and (tmp_path / "operation-summary.json").is_file()
