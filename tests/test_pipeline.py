"""plan_mission: every algorithm end to end on generated maps, checked and re-readable."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from planner.constraints import Constraints
from planner.geometry.proxy import ProxyError
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map, voronoi_map
from planner.mission.missionfile import MissionError, read_plan, read_wpl, write_plan, write_wpl
from planner.pipeline import ALGORITHMS, flight_length, plan_mission
from planner.route.route import route_length

C = Constraints(alpha_deg=40.0, z_min=30.0, z_max=40.0, ceiling_agl=math.inf)


@pytest.fixture(scope="module")
def results():
    proxy = monte_carlo_map(3)
    return {a: plan_mission(proxy, C, a) for a in ALGORITHMS}


def test_every_algorithm_plans_and_re_reads(results, tmp_path):
    for algorithm, result in results.items():
        mission = result.mission
        assert mission.n == len(result.viewpoints.points) > 0
        assert mission.meta["constraints"]["alpha_deg"] == 40.0 and mission.meta["map"] == "monte-carlo-3"
        write_plan(mission, tmp_path / f"{algorithm}.plan")
        assert read_plan(tmp_path / f"{algorithm}.plan") == mission
        assert result.route_length_m == pytest.approx(flight_length(mission))
        assert result.route_length_m > 2 * C.z_min


def test_coverage_ordering_like_table_4_1(results):
    pct = {a: r.coverage.percent for a, r in results.items()}
    assert pct["vwsga"] == pct["vwsga+"] == 100.0
    assert pct["lawn30"] <= pct["lawn70"] <= pct["vwsga-capped"] <= 100.0


def test_altitude_boxes(results):
    for algorithm in ("vwsga+", "vwsga-capped", "lawn30", "lawn70"):
        z = [w.z for w in results[algorithm].mission.waypoints]
        assert C.z_min - 1e-9 <= min(z) and max(z) <= C.z_max + 1e-9
    assert all(w.alt_amsl_m == pytest.approx(130.0 + w.z) for w in results["vwsga"].mission.waypoints)


def test_route_solvers_and_launch():
    proxy = voronoi_map(2)
    fast = plan_mission(proxy, C, "vwsga+", launch_xy=(20.0, 22.0))
    slow = plan_mission(proxy, C, "vwsga+", launch_xy=(20.0, 22.0), solver="2-opt")
    assert fast.solver == "ils" and slow.solver == "2-opt"
    start = np.array([20.0, 22.0, C.z_min])

    def open_route(result):   # what the solvers minimise: launch -> every viewpoint (no RTL leg)
        xyz = np.array([[w.x, w.y, w.z] for w in result.mission.waypoints])
        return route_length(xyz, np.arange(len(xyz)), start)

    assert open_route(fast) <= open_route(slow) * (1 + 1e-6)
    assert fast.mission.meta["launch_xy"] == [20.0, 22.0]


def test_lawnmower_entered_from_the_end_nearer_launch():
    proxy = monte_carlo_map(1)
    near_origin = plan_mission(proxy, C, "lawn70").mission.waypoints
    far_corner = plan_mission(proxy, C, "lawn70", launch_xy=(45.0, 45.0)).mission.waypoints
    assert math.hypot(near_origin[0].x, near_origin[0].y) < math.hypot(near_origin[-1].x, near_origin[-1].y)
    assert [(w.x, w.y) for w in far_corner] == [(w.x, w.y) for w in near_origin][::-1]


def test_ceiling_is_enforced():
    with pytest.raises(MissionError, match=r"waypoint \d+: altitude .* exceeds the ceiling of 35 m AGL .*; VWSGA's "
                       r"altitudes are unbounded \(Sec\. 3\.1\): vwsga-capped or vwsga\+ keep within --z-max"):
        plan_mission(monte_carlo_map(3), Constraints(40.0, 30.0, 40.0, ceiling_agl=35.0), "vwsga")


@pytest.mark.parametrize("algorithm, kwargs, fragment", [
    ("astar", {}, "unknown algorithm"),
    ("vwsga", {"overlap": 0.5}, "overlap applies to the lawnmowers"),
    ("vwsga+", {}, "d_hat"),
])
def test_bad_requests(algorithm, kwargs, fragment):
    low = Constraints(alpha_deg=40.0, z_min=10.0, z_max=20.0)
    with pytest.raises(ProxyError, match=fragment):
        plan_mission(monte_carlo_map(3), low if fragment == "d_hat" else C, algorithm, **kwargs)


def test_overlap_override_and_transect_angle():
    proxy = monte_carlo_map(4)
    base = plan_mission(proxy, C, "lawn30")
    denser = plan_mission(proxy, C, "lawn30", overlap=0.5, transect_angle_deg=90.0)
    assert denser.viewpoints.stats["overlap"] == 0.5 and denser.viewpoints.stats["angle_deg"] == 90.0
    assert denser.mission.n >= base.mission.n
    ys = np.array([w.y for w in denser.mission.waypoints])
    assert np.allclose(ys[0::2], ys[1::2])   # east-west transects: each keeps its northing


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 5000), voronoi=st.booleans(), algorithm=st.sampled_from(ALGORITHMS),
       alpha=st.sampled_from([40.0, 60.0]), dz=st.sampled_from([10.0, 20.0, 30.0]))
def test_missions_from_random_maps_re_read(tmp_path_factory, seed, voronoi, algorithm, alpha, dz):
    proxy = (voronoi_map if voronoi else monte_carlo_map)(seed)
    constraints = Constraints(alpha_deg=alpha, z_min=26.0, z_max=26.0 + dz, ceiling_agl=math.inf)
    mission = plan_mission(proxy, constraints, algorithm, launch_xy=CLEAR_LAUNCH_XY).mission
    folder = tmp_path_factory.mktemp("p")
    write_plan(mission, folder / "m.plan")
    write_wpl(mission, folder / "m.waypoints")
    assert read_plan(folder / "m.plan") == mission
    again = read_wpl(folder / "m.waypoints")
    assert [(w.lat_deg, w.lon_deg, w.alt_amsl_m, w.yaw_deg) for w in again.waypoints] == [
        (w.lat_deg, w.lon_deg, w.alt_amsl_m, w.yaw_deg) for w in mission.waypoints]
