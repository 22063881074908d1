"""Clearance between the flown path and the polyhedra: the exact distance, and the
planner's repairs and refusals (planner/geometry/clearance.py, planner/mission/saferoute.py)."""
import math

import numpy as np
import pytest

from planner.geometry.clearance import (inside, nearest_clear_xy, path_clearance, point_clearance,
                                        segment_triangle_distance, solids_of)
from planner.constraints import Constraints
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
from planner.geometry.validation import validate_map
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map
from planner.mission.missionfile import MissionError, plan_document
from planner.mission.saferoute import FlightPath, make_clear
from planner.pipeline import plan_mission

ORIGIN = GeoOrigin(47.0, -121.0, 100.0)


def box(x0, y0, x1, y1, h, name="", inset=0.0):
    bottom = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    top = np.array([[x0 + inset, y0 + inset, h], [x1 - inset, y0 + inset, h],
                    [x1 - inset, y1 - inset, h], [x0 + inset, y1 - inset, h]], float)
    return Polyhedron(bottom, top, name)


def area(*polys, size=40.0):
    return validate_map(ProxyMap(np.array([[0, 0], [size, 0], [size, size], [0, size]], float), tuple(polys), ORIGIN,
                                 name="test"))


ONE_TREE = area(box(10, 10, 14, 14, 20, "oak"))


# ----------------------------------------------------------------------------- geometry

@pytest.mark.parametrize("a, b, expected", [
    ((0, 12, 23), (30, 12, 23), 3.0),            # level over the top, 3 m above it
    ((0, 12, 5), (30, 12, 5), 0.0),              # through the trunk
    ((8, 0, 5), (8, 30, 5), 2.0),                # beside it, 2 m west of its west face
    ((7, 7, 0), (7, 7, 40), math.hypot(3, 3)),   # a vertical climb off its south-west corner
    ((0, 0, 24), (9, 9, 24), math.hypot(1, 1, 4)),   # ends short of the top corner (10, 10, 20)
    ((12, 12, 25), (12, 12, 30), 5.0),           # vertical, above the top
])
def test_segment_distance_to_a_prism_is_exact(a, b, expected):
    report = path_clearance(np.array([a, b], float), ONE_TREE, horizon=10.0)
    assert report.min_m == pytest.approx(expected, abs=1e-9)
    assert report.leg == 0 and report.polyhedron == 0


def test_distance_matches_dense_sampling_on_a_frustum():
    proxy = area(box(10, 10, 16, 15, 18, "frustum", inset=1.5))
    solids = solids_of(proxy)
    rng = np.random.default_rng(4)

    def sampled_distance(points):   # nearest surface triangle, 0 inside
        m = len(solids.tri)
        p = np.repeat(points, m, axis=0)
        d = segment_triangle_distance(p, p, np.tile(solids.tri, (len(points), 1, 1))).reshape(len(points), m)
        return np.where(inside(points, proxy) >= 0, 0.0, d.min(axis=1)).min()

    for _ in range(25):
        a, b = rng.uniform([0, 0, 0], [26, 26, 26], (2, 3))
        exact = path_clearance(np.array([a, b]), proxy, horizon=50.0).min_m
        sampled = sampled_distance(a + np.linspace(0, 1, 801)[:, None] * (b - a))
        assert exact <= sampled + 1e-9
        assert sampled - exact < 0.05 * max(1.0, np.linalg.norm(b - a) / 10)


def test_minimum_is_exact_beyond_the_horizon_and_inf_without_polyhedra():
    far = path_clearance(np.array([[30.0, 30.0, 5.0], [35.0, 30.0, 5.0]]), ONE_TREE, horizon=1.0)
    assert far.min_m == pytest.approx(math.hypot(16, 16))
    assert not len(far.violations(3.0))
    empty = path_clearance(np.array([[0, 0, 0], [1, 1, 1.0]]), area())
    assert empty.min_m == math.inf and empty.leg is None


def test_penetration_depth_and_inside():
    report = path_clearance(np.array([[0, 12, 17.5], [30, 12, 17.5]]), ONE_TREE)
    assert report.min_m == 0.0 and report.depth_m == pytest.approx(2.5)
    assert inside(np.array([[12, 12, 10.0], [12, 12, 21.0], [5, 5, 1.0]]), ONE_TREE).tolist() == [0, -1, -1]
    assert point_clearance(np.array([[12, 12, 10.0]]), ONE_TREE)[0][0] == 0.0


def test_nearest_clear_spot_keeps_the_margin():
    spot = nearest_clear_xy(ONE_TREE, (12.0, 12.0), 3.0)
    d, _ = point_clearance(np.array([[spot[0], spot[1], 0.0]]), ONE_TREE, horizon=5.0)
    assert 3.0 <= d[0] < 3.01
    assert nearest_clear_xy(area(box(1, 1, 39, 39, 10)), (20.0, 20.0), 3.0) is None


# ----------------------------------------------------------------------------- refusals

def test_launch_inside_a_tree_is_refused():
    c = Constraints(46.0, 25.0, 40.0)
    with pytest.raises(MissionError, match=r"launch point \(12.00, 12.00\) is inside polyhedron 0 \('oak'\)"):
        plan_mission(ONE_TREE, c, "vwsga", launch_xy=(12.0, 12.0))


def test_launch_too_near_a_tree_is_refused_with_a_clear_alternative():
    c = Constraints(46.0, 25.0, 40.0)
    with pytest.raises(MissionError, match=r"is 1.00 m from polyhedron 0 \('oak'\), inside the 3 m clearance.*"
                                           r"nearest clear launch point is \(7.00, 12.00\)"):
        plan_mission(ONE_TREE, c, "lawn70", launch_xy=(9.0, 12.0))
    result = plan_mission(ONE_TREE, c, "lawn70", launch_xy=(7.0, 12.0))
    assert result.clearance.min_m >= 3.0 - 1e-6
    # the margin is the user's: 0.5 m lets the same launch point through
    assert plan_mission(ONE_TREE, Constraints(46.0, 25.0, 40.0, clearance=0.5), "lawn70",
                        launch_xy=(9.0, 12.0)).clearance.min_m >= 0.5


def test_low_lawnmower_refused_when_flying_over_would_break_the_ceiling():
    c = Constraints(46.0, 10.0, 40.0, ceiling_agl=22.0)
    with pytest.raises(MissionError, match=r"lawn70 mission refused: the leg from waypoint \d+ .* polyhedron 0 "
                                           r"\('oak'\).*needs 23.00 m AGL, above the ceiling \(22 m AGL\)"):
        plan_mission(ONE_TREE, c, "lawn70")


def test_climb_over_above_the_cap_flies_round_the_tree_instead():
    path = FlightPath(np.array([0.0, 0.0]), 10.0, np.array([[5.0, 12.0, 10.0], [30.0, 12.0, 10.0]]),
                      np.array([0, 1]), "rtl")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=21.0, cap_name="z_max")   # over it needs 23 m
    assert report.min_m >= 3.0 - 1e-6 and fixed.waypoints[:, 2].max() <= 21.0
    assert list(fixed.source[[0, -1]]) == [0, 1] and np.all(fixed.source[1:-1] < 0) and fixed.k >= 3
    assert fixed.repairs == (f"the leg from waypoint 1 (5.00, 12.00, 10.00 m AGL) to waypoint 2 (30.00, 12.00, "
                             f"10.00 m AGL) flies round polyhedron 0 ('oak'): {fixed.k - 2} transit waypoints, "
                             f"{fixed.detour_m[0]:.2f} m longer",)


def test_landing_refused_when_no_spot_is_clear():
    crowded = area(box(2, 2, 38, 38, 10, "canopy"))
    path = FlightPath(np.array([-3.0, -3.0]), 30.0, np.array([[20.0, 20.0, 30.0]]), np.array([0]), "land")
    with pytest.raises(MissionError, match=r"landing descent at waypoint 1 .* enters polyhedron 0 \('canopy'\), "
                                           r"and no spot inside the boundary is 3 m clear"):
        make_clear(path, crowded, 3.0, cap=122.0, cap_name="the ceiling")


def test_waypoint_raise_refused_above_z_max():
    path = FlightPath(np.array([0.0, 0.0]), 10.0, np.array([[12.0, 12.0, 21.0]]), np.array([0]), "rtl")
    with pytest.raises(MissionError, match=r"waypoint 1 at \(12.00, 12.00, 21.00 m AGL\) is 1.00 m from polyhedron "
                                           r"0 \('oak'\).*needs 23.00 m AGL, above z_max \(22 m AGL\)"):
        make_clear(path, ONE_TREE, 3.0, cap=22.0, cap_name="z_max")


# ----------------------------------------------------------------------------- repairs

def test_low_z_min_lawnmower_is_raised_above_the_tallest_tree():
    proxy = monte_carlo_map(1)   # trees up to 23.2 m
    result = plan_mission(proxy, Constraints(46.0, 10.0, 40.0), "lawn70", launch_xy=CLEAR_LAUNCH_XY)
    assert all(w.z == pytest.approx(proxy.z_top + 3.0) for w in result.mission.waypoints)
    assert result.mission.takeoff_alt_agl == pytest.approx(proxy.z_top + 3.0)
    assert result.viewpoints.stats["altitude_m"] == pytest.approx(proxy.z_top + 3.0)
    assert result.clearance.min_m >= 3.0 - 1e-6
    notes = result.stats["clearance"]["repairs"]
    assert len(notes) == 1 and notes[0].startswith("lawnmower altitude raised from 10 to 26.15 m AGL")


def test_leg_through_a_tree_climbs_over_it():
    path = FlightPath(np.array([0.0, 0.0]), 10.0, np.array([[5.0, 12.0, 10.0], [30.0, 12.0, 10.0]]),
                      np.array([0, 1]), "rtl")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=122.0, cap_name="the ceiling")
    assert report.min_m >= 3.0 - 1e-6
    assert fixed.source.tolist() == [0, -1, -1, 1]            # viewpoints kept, two transit waypoints between
    assert fixed.waypoints[1].tolist() == [5.0, 12.0, 23.0] and fixed.waypoints[2].tolist() == [30.0, 12.0, 23.0]
    assert "climbs over polyhedron 0 ('oak') at 23.00 m AGL" in fixed.repairs[0]


def test_takeoff_leg_through_a_tree_raises_the_takeoff_altitude():
    path = FlightPath(np.array([5.0, 12.0]), 10.0, np.array([[30.0, 12.0, 30.0]]), np.array([0]), "rtl")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=122.0, cap_name="the ceiling")
    assert fixed.takeoff_alt == pytest.approx(23.0) and fixed.k == 1
    assert report.min_m >= 3.0 - 1e-6


def test_rtl_return_through_a_tree_climbs_first():
    path = FlightPath(np.array([5.0, 12.0]), 25.0, np.array([[30.0, 12.0, 25.0], [30.0, 12.5, 12.0]]),
                      np.array([0, 1]), "rtl")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=122.0, cap_name="the ceiling")
    assert fixed.waypoints[-1].tolist() == [30.0, 12.5, 23.0] and fixed.source[-1] == -1
    assert report.min_m >= 3.0 - 1e-6


def test_waypoint_near_a_tree_is_raised_just_enough():
    path = FlightPath(np.array([15.0, 30.0]), 25.0, np.array([[15.0, 12.0, 20.0]]), np.array([0]), "rtl")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=122.0, cap_name="the ceiling")
    # 1 m east of the top edge: sqrt(3^2 - 1^2) = 2.83 m above the top is 3 m from it
    assert fixed.source.tolist() == [0]
    assert fixed.waypoints[0, 2] == pytest.approx(20.0 + math.sqrt(8.0), abs=2e-3)
    assert report.min_m >= 3.0 - 1e-6


def test_landing_on_a_tree_is_moved_to_the_nearest_clear_spot():
    path = FlightPath(np.array([0.0, 0.0]), 30.0, np.array([[30.0, 30.0, 30.0], [10.0, 10.0, 30.0]]),
                      np.array([0, 1]), "land")
    fixed, report = make_clear(path, ONE_TREE, 3.0, cap=122.0, cap_name="the ceiling")
    assert fixed.k == 3 and fixed.source.tolist() == [0, 1, -1]
    x, y, z = fixed.waypoints[-1]
    assert z == 30.0 and math.hypot(x - 10.0, y - 10.0) == pytest.approx(3.0, abs=0.01)
    assert report.min_m >= 3.0 - 1e-6
    assert fixed.repairs[0].startswith("landing moved from above waypoint 2 (10.00, 10.00)")


def test_vwsga_land_missions_keep_the_clearance_and_land_clear():
    """Table 4.1's altitudes: VWSGA's route ends over a tree's base corner on these maps."""
    c = Constraints(40.0, 25.0, 30.0, ceiling_agl=math.inf)
    moved = 0
    for seed in (8, 9, 11, 13):
        result = plan_mission(monte_carlo_map(seed), c, "vwsga", end="land")
        info = result.stats["clearance"]
        assert info["min_m"] >= 3.0 - 1e-6
        moved += any(n.startswith("landing moved") for n in info["repairs"])
        last = result.mission.waypoints[-1]
        d, _ = point_clearance(np.array([[last.x, last.y, 0.0]]), validate_map(monte_carlo_map(seed)))
        assert d[0] >= 3.0 - 1e-6
        assert result.coverage.percent == 100.0
    assert moved == 4


def test_clearance_reported_in_the_mission_metadata():
    result = plan_mission(monte_carlo_map(2), Constraints(46.0, 30.0, 45.0), "vwsga+")
    meta = plan_document(result.mission)["flighttest"]["meta"]
    assert meta["clearance"]["margin_m"] == 3.0
    assert meta["clearance"]["min_m"] == pytest.approx(result.clearance.min_m) and meta["clearance"]["min_m"] >= 3.0
    assert "polyhedron" in meta["clearance"]["polyhedron"]
    assert meta["constraints"]["clearance"] == 3.0
