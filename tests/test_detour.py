"""Every leg inside the geofence and lateral detours round trees (planner/route/detour.py,
planner/mission/saferoute.py): shortest paths in a region, concave areas whose route cuts the
notch, a tree too tall to climb over, a way that is closed, and `flighttest plan` on a
concave area whose .plan legs stay inside the .plan's own geoFence polygon."""
import json
import subprocess
import sys

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from planner.constraints import Constraints
from planner.geometry.clearance import path_clearance
from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
from planner.geometry.validation import validate_map
from planner.maps.generators import monte_carlo_map
from planner.maps.mapfile import save_map
from planner.mission.missionbuild import fence_polygon
from planner.mission.missionfile import MissionError, read_plan
from planner.mission.saferoute import FlightPath, make_clear
from planner.pipeline import plan_mission
from planner.route.detour import farthest_outside, inner_fence, lift, shortest_path

ORIGIN = GeoOrigin(47.0, -121.0, 100.0)
# A U: two 20 m arms joined along the south, the notch between them 20 m wide, 30 m deep.
U = np.array([[0, 0], [60, 0], [60, 40], [40, 40], [40, 10], [20, 10], [20, 40], [0, 40]], float)


def box(x0, y0, x1, y1, h, name):
    ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    return Polyhedron(np.array([[x, y, 0.0] for x, y in ring]), np.array([[x, y, h] for x, y in ring]), name)


def u_map(*trees):
    return validate_map(ProxyMap(U, tuple(trees), ORIGIN, name="u"))


U_TREES = u_map(box(5, 20, 10, 25, 15, "pine"), box(48, 22, 53, 27, 18, "fir"))


def flown_xy(path: FlightPath) -> np.ndarray:
    return path.vertices()[:, :2]


def mission_xy(mission) -> np.ndarray:
    """The flown polyline in xy of a mission read back: launch, waypoints, launch (rtl)."""
    launch = np.array(mission.meta["launch_xy"], float)
    wps = [[w.x, w.y] for w in mission.waypoints]
    return np.array([launch, *wps, *([launch] if mission.end == "rtl" else [])], float)


# ----------------------------------------------------------------------------- shortest paths

def test_shortest_path_bends_at_the_notch_corners():
    region = Polygon(U)
    route = shortest_path(region, (10, 30), (50, 30))
    assert np.allclose(route, [[10, 30], [20, 10], [40, 10], [50, 30]])
    assert farthest_outside(region, route) == 0.0
    # A straight line where one fits; an end outside first goes to the nearest point.
    assert np.allclose(shortest_path(region, (5, 5), (55, 5)), [[5, 5], [55, 5]])
    assert np.allclose(shortest_path(region, (-3, 5), (5, 5)), [[-3, 5], [0, 5], [5, 5]])


def test_shortest_path_is_none_between_parts_that_do_not_connect():
    two = Polygon(U).difference(Polygon([(-1, 3), (61, 3), (61, 6), (-1, 6)]))
    assert two.geom_type == "MultiPolygon"
    assert shortest_path(two, (10, 1), (10, 30)) is None
    assert shortest_path(two, (10, 30), (50, 30)) is not None


@pytest.mark.parametrize("seed", range(4))
def test_pruned_graph_finds_the_same_length_as_every_vertex_to_every_vertex(seed):
    """The ellipse and the tangency rule only drop edges no shortest path uses: the
    length equals that of the full visibility graph over all the region's vertices."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from shapely import covers, linestrings, prepare
    from shapely.geometry import Point
    rng = np.random.default_rng(seed)
    region = Polygon(U).buffer(5, join_style=2)
    a, b = Point(10, 35), Point(50, 35)     # one in each arm of the U
    for _ in range(12):
        disc = Point(rng.uniform(-3, 63, 2)).buffer(rng.uniform(1.5, 4), quad_segs=2)
        if not (disc.buffer(0.5).covers(a) or disc.buffer(0.5).covers(b)):
            region = region.difference(disc)
    region = next(g for g in getattr(region, "geoms", [region]) if g.covers(a))
    route = shortest_path(region, (a.x, a.y), (b.x, b.y))
    assert route is not None and len(route) > 2 and covers(region.buffer(1e-6), linestrings(route))
    rings = [region.exterior, *region.interiors]
    nodes = np.vstack([[a.x, a.y], [b.x, b.y], *[np.asarray(r.coords)[:-1] for r in rings]])
    i, j = np.triu_indices(len(nodes), k=1)
    tolerant = region.buffer(1e-6)
    prepare(tolerant)
    ok = covers(tolerant, linestrings(np.stack([nodes[i], nodes[j]], axis=1)))
    w = np.hypot(*(nodes[j[ok]] - nodes[i[ok]]).T)
    full = dijkstra(coo_matrix((w, (i[ok], j[ok])), shape=(len(nodes),) * 2).tocsr(), directed=False, indices=0)[1]
    assert np.sum(np.hypot(*np.diff(route, axis=0).T)) == pytest.approx(full, abs=1e-6)


def test_lift_runs_altitude_with_the_distance_flown():
    xyz = lift(np.array([[0, 0], [3, 4], [3, 14]], float), 10.0, 40.0)
    assert np.allclose(xyz[:, 2], [10.0, 20.0, 40.0])


def test_inner_fence_keeps_its_corners():
    inner = inner_fence(fence_polygon(U_TREES, (-2.0, -2.0)))
    assert inner.covers(Polygon(U)) and not inner.covers(Polygon(U).buffer(4.5, join_style=2))


def test_a_fence_ring_that_runs_back_along_itself_stays_one_region_inside():
    # This launch's corridor meets the area's fence edge to edge, and the union's ring
    # doubles back along y = -5 (a spike), which a negative buffer takes for a wall.
    proxy, launch = monte_carlo_map(4), (25.95124252076714, -36.692906410831796)
    fence = fence_polygon(proxy, launch)
    clean = inner_fence(fence)
    assert clean.geom_type == "Polygon" and clean.covers(LineString([launch, (25.9, 30.0)]))
    result = plan_mission(proxy, Constraints(60.0, 30.0, 40.0), "lawn70", launch_xy=launch)
    assert result.stats["clearance"]["outside_fence_m"] < 1e-9


# ----------------------------------------------------------------------------- the route

def test_a_leg_across_the_notch_is_kept_inside_the_fence():
    fence = fence_polygon(U_TREES, (-2.0, -2.0))
    path = FlightPath(np.array([-2.0, -2.0]), 30.0, np.array([[10.0, 30.0, 30.0], [50.0, 35.0, 40.0]]),
                      np.array([0, 1]), "land")
    assert farthest_outside(Polygon(fence), flown_xy(path)) > 4.0       # the straight leg cuts the notch
    fixed, report = make_clear(path, U_TREES, 3.0, cap=122.0, cap_name="the ceiling", fence=fence)
    assert farthest_outside(Polygon(fence), flown_xy(fixed)) == 0.0
    # ... by the area's own notch corners, so the fence's 5 m are left for the autopilot
    assert farthest_outside(Polygon(U), fixed.vertices()[2:, :2]) < 1e-6
    transit = fixed.waypoints[fixed.source < 0]
    assert np.allclose(transit[:, :2], [[20, 10], [40, 10]])
    assert np.all(np.diff(fixed.waypoints[:, 2]) > 0)                  # climbing 30 -> 40 m along the way
    assert fixed.detour_m and fixed.detour_m[0] > 20.0
    assert any("keeps it inside the geofence" in note for note in fixed.repairs)
    assert report.min_m >= 3.0 - 1e-6


def test_the_rtl_return_gets_transit_waypoints_so_the_straight_return_is_inside():
    fence = fence_polygon(U_TREES, (10.0, 35.0))
    path = FlightPath(np.array([10.0, 35.0]), 25.0, np.array([[10.0, 30.0, 25.0], [50.0, 35.0, 28.0]]),
                      np.array([0, 1]), "rtl")
    fixed, _ = make_clear(path, U_TREES, 3.0, cap=122.0, cap_name="the ceiling", fence=fence)
    assert fixed.leg_kind(fixed.k + 1) == "return"
    last = int(np.flatnonzero(fixed.source == 1)[0])
    after = fixed.waypoints[last + 1:]
    assert len(after) >= 1 and np.all(fixed.source[last + 1:] < 0) and np.allclose(after[:, 2], 28.0)
    assert farthest_outside(Polygon(fence), flown_xy(fixed)) == 0.0


@pytest.mark.parametrize("algorithm, extra", [("vwsga+", {}), ("vwsga", {}), ("lawn70", {"transect_angle_deg": 90})])
def test_plans_on_a_concave_area_keep_every_leg_inside_the_fence(algorithm, extra):
    result = plan_mission(U_TREES, Constraints(46.0, 10.0, 40.0), algorithm, launch_xy=(-2.0, -2.0), **extra)
    mission, c = result.mission, result.stats["clearance"]
    fence = geodetic_to_enu(ORIGIN, np.array([[lat, lon, ORIGIN.ground_amsl_m] for lat, lon in mission.fence]))
    xy = mission_xy(mission)
    assert farthest_outside(Polygon(fence[:, :2]), xy) < 1e-2 and c["outside_fence_m"] < 1e-9
    assert c["detours"] >= 1 and c["detour_added_m"] > 0 and c["transit_waypoints"]
    assert c["min_m"] >= 3.0 - 1e-6 and mission.meta["clearance"]["outside_fence_m"] == c["outside_fence_m"]
    # Without the detour waypoints the viewpoint order does cut the notch (by how much
    # depends on the tour the solver found: 0.3 m on VWSGA's since the export check).
    viewpoints = np.array([[w.x, w.y] for w, s in zip(mission.waypoints, _sources(result)) if s >= 0])
    straight = np.vstack([xy[:1], viewpoints, xy[-1:]])
    assert farthest_outside(Polygon(fence[:, :2]), straight) > 0.05


def _sources(result):
    """Which waypoints are viewpoints (>= 0) or transit (-1), from the summary."""
    transit = set(result.stats["clearance"]["transit_waypoints"])
    return [-1 if i in transit else i for i in range(result.mission.n)]


# ----------------------------------------------------------------------------- round a tree

def test_a_tree_too_tall_to_climb_over_within_z_max_is_flown_round():
    tall = u_map(box(8, 18, 12, 22, 30, "sequoia"))
    path = FlightPath(np.array([-2.0, -2.0]), 20.0, np.array([[10.0, 5.0, 20.0], [10.0, 35.0, 26.0]]),
                      np.array([0, 1]), "rtl")
    fixed, report = make_clear(path, tall, 3.0, cap=31.0, cap_name="z_max")
    assert report.min_m >= 3.0 - 1e-6
    assert fixed.waypoints[:, 2].max() <= 31.0
    transit = fixed.waypoints[fixed.source < 0]
    assert len(transit) >= 2 and np.all(np.abs(transit[:, 0] - 10.0) > 5.0)   # beside the tree, not over it
    assert any("flies round polyhedron 0 ('sequoia')" in note for note in fixed.repairs)
    dense = np.vstack([LineString(fixed.vertices()[i:i + 2]).interpolate(t, normalized=True).coords
                       for i in range(len(fixed.vertices()) - 1) for t in np.linspace(0, 1, 50)])
    assert path_clearance(dense, tall, horizon=3.0).min_m >= 3.0 - 1e-6


def test_an_rtl_return_through_a_tree_too_tall_to_climb_over_flies_round_it_at_the_return_altitude():
    # (In plan_mission a VWSGA viewpoint sits at every such tree's base and is refused
    # first; the detour serves the legs between viewpoints and the return.)
    tall = u_map(box(8, 18, 12, 22, 30, "sequoia"))
    path = FlightPath(np.array([10.0, 5.0]), 20.0, np.array([[25.0, 30.0, 26.0], [10.0, 35.0, 26.0]]),
                      np.array([0, 1]), "rtl")
    fixed, report = make_clear(path, tall, 3.0, cap=31.0, cap_name="z_max")
    assert report.min_m >= 3.0 - 1e-6 and list(fixed.source[:2]) == [0, 1] and fixed.k >= 3
    assert np.all(fixed.source[2:] < 0) and np.allclose(fixed.waypoints[2:, 2], 26.0)
    assert any(note.startswith("the RTL return") and "flies round polyhedron 0 ('sequoia')" in note
               for note in fixed.repairs)


def test_a_closed_way_is_refused_naming_the_leg_and_the_tree():
    wall = validate_map(ProxyMap(np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float),
                                 (box(1, 18, 39, 22, 20, "wall"),), ORIGIN, name="walled"))
    path = FlightPath(np.array([-2.0, -2.0]), 10.0, np.array([[20.0, 10.0, 10.0], [20.0, 30.0, 10.0]]),
                      np.array([0, 1]), "land")
    with pytest.raises(MissionError, match=r"the leg from waypoint 1 \(20.00, 10.00, 10.00 m AGL\) to waypoint 2 "
                                           r"\(20.00, 30.00, 10.00 m AGL\) enters polyhedron 0 \('wall'\); flying "
                                           r"over it needs 25.00 m AGL, above z_max \(21 m AGL\), and no detour "
                                           r"inside the geofence .* keeps 5 m from .* closed by polyhedron 0 "
                                           r"\('wall'\)"):
        make_clear(path, wall, 5.0, cap=21.0, cap_name="z_max")


# ----------------------------------------------------------------------------- end to end

def test_flighttest_plan_on_a_concave_area_writes_legs_inside_its_geofence(tmp_path):
    map_file, out = tmp_path / "u.json", tmp_path / "u.plan"
    save_map(U_TREES, map_file)
    proc = subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", str(map_file), "--algorithm", "lawn70",
                           "--alpha", "46", "--z-min", "10", "--z-max", "40", "--transect-angle", "90",
                           "--launch=-2,-2", "--out", str(out), "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    mission = read_plan(out)
    origin = GeoOrigin(*mission.meta["origin"])
    fence = geodetic_to_enu(origin, np.array([[lat, lon, origin.ground_amsl_m] for lat, lon in mission.fence]))
    lla = np.array([[w.lat_deg, w.lon_deg, w.alt_amsl_m] for w in mission.waypoints])
    launch = geodetic_to_enu(origin, np.array([[mission.launch_lat_deg, mission.launch_lon_deg,
                                                mission.launch_amsl_m]]))[:, :2]
    xy = np.vstack([launch, geodetic_to_enu(origin, lla)[:, :2], launch])
    assert len(fence) >= 8 and farthest_outside(Polygon(fence[:, :2]), xy) < 1e-2
    assert summary["clearance"]["outside_fence_m"] < 1e-9 and summary["clearance"]["detours"] >= 1
    proc = subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", str(map_file), "--algorithm", "lawn70",
                           "--alpha", "46", "--z-min", "10", "--z-max", "40", "--transect-angle", "90",
                           "--launch=-2,-2", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "geofence: farthest outside 0.00 m" in proc.stdout, proc.stdout


# ----------------------------------------------------------------------------- flown

@pytest.mark.slow
async def test_a_detoured_mission_flown_on_the_embedded_sitl_stays_inside_its_fence(tmp_path):
    """The autopilot flies the detour waypoints (no waypoint is skipped) and its recorded
    track, corners cut at the acceptance radius included, never leaves the fence."""
    from flighttest.backends import sitl
    from flighttest.flight import fly_mission
    from flighttest.recorder import read_recording
    planned = plan_mission(U_TREES, Constraints(46.0, 10.0, 40.0), "vwsga", launch_xy=(-2.0, -2.0))
    mission = planned.mission
    assert planned.stats["clearance"]["detours"] >= 1
    out = tmp_path / "u.mcap"
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=30.0) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=30.0)
    assert result.status == "completed", result.reason
    assert result.waypoints_reached == mission.n
    fixes = read_recording(out).topic("/vehicle/global_position")
    track = geodetic_to_enu(ORIGIN, np.array([[f["lat_deg"], f["lon_deg"], f["alt_amsl_m"]] for f in fixes]))
    fence = geodetic_to_enu(ORIGIN, np.array([[lat, lon, ORIGIN.ground_amsl_m] for lat, lon in mission.fence]))
    assert len(track) > 100
    outside = shapely.distance(Polygon(fence[:, :2]), shapely.points(track[:, :2]))
    assert outside.max() == 0.0, f"the track leaves the fence by {outside.max():.2f} m"
