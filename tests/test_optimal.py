"""`optimal` (planner/viewpoints/optimal.py): viewpoints by weighted set cover over VWSGA+'s faces,
re-checked with Eq. 4.1 (plan_coverage), against the same VWSGA+ it must beat."""
import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flighttest.recorder import read_recording
from planner.constraints import Constraints
from planner.coverage.coverage import plan_coverage
from planner.geometry.proxy import GeoOrigin, PlanError, Polyhedron, ProxyError, ProxyMap
from planner.maps.generators import monte_carlo_map
from planner.mission.missionfile import read_plan
from planner.pipeline import plan_mission
from planner.viewpoints.algorithms import NAMES, plan_viewpoints
from planner.viewpoints.optimal import plan_optimal
from planner.viewpoints.vwsga import plan_vwsga
from scenarios.scenariofile import ScenarioFileError, loads_scenario

ORIGIN = GeoOrigin(47.0, -122.0, 100.0)


def small_map(seed: int) -> ProxyMap:
    """A 24 x 24 m Monte Carlo map of 2-4 trees: Sec. 4.2's shapes, a quarter of its area."""
    return monte_carlo_map(seed, size=24.0, n_poly=(2, 4))


def box_map(top_scale: float = 0.8) -> ProxyMap:
    bottom = np.array([[8, 8, 0], [12, 8, 0], [12, 12, 0], [8, 12, 0]], float)
    top = bottom.copy()
    top[:, :2] = 10 + top_scale * (bottom[:, :2] - 10)
    top[:, 2] = 8.0
    return ProxyMap(np.array([[0, 0], [20, 0], [20, 20], [0, 20]], float),
                    (Polyhedron(bottom, top, "box"),), ORIGIN, name="one-box")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_full_coverage_inside_the_box_with_a_reported_bound(seed):
    proxy = small_map(seed)
    c = Constraints(alpha_deg=60.0, z_min=25.0, z_max=35.0)
    plan = plan_optimal(proxy, c, time_limit=10.0)
    report = plan_coverage(proxy, plan, c.alpha_deg)
    assert report.percent == 100.0 and report.faces_seen == report.faces_total > 0
    assert c.z_min <= plan.points[:, 2].min() and plan.points[:, 2].max() <= c.z_max
    s = plan.stats
    assert 0 < s["bound"] <= len(plan.points) == s["objective"]
    assert 0.0 <= s["gap"] == pytest.approx((len(plan.points) - s["bound"]) / len(plan.points))
    if plan.method == "milp-highs":
        assert s["gap"] == 0.0
    assert len(plan.points) <= len(plan_vwsga(proxy, c, variant="vwsga+").points)


def test_one_box_needs_one_or_two_viewpoints_proven():
    proxy = box_map()
    c = Constraints(alpha_deg=90.0, z_min=20.0, z_max=30.0)
    plan = plan_optimal(proxy, c)
    assert 1 <= len(plan.points) <= 2 and plan.method == "milp-highs" and plan.stats["gap"] == 0.0
    assert plan_coverage(proxy, plan, c.alpha_deg).percent == 100.0


def test_greedy_answer_when_the_milp_has_no_time_is_still_full_coverage():
    proxy = small_map(4)
    c = Constraints(alpha_deg=40.0, z_min=25.0, z_max=30.0)
    plan = plan_optimal(proxy, c, time_limit=0.01)
    assert plan.method == "greedy-local"
    assert plan_coverage(proxy, plan, c.alpha_deg).percent == 100.0
    assert plan.stats["bound"] <= len(plan.points) and plan.stats["gap"] >= 0.0


def test_far_fewer_waypoints_than_vwsga_plus_in_a_tight_window():
    proxy = small_map(5)
    c = Constraints(alpha_deg=40.0, z_min=25.0, z_max=30.0)
    plus = plan_vwsga(proxy, c, variant="vwsga+")
    plan = plan_optimal(proxy, c, time_limit=20.0)
    assert len(plan.points) <= 0.25 * len(plus.points)
    assert plan.stats["vwsga_plus_viewpoints"] == len(plus.points)
    assert plan_coverage(proxy, plan, c.alpha_deg).percent == 100.0


def test_altitude_weight_prefers_lower_viewpoints():
    proxy = box_map()
    c = Constraints(alpha_deg=90.0, z_min=20.0, z_max=30.0)
    low = plan_optimal(proxy, c, altitude_weight=5.0)
    assert low.points[:, 2].mean() <= plan_optimal(proxy, c).points[:, 2].mean()
    assert plan_coverage(proxy, low, c.alpha_deg).percent == 100.0 and low.stats["bound"] <= low.stats["objective"]


def test_a_face_no_candidate_can_see_is_refused_by_name():
    # A vertical 6 m wall 10 m tall under a 13 m ceiling and a 30 deg cone: its top
    # corners need a viewpoint within 0.8 m of both, 6 m apart.
    ring = np.array([[7, 7], [13, 7], [13, 13], [7, 13]], float)
    wall = Polyhedron(np.column_stack([ring, np.zeros(4)]), np.column_stack([ring, np.full(4, 10.0)]), "block")
    proxy = ProxyMap(np.array([[0, 0], [20, 0], [20, 20], [0, 20]], float), (wall,), ORIGIN)
    c = Constraints(alpha_deg=30.0, z_min=12.0, z_max=40.0, ceiling_agl=13.0)
    with pytest.raises(PlanError, match=r"no candidate viewpoint in \[12, 13\] m sees block side piece"):
        plan_optimal(proxy, c)


def test_registry_and_pipeline_dispatch():
    assert "optimal" in NAMES and {"vwsga", "vwsga+", "lawn30"} <= set(NAMES)
    proxy = small_map(1)
    c = Constraints(alpha_deg=60.0, z_min=25.0, z_max=35.0)
    result = plan_mission(proxy, c, "optimal", launch_xy=(-2.0, -2.0), options={"time_limit": 5.0})
    assert result.viewpoints.algorithm == "optimal" and result.coverage.percent == 100.0
    assert result.mission.meta["viewpoint_stats"]["bound"] <= result.mission.n
    with pytest.raises(ProxyError, match="vwsga\\+ does not take the option\\(s\\) time_limit"):
        plan_viewpoints("vwsga+", proxy, c, time_limit=5.0)
    with pytest.raises(ProxyError, match="unknown algorithm 'best'.*optimal"):
        plan_mission(proxy, c, "best")


def test_cli_plans_optimal_end_to_end(tmp_path):
    out = tmp_path / "opt.plan"
    args = [sys.executable, "-m", "flighttest.cli", "plan", "--generate", "montecarlo:3", "--algorithm", "optimal",
            "--alpha", "60", "--z-min", "25", "--z-max", "55", "--time-limit", "10", "--launch=-2,-2",
            "--out", str(out), "--rule", "seed", "--json"]   # the seed's rule: robust is tests/test_robust_planning.py's
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["algorithm"] == "optimal" and summary["coverage"]["percent"] == 100.0
    meta = json.loads(out.read_text())["flighttest"]["meta"]
    stats = meta["viewpoint_stats"]
    assert meta["algorithm"] == "optimal" and stats["bound"] <= len(summary["waypoints"]) and stats["gap"] >= 0
    bad = subprocess.run(args[:-5] + ["--time-limit", "-1", "--out", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 2 and "--time-limit must be a positive" in bad.stderr
    other = [a.replace("optimal", "vwsga+") for a in args]
    foreign = subprocess.run(other, capture_output=True, text=True, timeout=300)
    assert foreign.returncode == 2 and "--time-limit applies to optimal only, not to vwsga+" in foreign.stderr


SCENARIO = """\
name = "opt"
[map]
source = "montecarlo"
seed = 3
[[flights]]
label = "fewest"
algorithm = "{algorithm}"
alpha_deg = 60
z_min = 25
z_max = 55
"""


def test_scenario_file_accepts_optimal_and_plans_it():
    scenario = loads_scenario(SCENARIO.format(algorithm="optimal"))
    spec = scenario.flights[0]
    assert spec.algorithm == "optimal"
    proxy = monte_carlo_map(3)
    result = plan_mission(proxy, spec.constraints(proxy), spec.planned_algorithm, launch_xy=(-2.0, -2.0))
    assert result.coverage.percent == 100.0 and result.viewpoints.method.startswith(("milp", "greedy"))
    with pytest.raises(ScenarioFileError, match="optimal"):
        loads_scenario(SCENARIO.format(algorithm="optimum"))


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 10_000), alpha=st.sampled_from([40.0, 60.0]), dz=st.sampled_from([8.0, 20.0]))
def test_property_full_coverage_never_more_than_vwsga_plus_never_outside_the_box(seed, alpha, dz):
    proxy = small_map(seed)
    c = Constraints(alpha_deg=alpha, z_min=25.0, z_max=25.0 + dz)
    plan = plan_optimal(proxy, c, time_limit=5.0, grid_m=2.0)
    assert plan_coverage(proxy, plan, alpha).percent == 100.0
    assert len(plan.points) <= plan.stats["vwsga_plus_viewpoints"]
    assert c.z_min <= plan.points[:, 2].min() and plan.points[:, 2].max() <= c.z_max
    assert 0.0 <= plan.stats["gap"] and (plan.method != "milp-highs" or plan.stats["gap"] == 0.0)


def test_an_optimal_mission_flies_on_the_embedded_sitl(tmp_path):
    """Plan with `flighttest plan --algorithm optimal`, fly it through MAVSDK on the
    embedded simulator, and read the recording back: every waypoint reached."""
    plan, mcap, map_file = tmp_path / "opt.plan", tmp_path / "opt.mcap", tmp_path / "map.json"
    cli = [sys.executable, "-m", "flighttest.cli"]
    subprocess.run(cli + ["plan", "--generate", "montecarlo:3", "--algorithm", "optimal", "--alpha", "60",
                          "--z-min", "25", "--z-max", "55", "--launch=-2,-2", "--save-map", str(map_file),
                          "--out", str(plan)], check=True, capture_output=True, timeout=300)
    flown = subprocess.run(cli + ["fly", str(plan), "--map", str(map_file), "--speedup", "30", "--out", str(mcap)],
                           capture_output=True, text=True, timeout=600)
    assert flown.returncode == 0, flown.stdout + flown.stderr
    recording = read_recording(mcap)
    mission = read_plan(plan)
    assert recording.metadata["outcome"]["status"] == "completed"
    assert recording.metadata["flight"]["algorithm"] == "optimal"
    assert f"{mission.n} of {mission.n}" in flown.stdout


def test_scenario_file_sets_optimal_options_and_refuses_unknown_ones_by_name():
    text = SCENARIO.format(algorithm="optimal") + "options = { time_limit = 5, route_weight = 1, altitude_weight = 0.5 }\n"
    spec = loads_scenario(text).flights[0]
    assert dict(spec.options) == {"time_limit": 5.0, "route_weight": 1.0, "altitude_weight": 0.5}
    proxy = monte_carlo_map(3)
    result = plan_mission(proxy, spec.constraints(proxy), spec.planned_algorithm, launch_xy=(-2.0, -2.0),
                          options=dict(spec.options))
    stats = result.viewpoints.stats
    assert (stats["time_limit_s"], stats["route_weight"], stats["altitude_weight"]) == (5.0, 1.0, 0.5)
    with pytest.raises(ScenarioFileError, match="time_limt.*allowed: altitude_weight, route_weight"):
        loads_scenario(SCENARIO.format(algorithm="optimal") + "options = { time_limt = 5 }\n")
    with pytest.raises(ScenarioFileError, match="vwsga\\+ takes no options"):
        loads_scenario(SCENARIO.format(algorithm="vwsga+") + "options = { time_limit = 5 }\n")
    with pytest.raises(ScenarioFileError, match="route_weight.*negative"):
        loads_scenario(SCENARIO.format(algorithm="optimal") + "options = { route_weight = -1 }\n")


@pytest.mark.parametrize("seed", [1, 4])
def test_large_cover_path_sees_everything_and_its_lp_bound_is_below_the_proven_optimum(seed, monkeypatch):
    # The path a forest's cover takes (HiGHS's heuristics beside the interior-point LP),
    # forced on a Sec. 4.2 map whose optimum the MILP proves.
    from planner.viewpoints import cover_problem

    proxy, c = monte_carlo_map(seed), Constraints(alpha_deg=60, z_min=25, z_max=35)
    whole = plan_optimal(proxy, c, time_limit=60)
    assert whole.method == "milp-highs" and whole.stats["gap"] == 0.0
    monkeypatch.setattr(cover_problem, "EXACT_MAX_NONZEROS", 0)
    large = plan_optimal(proxy, c, time_limit=60)
    assert large.method in ("milp-highs-heuristic", "greedy-local")
    assert plan_coverage(proxy, large, c.alpha_deg).percent == 100.0
    assert 0 < large.stats["lp_bound"] <= large.stats["bound"] <= len(whole.points) <= len(large.points)
    assert large.stats["gap"] >= 0.0


def test_route_weight_keeps_the_count_and_shortens_the_tour():
    from planner.route.route import route_length, sequence

    start = np.array([-2.0, -2.0, 25.0])
    plain_m = weighted_m = 0.0
    for seed in (1, 2, 3):
        proxy, c = small_map(seed), Constraints(alpha_deg=40, z_min=25, z_max=30)
        plain = plan_optimal(proxy, c, time_limit=30)
        weighted = plan_optimal(proxy, c, time_limit=30, route_weight=1.0)
        assert len(weighted.points) == len(plain.points) or plain.method != "milp-highs"
        assert plan_coverage(proxy, weighted, c.alpha_deg).percent == 100.0
        assert weighted.stats["bound"] <= len(weighted.points)
        plain_m += route_length(plain.points, sequence(plain.points, start), start)
        weighted_m += route_length(weighted.points, sequence(weighted.points, start), start)
    assert weighted_m < plain_m
    with pytest.raises(PlanError, match="route_weight"):
        plan_optimal(small_map(1), Constraints(alpha_deg=40, z_min=25, z_max=30), route_weight=-1.0)


def test_never_more_viewpoints_than_vwsga_plus_even_from_a_poor_solver_answer(monkeypatch):
    # A solver answer that takes every candidate: VWSGA+'s own viewpoints (a cover too) stand instead.
    from planner.viewpoints import cover_problem, optimal

    def every_candidate(problem, **_):
        picked = np.arange(problem.matrix.shape[1])
        return cover_problem.CoverSolution(picked, float(problem.cost.sum()), 1.0, "greedy-local", None, 0.0)

    monkeypatch.setattr(optimal, "solve_cover", every_candidate)
    proxy, c = monte_carlo_map(2), Constraints(alpha_deg=60, z_min=25, z_max=35)
    plan = plan_optimal(proxy, c)
    assert plan.method == "vwsga+-vertices"
    assert len(plan.points) <= plan.stats["vwsga_plus_viewpoints"] and plan.stats["bound"] <= len(plan.points)
    assert plan_coverage(proxy, plan, c.alpha_deg).percent == 100.0


def test_where_vwsga_plus_cannot_plan_optimal_says_it_builds_on_it():
    from planner.geometry.proxy import ProxyError

    with pytest.raises(ProxyError, match=r"^VWSGA\+: a viewpoint needs .* \(optimal sees the faces VWSGA\+ plans for, "
                                         r"so it needs what VWSGA\+ needs\)$"):
        plan_optimal(monte_carlo_map(2), Constraints(alpha_deg=40, z_min=25, z_max=30), top_faces=True)
