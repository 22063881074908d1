"""Sorties under an endurance budget (planner/operations/sorties.py, the seed's Appendix B): every
sortie fits the battery in the model and on the simulator, the sorties visit every
viewpoint once, the solvers agree, planned conflicts are found and staggered away,
operations round-trip through their files, and `flighttest plan --sorties` works."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from flighttest.adapter import adapter_for
from flighttest.mission_items import mission_items
from flighttest.recorder import read_recording
from flighttest.sim.config import SimConfig
from flighttest.sim.offline import fly_mission
from flighttest.sim.vehicle import MissionItem
from planner.constraints import Constraints
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map
from planner.mission.missionbuild import mission_from_waypoints
from planner.mission.missionfile import read_plan
from planner.operations.budget import FlightModel
from planner.operations.operation import OperationError, read_operation, write_operation
from planner.operations.separation import HORIZONTAL_M, POSITION_MARGIN_M, conflicts, track
from planner.operations.sortie_smt import smt_sorties
from planner.pipeline import plan_mission
from planner.plan import ViewpointPlan
from planner.operations.sorties import (Route, SortieError, Stops, arc_costs, plan_sorties, route_cost, schedule,
                                        solve_pyvrp, viewpoint_stops)
from planner.vehicle.vehicle import VEHICLES

CONSTRAINTS = Constraints(alpha_deg=46, z_min=25, z_max=30)
HOMES = [CLEAR_LAUNCH_XY, (42.0, 42.0)]
RESERVE = 0.7   # a small map needs several sorties only when little of the battery may be spent
CLI = [sys.executable, "-m", "flighttest.cli"]
PLAN_ARGS = ["plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
             "--z-max", "30", "--launch=-2,-2", "--rule", "seed"]   # sorties of the seed's plan (robust: more viewpoints)


@pytest.fixture(scope="module")
def planned():
    proxy = monte_carlo_map(3)
    return proxy, plan_mission(proxy, CONSTRAINTS, "vwsga+", launch_xy=CLEAR_LAUNCH_XY)


@pytest.fixture(scope="module")
def operation(planned):
    proxy, result = planned
    return plan_sorties(result, proxy, CONSTRAINTS, HOMES, reserve=RESERVE, iterations=300)


def test_every_sortie_fits_its_budget_and_the_union_visits_every_viewpoint_once(planned, operation):
    proxy, result = planned
    model = FlightModel(VEHICLES["mavic2-ea"], 5.0, 5.0, RESERVE)
    assert operation.k >= 2
    for s in operation.sorties:
        again = model.mission(s.mission)   # measured again on the mission as written
        assert again.energy_j <= model.usable_j + 1e-6
        assert s.battery_at_landing >= RESERVE
        assert s.battery_at_landing == pytest.approx(model.battery_after(again))
        home = next(h for h in operation.homes if h.name == s.home)
        assert (s.mission.launch_lat_deg, s.mission.launch_lon_deg) == (home.lat_deg, home.lon_deg)
        assert s.mission.end == "rtl" and s.mission.camera == result.mission.camera
    visited = [v for s in operation.sorties for v in s.viewpoints]
    assert sorted(visited) == sorted(viewpoint_stops(result).waypoint.tolist())
    assert len(set(visited)) == len(visited) == result.mission.n


def test_auto_k_is_at_least_the_lower_bound_and_one_battery_suffices_when_it_can(planned, operation):
    proxy, result = planned
    assert operation.k >= operation.lower_bound_k >= 2
    one = plan_sorties(result, proxy, CONSTRAINTS, HOMES[:1], iterations=200)   # the default 25 % reserve
    assert one.k == 1 and one.sorties[0].battery_at_landing >= 0.25


def test_a_forced_k_that_cannot_fit_is_refused_and_one_that_can_is_met(planned, operation):
    proxy, result = planned
    with pytest.raises(SortieError, match=r"1 sorties cannot cover the 191 viewpoints.*lower bound is \d+"):
        plan_sorties(result, proxy, CONSTRAINTS, HOMES, reserve=RESERVE, k=1, iterations=200)
    forced = plan_sorties(result, proxy, CONSTRAINTS, HOMES, reserve=RESERVE, k=operation.k + 1, iterations=200)
    assert forced.k == operation.k + 1
    assert all(s.battery_at_landing >= RESERVE for s in forced.sorties)


def test_every_sortie_lands_with_the_reserve_on_the_simulator(operation):
    """Each sortie's mission flown in-process on the embedded SITL's vehicle model."""
    for s in operation.sorties:
        raw = mission_items(s.mission, adapter_for("px4")).items
        items = tuple(MissionItem(r.seq, r.frame, r.command, r.current, r.autocontinue, r.param1, r.param2,
                                  r.param3, r.param4, r.x, r.y, r.z) for r in raw)
        config = SimConfig(home_lat_deg=s.mission.launch_lat_deg, home_lon_deg=s.mission.launch_lon_deg,
                           home_amsl_m=s.mission.launch_amsl_m, vehicle=operation.vehicle_profile)
        flown = fly_mission(config, items)
        landed_with = 1.0 - flown.battery_used_pct / 100.0
        assert landed_with >= RESERVE, (s.index, landed_with)
        assert landed_with >= s.battery_at_landing - 0.02   # the model is not optimistic by more than 2 points


def _tiny():
    rng = np.random.default_rng(4)
    points = np.column_stack([rng.uniform(0.0, 40.0, (7, 2)), np.full(7, 30.0)])
    stops = Stops(points, np.zeros(7), np.arange(7))
    homes = np.array([[-2.0, -2.0, 0.0], [42.0, 42.0, 0.0]])
    model = FlightModel(VEHICLES["mavic2-ea"], 5.0, 5.0, 0.25)
    return stops, homes, model, arc_costs(model, homes, stops, 25.0)


def test_smt_and_pyvrp_agree_on_feasibility_and_pyvrp_is_no_worse():
    """Seven viewpoints and a budget 30 % short of one sortie. Both solvers refuse one
    sortie and accept the number PyVRP needs. Eq. B.4 leaves out each waypoint's
    stop, turn and braking, so near its boundary the SMT baseline may accept a split
    that the energy model refuses; away from it they agree. Both splits with room to
    spare are then measured under the energy model, which PyVRP optimises and the SMT
    baseline (Eq. B.5 over B.4's times) does not: PyVRP's total time is no longer."""
    from planner.operations.sortie_smt import solve_smt
    stops, homes, model, arcs = _tiny()
    whole = solve_pyvrp(arcs, 1e9, [1, 1], exact=False, iterations=500, time_limit_s=30, seed=0)
    assert len(whole) == 1
    vertical = model.takeoff(25.0).energy_j + model.landing(30.0).energy_j
    budget = vertical + 0.7 * (route_cost(arcs, whole[0])[1] - vertical)
    assert solve_pyvrp(arcs, budget, [1, 1], exact=True, iterations=300, time_limit_s=30, seed=0) is None
    assert solve_smt(stops, homes, model, budget, k=1, time_limit_s=60, takeoff_m=25.0) is None
    vrp = solve_pyvrp(arcs, budget, [7, 7], exact=False, iterations=500, time_limit_s=30, seed=0)
    assert vrp is not None and all(route_cost(arcs, r)[1] <= budget for r in vrp)
    smt = solve_smt(stops, homes, model, budget, k=len(vrp), time_limit_s=60, takeoff_m=25.0)
    assert smt is not None and len(smt) == len(vrp)
    smt = [Route(home, order) for home, order in smt]
    for routes in (vrp, smt):
        assert sorted(s for r in routes for s in r.stops) == list(range(7))
    roomy = smt_sorties(stops.xyz, homes, 2, 1e9, 5.0, 5.0, 60)   # Eq. B.5's best two sorties
    assert roomy.status == "optimal" and len(roomy.routes) == 2
    per_home = np.bincount([h for h, _ in roomy.routes], minlength=2).tolist()   # the same sorties from each home
    two = solve_pyvrp(arcs, 1e9, per_home, exact=True, iterations=500, time_limit_s=30, seed=0)
    assert len(two) == 2
    smt_time = sum(route_cost(arcs, Route(h, c))[0] for h, c in roomy.routes)
    assert sum(route_cost(arcs, r)[0] for r in two) <= smt_time * 1.01


def _line(proxy, home, points):
    plan = ViewpointPlan("test", np.asarray(points, float))
    return mission_from_waypoints(plan.points, plan, proxy, CONSTRAINTS, launch_xy=home, takeoff_alt_agl=30.0)


def test_planned_separation_finds_two_crossing_routes_and_staggering_removes_it():
    proxy = monte_carlo_map(3)
    model = FlightModel(VEHICLES["mavic2-ea"], 5.0, 5.0)
    east = _line(proxy, (-2.0, 20.0), [(10, 20, 30), (38, 20, 30)])
    north = _line(proxy, (20.0, -2.0), [(20, 10, 30), (20, 38, 30)])
    found, least = conflicts([track(model, east), track(model, north)])
    assert len(found) == 1 and least < 10.0 and found[0].vertical_m < 5.0
    times = [model.mission(m).time_s for m in (east, north)]
    starts, vehicles, least = schedule(model, [east, north], times, 2)
    assert sorted(vehicles) == [0, 1] and starts[0] != starts[1]
    assert conflicts([track(model, east, starts[0]), track(model, north, starts[1])])[0] == []
    # Apart by the thresholds plus the position margin, allowing for the timing slack.
    assert least is None or least >= HORIZONTAL_M + 2 * POSITION_MARGIN_M
    # Apart by altitude layer instead: no conflict at the same start.
    high = _line(proxy, (20.0, -2.0), [(20, 10, 40), (20, 38, 40)])
    assert conflicts([track(model, east), track(model, high)])[0] == []


def test_two_vehicles_at_once_get_start_times_with_no_planned_conflict(planned):
    proxy, result = planned
    op = plan_sorties(result, proxy, CONSTRAINTS, HOMES, reserve=RESERVE, vehicles=2, iterations=200)
    assert op.vehicles == 2 and {s.vehicle for s in op.sorties} == {1, 2}
    model = FlightModel(VEHICLES["mavic2-ea"], 5.0, 5.0, RESERVE)
    tracks = [track(model, s.mission, s.start_s) for s in op.sorties]
    assert conflicts(tracks, [s.vehicle for s in op.sorties])[0] == []
    assert op.least_separation_m is None or op.least_separation_m >= 10.0


def test_operation_files_round_trip_and_a_broken_one_names_its_field(operation, tmp_path):
    path = write_operation(operation, tmp_path / "op")
    back = read_operation(tmp_path / "op")
    assert back.k == operation.k and back.homes == operation.homes and back.lower_bound_k == operation.lower_bound_k
    for a, b in zip(operation.sorties, back.sorties):
        assert dataclasses.replace(a, mission=None) == dataclasses.replace(b, mission=None)
        assert b.mission == read_plan(tmp_path / "op" / f"{a.file_stem}.plan")
        assert [w.lat_deg for w in a.mission.waypoints] == pytest.approx([w.lat_deg for w in b.mission.waypoints])
        assert (tmp_path / "op" / f"{a.file_stem}.waypoints").is_file()
    doc = json.loads(path.read_text())
    del doc["sorties"][1]["plan"]
    path.write_text(json.dumps(doc))
    with pytest.raises(OperationError, match=r"operation.json: sorties\[1\]\.plan: missing"):
        read_operation(path)
    doc["sorties"][1]["plan"] = "sortie-02.plan"
    doc["sorties"][0]["home"] = "H9"
    path.write_text(json.dumps(doc))
    with pytest.raises(OperationError, match=r"sorties\[0\]\.home: 'H9' is none of the homes"):
        read_operation(path)
    path.write_text(json.dumps({**doc, "format": "something-else"}))
    with pytest.raises(OperationError, match="format"):
        read_operation(path)


def test_cli_prints_the_sortie_table_and_writes_the_operation(tmp_path):
    homes = tmp_path / "homes.txt"
    homes.write_text("# two launch sites\n-2,-2\n42,42\n")
    out = tmp_path / "op"
    run = subprocess.run(CLI + PLAN_ARGS + ["--sorties", "auto", "--homes", str(homes), "--reserve", str(RESERVE),
                                            "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "sortie vehicle   home    start waypoints distance m" in run.stdout
    assert "lower bound" in run.stdout and "home H2: (42.0, 42.0) m" in run.stdout
    op = read_operation(out / "operation.json")
    assert op.k >= 2 and all((out / f"{s.file_stem}.plan").is_file() for s in op.sorties)
    assert sum(1 for line in run.stdout.splitlines() if line.split()[:1] in ([str(s.index)] for s in op.sorties)) \
        == op.k


@pytest.mark.parametrize("args, fragment", [
    (["--sorties", "auto", "--homes=a,b"], "--homes: expected X,Y in metres, got 'a,b'"),
    (["--sorties", "auto", "--homes=99999,0"], "home H1: launch point (99999, 0)"),
    (["--sorties", "0"], "argument --sorties: expected auto or a number of sorties"),
    (["--sorties", "auto", "--reserve", "1.5"], "--reserve must be a fraction"),
    (["--homes=0,0"], "--homes applies with --sorties only"),
])
def test_cli_refuses_bad_sortie_options_with_exit_2(tmp_path, args, fragment):
    run = subprocess.run(CLI + PLAN_ARGS + args + ["--out", str(tmp_path / "op")], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 2, run.stdout + run.stderr
    assert fragment in run.stderr
    assert "Traceback" not in run.stderr


def test_one_sortie_of_an_operation_flies_on_the_embedded_sitl_and_lands_with_the_reserve(operation, tmp_path):
    """The longest sortie, flown through MAVSDK on the embedded SITL from its home."""
    write_operation(operation, tmp_path / "op")
    longest = max(operation.sorties, key=lambda s: s.expected_energy_wh)
    plan, mcap = tmp_path / "op" / f"{longest.file_stem}.plan", tmp_path / "sortie.mcap"
    flown = subprocess.run(CLI + ["fly", str(plan), "--speedup", "30", "--out", str(mcap)],
                           capture_output=True, text=True, timeout=900)
    assert flown.returncode == 0, flown.stdout + flown.stderr
    recording = read_recording(mcap)
    assert recording.metadata["outcome"]["status"] == "completed"
    remaining = [m["remaining_pct"] for m in recording.topic("/vehicle/battery") if m.get("remaining_pct") is not None]
    assert remaining and remaining[-1] >= 100.0 * RESERVE
