"""Terrain: true ground altitudes from LiDAR, heights above the terrain in missions,
the ceiling along every leg, and the refusal of clouds whose ground altitude is unknown."""
from __future__ import annotations

import dataclasses
import json

import laspy
import numpy as np
import pytest
from pyproj import CRS

from planner.constraints import Constraints
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap
from planner.geometry.terrain import Terrain, agl_along, follow_terrain, height_at, highest_ground_along
from planner.maps.lidar.build import proxy_from_canopy, proxy_from_file
from planner.maps.lidar.chm import canopy_from_raster
from planner.maps.lidar.errors import LidarError, UnknownGroundError
from planner.maps.lidar.raster import raster
from planner.maps.lidar.samples import sample_dir
from planner.maps.mapfile import dumps_map, load_map, loads_map, save_map
from planner.mission.mission import Mission, Waypoint
from planner.mission.missionbuild import mission_from_waypoints
from planner.mission.missionfile import MissionError, check_mission
from planner.pipeline import plan_mission
from planner.plan import ViewpointPlan

UTM33 = CRS.from_epsg(32633)
X0, Y0, SIZE = 500_000.0, 5_200_000.0, 60.0
TREES = [(15.0, 15.0, 14.0, 3.0), (40.0, 20.0, 18.0, 3.5), (20.0, 42.0, 12.0, 3.0), (45.0, 45.0, 16.0, 3.0)]
SLOPE = 0.25   # the synthetic ground rises 0.25 m per metre east: 10 m over 40 m
ORIGIN = GeoOrigin(46.0, 7.0, 500.0)


def write_cloud(path, ground, *, classify=True, density=12.0, seed=2):
    """A 60 x 60 m plot in UTM 33N: round crowns over `ground(x, y)` (m), 20 % of the
    returns through to the ground (class 2 when `classify`, else all class 1)."""
    rng = np.random.default_rng(seed)
    n = int(density * SIZE * SIZE)
    x, y = rng.uniform(0, SIZE, n), rng.uniform(0, SIZE, n)
    h = np.zeros(n)
    for tx, ty, height, radius in TREES:
        r = np.hypot(x - tx, y - ty) / radius
        h = np.where(r < 1, np.maximum(h, height * np.sqrt(np.clip(1 - r ** 2, 0, 1))), h)
    h = np.where(rng.random(n) < 0.2, 0.0, h)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales, header.offsets = [0.01, 0.01, 0.01], [X0, Y0, 0.0]
    header.add_crs(UTM33)
    las = laspy.LasData(header)
    las.x, las.y, las.z = X0 + x, Y0 + y, ground(x, y) + h + rng.normal(0, 0.03, n)
    las.classification = (np.where(h < 0.3, 2, 5) if classify else np.ones(n)).astype(np.uint8)
    las.write(path)
    return path


@pytest.fixture(scope="module")
def sloped(tmp_path_factory):
    return write_cloud(tmp_path_factory.mktemp("las") / "slope.las", lambda x, y: 420.0 + SLOPE * x)


@pytest.fixture(scope="module")
def normalised(tmp_path_factory):
    return write_cloud(tmp_path_factory.mktemp("las") / "normalised.las", lambda x, y: np.zeros_like(x))


def plane(x0=-10.0, y0=-10.0, cell=2.0, shape=(41, 41), base=300.0, east=0.25, north=0.0):
    rows, cols = shape
    gx, gy = np.meshgrid(x0 + cell * np.arange(cols), y0 + cell * np.arange(rows))
    return Terrain(x0, y0, cell, base + east * gx + north * gy)


# ---------------------------------------------------------------- terrain queries

def test_bilinear_height_is_exact_on_a_plane_and_held_beyond_the_grid():
    t = plane(base=300.0, east=0.25, north=-0.1)
    xy = np.array([[0.0, 0.0], [13.3, 7.7], [69.9, 69.9]])
    assert np.allclose(height_at(t, xy), 300.0 + 0.25 * xy[:, 0] - 0.1 * xy[:, 1])
    # beyond the east edge (x = 70) the edge nodes' height is held
    assert height_at(t, [[500.0, 0.0]])[0] == pytest.approx(300.0 + 0.25 * 70.0)
    top, where = highest_ground_along(t, [0.0, 0.0], [40.0, 0.0])
    assert top == pytest.approx(310.0) and where == pytest.approx([40.0, 0.0])


def test_agl_along_a_leg_over_a_valley_and_following_the_terrain():
    valley = plane(east=0.0)
    gx = valley.x0 + valley.cell_m * np.arange(valley.shape[1])
    heights = 300.0 - 40.0 * np.clip(1 - np.abs(gx - 30.0) / 20.0, 0, None)   # 40 m deep at x = 30
    valley = Terrain(valley.x0, valley.y0, valley.cell_m, np.tile(heights, (valley.shape[0], 1)))
    t, xy, agl = agl_along(valley, [0.0, 0.0, 350.0], [60.0, 0.0, 350.0])
    assert agl.max() == pytest.approx(90.0) and xy[np.argmax(agl)] == pytest.approx([30.0, 0.0])
    assert agl[0] == pytest.approx(50.0) and agl[-1] == pytest.approx(50.0)
    points, added = follow_terrain(valley, [[0.0, 0.0, 50.0], [60.0, 0.0, 50.0]])
    assert added.sum() >= 1 and not added[0] and not added[-1]
    for a, b in zip(points[:-1], points[1:]):   # every leg now keeps 50 m +- 0.5 m above the ground
        ga, gb = height_at(valley, [a[:2], b[:2]])
        _, _, agl = agl_along(valley, [*a[:2], ga + a[2]], [*b[:2], gb + b[2]])
        assert np.abs(agl - 50.0).max() <= 0.5 + 1e-9


# ---------------------------------------------------------------- refusal of unknown ground

def test_normalised_cloud_is_refused_without_a_ground_altitude(normalised):
    with pytest.raises(UnknownGroundError, match=r"ground returns have median -?0\.\d\d m.*height-normalised.*"
                       r"--ground-amsl M or --origin LAT,LON,ALT or --dtm FILE"):
        proxy_from_file(normalised)


def test_unclassified_normalised_cloud_is_refused_too(tmp_path):
    path = write_cloud(tmp_path / "raw.las", lambda x, y: np.zeros_like(x), classify=False)
    with pytest.raises(UnknownGroundError, match="morphological filter.*height-normalised"):
        proxy_from_file(path)


def test_normalised_cloud_with_a_ground_altitude_stands_there(normalised):
    result = proxy_from_file(normalised, ground_amsl=2100.0)
    proxy = result.proxy
    assert proxy.origin.ground_amsl_m == 2100.0 and proxy.terrain is None
    assert proxy.meta["ground_amsl_from"] == "--ground-amsl"
    assert len(proxy.polyhedra) == len(TREES)
    again = proxy_from_file(normalised, origin=(proxy.origin.lat_deg, proxy.origin.lon_deg, 1500.0)).proxy
    assert again.origin.ground_amsl_m == 1500.0 and again.meta["ground_amsl_from"] == "--origin's ALT"
    with pytest.raises(LidarError, match="give one"):
        proxy_from_file(normalised, origin=(proxy.origin.lat_deg, proxy.origin.lon_deg, 1500.0), ground_amsl=2100.0)
    with pytest.raises(LidarError, match="--ground-amsl 1e\\+06 is outside"):
        proxy_from_file(normalised, ground_amsl=1e6)


def test_normalised_cloud_with_its_dtm_file_gets_the_terrain(normalised, tmp_path):
    """A normalised cloud and the DTM it was normalised by (a GeoTIFF on another grid):
    the map's terrain is the DTM's."""
    import tifffile

    dtm = tmp_path / "dtm.tif"
    cols, rows = np.meshgrid(np.arange(70) + 0.5, np.arange(70) + 0.5)
    values = (600.0 + 0.2 * (cols - 5)).astype(np.float32)          # 1 m pixels from X0 - 5, Y0 + 65
    tifffile.imwrite(dtm, values, extratags=[
        (33550, "d", 3, (1.0, 1.0, 0.0)), (33922, "d", 6, (0.0, 0.0, 0.0, X0 - 5.0, Y0 + 65.0, 0.0)),
        (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32633))])
    proxy = proxy_from_file(normalised, dtm=dtm).proxy
    assert proxy.origin.ground_amsl_m == pytest.approx(600.0, abs=0.2)
    assert proxy.terrain is not None and proxy.terrain.relief_m == pytest.approx(0.2 * 60, abs=1.0)
    assert height_at(proxy.terrain, [[40.0, 10.0]])[0] == pytest.approx(608.0, abs=0.3)
    with pytest.raises(LidarError, match="does not cover"):
        far = tmp_path / "far.tif"
        tifffile.imwrite(far, values, extratags=[
            (33550, "d", 3, (1.0, 1.0, 0.0)), (33922, "d", 6, (0.0, 0.0, 0.0, X0 + 500.0, Y0 + 65.0, 0.0)),
            (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32633))])
        proxy_from_file(normalised, dtm=far)


def test_chm_raster_without_elevation_is_refused():
    chm = np.zeros((80, 80))
    chm[20:30, 20:30] = 15.0
    canopy = canopy_from_raster(raster(chm, (500_100, 0.5, 0, 5_200_040, 0, -0.5), crs=32633))
    with pytest.raises(UnknownGroundError, match="canopy height model without a DTM has no elevation"):
        proxy_from_canopy(canopy)
    proxy = proxy_from_canopy(canopy, ground_amsl=250.0).proxy
    assert proxy.origin.ground_amsl_m == 250.0 and proxy.terrain is None


# ---------------------------------------------------------------- sloped cloud -> terrain -> missions

def test_sloped_cloud_gives_a_terrain_that_missions_follow(sloped, tmp_path):
    result = proxy_from_file(sloped)
    proxy = result.proxy
    t = proxy.terrain
    assert t is not None and t.relief_m == pytest.approx(SLOPE * SIZE, abs=1.0)
    assert proxy.origin.ground_amsl_m == pytest.approx(420.0, abs=0.3)
    assert "the DTM at the origin" in proxy.meta["ground_amsl_from"]
    assert proxy.epsilon < 1.0   # what the grid misses of the DTM, not the 15 m of relief
    # polyhedra stand on the terrain: z is the crown height above it
    assert sorted(round(p.z_max) for p in proxy.polyhedra) == pytest.approx(sorted(h for *_, h, _ in TREES), abs=1)
    save_map(proxy, tmp_path / "m.json")
    again = load_map(tmp_path / "m.json")
    assert np.array_equal(again.terrain.heights_amsl, t.heights_amsl) and again.terrain.cell_m == t.cell_m
    # two waypoints 40 m apart east at equal z: the ground rises 10 m between them
    points = np.array([[10.0, 30.0, 50.0], [50.0, 30.0, 50.0]])
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    mission = mission_from_waypoints(points, plan, again, Constraints(alpha_deg=46, z_min=30, z_max=80),
                                     launch_xy=(-2.0, -2.0))
    a, b = mission.waypoints
    assert b.alt_amsl_m - a.alt_amsl_m == pytest.approx(10.0, abs=0.3)
    assert a.alt_amsl_m == pytest.approx(420.0 + SLOPE * 10 + 50.0, abs=0.3)
    assert mission.launch_amsl_m == pytest.approx(float(height_at(t, [[-2.0, -2.0]])[0]))
    assert mission.meta["terrain"]["used"] is True
    flat = mission_from_waypoints(points, plan, ProxyMap(again.boundary, again.polyhedra, again.origin),
                                  Constraints(alpha_deg=46, z_min=30, z_max=80), launch_xy=(-2.0, -2.0))
    assert flat.waypoints[0].alt_amsl_m == flat.waypoints[1].alt_amsl_m and flat.meta["terrain"]["used"] is False


def test_a_given_ground_altitude_shifts_the_whole_terrain(sloped):
    """The cloud's heights in another vertical datum: --ground-amsl at the origin moves
    the terrain by the same offset, keeping its relief."""
    own = proxy_from_file(sloped).proxy
    given = proxy_from_file(sloped, ground_amsl=1000.0).proxy
    offset = 1000.0 - own.origin.ground_amsl_m
    assert given.meta["datum_offset_m"] == pytest.approx(offset, abs=0.01)
    xy = np.array([[5.0, 5.0], [30.0, 20.0], [55.0, 50.0]])
    assert height_at(given.terrain, xy) == pytest.approx(height_at(own.terrain, xy) + offset, abs=0.05)
    assert given.terrain.relief_m == pytest.approx(own.terrain.relief_m, abs=0.05)
    assert height_at(given.terrain, [[0.0, 0.0]])[0] == pytest.approx(1000.0, abs=0.05)


def test_planned_mission_over_the_slope_keeps_its_heights_above_the_terrain(sloped):
    proxy = proxy_from_file(sloped).proxy
    result = plan_mission(proxy, Constraints(alpha_deg=85, z_min=25, z_max=60), "lawn70", launch_xy=(-3.0, -3.0))
    mission = result.mission
    xy = np.array([[w.x, w.y] for w in mission.waypoints])
    agl = np.array([w.alt_amsl_m for w in mission.waypoints]) - height_at(proxy.terrain, xy)
    assert agl == pytest.approx(np.array([w.z for w in mission.waypoints]))
    amsl = np.array([w.alt_amsl_m for w in mission.waypoints])
    assert np.ptp(amsl) > 10.0      # the transects climb with the ground
    assert mission.meta["terrain"]["model"] == "grid"


# ---------------------------------------------------------------- the ceiling along legs

def valley_map():
    """A 100 x 20 m area whose ground falls 100 m into a valley at x = 50 m."""
    gx = -10.0 + 2.0 * np.arange(61)
    heights = 400.0 - 100.0 * np.clip(1 - np.abs(gx - 50.0) / 30.0, 0, None)
    terrain = Terrain(-10.0, -10.0, 2.0, np.tile(heights, (21, 1)))
    boundary = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 20.0], [0.0, 20.0]])
    return ProxyMap(boundary, (), GeoOrigin(46.0, 7.0, 400.0), terrain=terrain)


def test_ceiling_is_caught_along_a_leg_over_a_valley():
    proxy = valley_map()
    points = np.array([[5.0, 10.0, 100.0], [95.0, 10.0, 100.0]])   # both rims at 100 m AGL
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    mission = mission_from_waypoints(points, plan, proxy, Constraints(alpha_deg=46, z_min=30, z_max=110),
                                     launch_xy=(2.0, 2.0), end="land")
    with pytest.raises(MissionError, match=r"the leg from waypoint 1 to waypoint 2: 200\.00 m AGL at \(50\.0, 10\.0\) m, "
                       r"45\.0 m along it over ground at 300\.00 m AMSL, exceeds the ceiling of 122 m AGL"):
        check_mission(mission, ceiling_agl=122.0, origin=proxy.origin, terrain=proxy.terrain)
    # the same mission over flat ground has no such leg
    check_mission(mission, ceiling_agl=122.0, origin=proxy.origin)
    # plan_mission adds waypoints down into the valley: the flown path keeps 100 m AGL
    followed, added = follow_terrain(proxy.terrain, points)
    assert added.any()
    mission = mission_from_waypoints(followed, plan, proxy, Constraints(alpha_deg=46, z_min=30, z_max=110),
                                     launch_xy=(2.0, 2.0), end="land")
    assert check_mission(mission, ceiling_agl=122.0, origin=proxy.origin, terrain=proxy.terrain) is mission


def test_plan_mission_follows_the_valley_and_flies_an_rtl_return_over_it_as_waypoints():
    """A lawnmower transect across the valley at 100 m above the terrain: the planner adds
    waypoints at the valley's rims and floor, so no leg rises above the ceiling; an RTL
    return straight back at 500 m AMSL would pass 200 m above the floor (refused by the
    mission check), so the return is flown as waypoints to above the launch point."""
    proxy = valley_map()
    constraints = Constraints(alpha_deg=85, z_min=100, z_max=110)
    result = plan_mission(proxy, constraints, "lawn30", launch_xy=(-2.0, -2.0), end="land", transect_angle_deg=90)
    w = result.mission.waypoints
    assert [round(p.x) for p in w] == [0, 20, 50, 80, 100]
    assert [p.alt_amsl_m for p in w] == pytest.approx([500.0, 500.0, 400.0, 500.0, 500.0])
    for a, b in zip(w[:-1], w[1:]):
        _, _, agl = agl_along(proxy.terrain, [a.x, a.y, a.alt_amsl_m], [b.x, b.y, b.alt_amsl_m])
        assert np.abs(agl - 100.0).max() < 0.5
    straight = dataclasses.replace(result.mission, end="rtl")
    with pytest.raises(MissionError, match=r"the RTL return from waypoint 5 to above the launch point \(at 500\.00 m AMSL\): "
                       r"19\d\.\d\d m AGL .* exceeds the ceiling of 122 m AGL"):
        check_mission(straight, ceiling_agl=122.0, origin=proxy.origin, terrain=proxy.terrain)
    rtl = plan_mission(proxy, constraints, "lawn30", launch_xy=(-2.0, -2.0), end="rtl", transect_angle_deg=90).mission
    assert rtl.waypoints[:5] == w
    home = rtl.waypoints[-1]
    assert (home.x, home.y, home.z) == pytest.approx((-2.0, -2.0, 100.0))
    assert len(rtl.waypoints) > 6     # down into the valley and up again on the way back
    for a, b in zip(rtl.waypoints[4:-1], rtl.waypoints[5:]):
        _, _, agl = agl_along(proxy.terrain, [a.x, a.y, a.alt_amsl_m], [b.x, b.y, b.alt_amsl_m])
        assert np.abs(agl - 100.0).max() < 0.5
    assert check_mission(rtl, ceiling_agl=122.0, origin=proxy.origin, terrain=proxy.terrain) is rtl


def test_an_rtl_return_that_keeps_its_height_is_left_to_the_autopilot():
    """Over the tilted plane, a return that only rises above its height (downhill to the
    launch point) is safe as the autopilot flies it: no waypoints are added; uphill it
    would sink into the slope, and is flown as waypoints."""
    slope = plane(east=0.25)
    points = np.array([[60.0, 10.0, 30.0]])
    down, added = follow_terrain(slope, points, home_xy=(0.0, 10.0))
    assert not added.any() and len(down) == 1
    up, added = follow_terrain(slope, np.array([[0.0, 10.0, 30.0]]), home_xy=(60.0, 10.0))
    assert added.tolist() == [False, True]           # the plane is straight: one leg to above home
    assert up[-1] == pytest.approx([60.0, 10.0, 30.0])


def test_legs_at_the_ceiling_over_a_bowl_are_kept_under_it():
    """Waypoints at exactly 122 m AGL on the rims of a round bowl: within the 0.5 m
    tolerance a leg could still rise above the ceiling; follow_terrain also splits there."""
    gx, gy = np.meshgrid(-10.0 + 2.0 * np.arange(61), -10.0 + 2.0 * np.arange(21))
    bowl = Terrain(-10.0, -10.0, 2.0, 300.0 + 0.02 * (gx - 50.0) ** 2)   # 50 m deep at x = 50
    proxy = ProxyMap(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 20.0], [0.0, 20.0]]), (),
                     GeoOrigin(46.0, 7.0, 350.0), terrain=bowl)
    points = np.array([[0.0, 10.0, 122.0], [100.0, 10.0, 122.0]])
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    constraints = Constraints(alpha_deg=46, z_min=30, z_max=122)

    def mission(waypoints):
        return mission_from_waypoints(waypoints, plan, proxy, constraints, launch_xy=(0.0, 0.0), end="land")

    loose, _ = follow_terrain(bowl, points)
    with pytest.raises(MissionError, match="exceeds the ceiling of 122 m AGL"):
        check_mission(mission(loose), ceiling_agl=122.0, origin=proxy.origin, terrain=bowl)
    tight, added = follow_terrain(bowl, points, ceiling_agl=122.0)
    assert added.sum() < 200
    assert check_mission(mission(tight), ceiling_agl=122.0, origin=proxy.origin, terrain=bowl)


def test_a_leg_into_a_hill_is_refused():
    proxy = valley_map()
    hill = Terrain(proxy.terrain.x0, proxy.terrain.y0, proxy.terrain.cell_m,
                   800.0 - proxy.terrain.heights_amsl)        # a 100 m hill at x = 50 m
    proxy = ProxyMap(proxy.boundary, (), GeoOrigin(46.0, 7.0, 400.0), terrain=hill)
    points = np.array([[5.0, 10.0, 40.0], [95.0, 10.0, 40.0]])
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    mission = mission_from_waypoints(points, plan, proxy, Constraints(alpha_deg=46, z_min=30, z_max=110),
                                     launch_xy=(2.0, 2.0), end="land")
    with pytest.raises(MissionError, match=r"the leg from waypoint 1 to waypoint 2: 60\.00 m below the terrain"):
        check_mission(mission, origin=proxy.origin, terrain=proxy.terrain)


def test_takeoff_and_waypoints_are_judged_against_the_ground_below_them():
    proxy = valley_map()
    wp = Waypoint(x=50.0, y=10.0, z=130.0, lat_deg=0.0, lon_deg=0.0, alt_amsl_m=430.0)
    lat, lon, _ = enu_to_geodetic(proxy.origin, [[50.0, 10.0, 0.0]])[0]
    wp = dataclasses.replace(wp, lat_deg=float(lat), lon_deg=float(lon))
    # 430 m AMSL is 30 m above the flat ground at 400 m but 130 m above the valley floor
    mission = Mission(name="m", algorithm="hand", launch_lat_deg=46.0, launch_lon_deg=7.0, launch_amsl_m=400.0,
                      takeoff_alt_agl=10.0, waypoints=(wp,))
    check_mission(mission, origin=proxy.origin)
    with pytest.raises(MissionError, match=r"waypoint 1: altitude 130\.00 m AGL"):
        check_mission(mission, origin=proxy.origin, terrain=proxy.terrain)


# ---------------------------------------------------------------- the map file's terrain field

def terrain_doc():
    return {"format": "occlusion-proxy-map", "version": 1, "name": "slope",
            "origin": {"lat_deg": 46.0, "lon_deg": 7.0, "ground_amsl_m": 300.0},
            "boundary": [[0, 0], [40, 0], [40, 40], [0, 40]],
            "polyhedra": [{"name": "oak", "bottom": [[10, 10, 0], [16, 10, 0], [16, 16, 0], [10, 16, 0]],
                           "top": [[11, 11, 18], [15, 11, 18], [15, 15, 18], [11, 15, 18]]}],
            "terrain": {"x0_m": 0, "y0_m": 0, "cell_m": 20,
                        "heights_amsl_m": [[300, 305, 310], [301, 306, 311], [302, 307, 312]]}}


def test_map_terrain_round_trips():
    proxy = loads_map(json.dumps(terrain_doc()))
    assert proxy.terrain.shape == (3, 3) and height_at(proxy.terrain, [[20.0, 20.0]])[0] == 306.0
    again = loads_map(dumps_map(proxy))
    assert np.array_equal(again.terrain.heights_amsl, proxy.terrain.heights_amsl)
    assert (again.terrain.x0, again.terrain.y0, again.terrain.cell_m) == (0.0, 0.0, 20.0)
    doc = terrain_doc()
    del doc["terrain"]
    assert loads_map(json.dumps(doc)).terrain is None


@pytest.mark.parametrize("change, fragment", [
    (lambda t: t["heights_amsl_m"][1].__setitem__(2, "high"), "terrain.heights_amsl_m[1][2]: expected a number"),
    (lambda t: t["heights_amsl_m"][2].__setitem__(0, 1e5), "terrain.heights_amsl_m[2][0]: 100000 is outside"),
    (lambda t: t["heights_amsl_m"][1].pop(), "terrain.heights_amsl_m[1]: 2 heights, but row 0 has 3"),
    (lambda t: t.__setitem__("heights_amsl_m", [[300, 301, 302]]), "terrain.heights_amsl_m: need at least 2 rows"),
    (lambda t: t.__setitem__("heights_amsl_m", 300), "terrain.heights_amsl_m: expected a list of rows"),
    (lambda t: t.__setitem__("cell_m", 0), "terrain.cell_m: 0 is outside"),
    (lambda t: t.__setitem__("cell_m", 10), "terrain: the grid (x 0..20, y 0..20 m) does not cover the boundary"),
    (lambda t: t.__setitem__("x0_m", None), "terrain.x0_m: expected a number"),
    (lambda t: t.pop("y0_m"), "terrain.y0_m: missing"),
    (lambda t: t.__setitem__("slope", 1), "terrain: unknown field 'slope'"),
    (lambda t: t["heights_amsl_m"][0].__setitem__(0, 350), "the terrain at the origin (0, 0) is 350.00 m AMSL but "
                                                             "origin.ground_amsl_m is 300 m"),
])
def test_broken_terrain_field_is_refused_with_the_field_named(tmp_path, change, fragment):
    doc = terrain_doc()
    change(doc["terrain"])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ProxyError) as info:
        load_map(path)
    assert str(info.value).startswith(str(path)) and fragment in str(info.value)


def test_cli_refuses_then_accepts_a_normalised_cloud(normalised, tmp_path, capsys):
    from flighttest.cli import main

    out = tmp_path / "m.json"
    assert main(["proxy", str(normalised), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "height-normalised" in err and "--ground-amsl M" in err and not out.exists()
    assert main(["proxy", str(normalised), "--out", str(out), "--ground-amsl", "1234.5"]) == 0
    printed = capsys.readouterr().out
    assert "ground 1234.50 m AMSL (--ground-amsl)" in printed and "(the area's south-west corner)" in printed
    assert load_map(out).origin.ground_amsl_m == 1234.5


def test_photos_are_taken_at_viewpoints_not_at_terrain_waypoints(tmp_path, capsys):
    """Across the valley the lawnmower's two transect ends are its photo points; the
    three waypoints added to follow the terrain (rims and floor) and the RTL return's
    are flown without a still or a hold."""
    from flighttest.cli import main

    save_map(valley_map(), tmp_path / "valley.json")
    out = tmp_path / "v.plan"
    assert main(["plan", str(tmp_path / "valley.json"), "--algorithm", "lawn30", "--alpha", "85", "--z-min", "100",
                 "--z-max", "110", "--transect-angle", "90", "--launch=-2,-2", "--capture", "photo", "--hold", "3",
                 "--out", str(out)]) == 0
    assert "terrain waypoints (added to keep the heights above the terrain)" in capsys.readouterr().out
    from planner.mission.missionfile import read_plan

    w = read_plan(out).waypoints
    assert [round(p.x) for p in w[:5]] == [0, 20, 50, 80, 100] and len(w) > 5
    assert [(p.photo, p.hold_s) for p in w] == [(True, 3.0)] + [(False, 0.0)] * 3 + [(True, 3.0)] + \
        [(False, 0.0)] * (len(w) - 5)


def test_cli_prints_the_terrain_of_a_sloped_cloud(sloped, tmp_path, capsys):
    from flighttest.cli import main

    assert main(["proxy", str(sloped), "--out", str(tmp_path / "m.json")]) == 0
    printed = capsys.readouterr().out
    assert "(the DTM at the origin, from classified ground returns)" in printed
    assert "terrain: " in printed and "heights are above it" in printed


# ---------------------------------------------------------------- a real cloud with relief

SAMPLES = sample_dir()


@pytest.mark.skipif(SAMPLES is None, reason="LiDAR samples not found")
def test_bcts_4_keeps_its_50_m_of_relief_as_terrain():
    proxy = proxy_from_file(SAMPLES / "lasR_bcts_4.laz").proxy
    t = proxy.terrain
    assert t is not None and 45.0 < t.relief_m < 55.0   # ground 342..393 m (the samples' README)
    assert 340.0 < t.heights_amsl.min() and t.heights_amsl.max() < 395.0
    assert proxy.epsilon < 10.0
    points = np.array([[50.0, 50.0, 50.0], [50.0, 180.0, 50.0]])
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    mission = mission_from_waypoints(points, plan, proxy, Constraints(alpha_deg=46, z_min=30, z_max=80))
    rise = height_at(t, points[1:, :2])[0] - height_at(t, points[:1, :2])[0]
    assert abs(rise) > 5.0
    assert mission.waypoints[1].alt_amsl_m - mission.waypoints[0].alt_amsl_m == pytest.approx(rise)


def test_a_polyhedron_map_without_terrain_behaves_as_before():
    oak = Polyhedron(np.array([[10, 10, 0], [16, 10, 0], [16, 16, 0], [10, 16, 0]], float),
                     np.array([[11, 11, 18], [15, 11, 18], [15, 15, 18], [11, 15, 18]], float), "oak")
    proxy = ProxyMap(np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float), (oak,), ORIGIN)
    points = np.array([[5.0, 30.0, 40.0], [35.0, 30.0, 42.0]])
    plan = ViewpointPlan(algorithm="hand", points=points, method="hand")
    mission = mission_from_waypoints(points, plan, proxy, Constraints(alpha_deg=46, z_min=30, z_max=80))
    assert [w.alt_amsl_m for w in mission.waypoints] == [540.0, 542.0] and mission.launch_amsl_m == 500.0


def test_the_plan_figure_over_a_terrain_shows_true_altitudes():
    """Over the valley the profile is in AMSL: the terrain under the route (down to the
    300 m floor), the route as flown (100 m above it) and z_min above the terrain."""
    from matplotlib.figure import Figure

    from planner.mission.plan_figure import _terrain_profile, route_xyz

    proxy = valley_map()
    constraints = Constraints(alpha_deg=85, z_min=100, z_max=110)
    mission = plan_mission(proxy, constraints, "lawn30", launch_xy=(-2.0, -2.0), transect_angle_deg=90).mission
    route = route_xyz(mission, proxy.origin)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route[:, :2], axis=0).T))])
    side = Figure().subplots()
    _terrain_profile(side, proxy, mission, constraints, route, along)
    assert side.get_ylabel() == "altitude (m AMSL)"
    lines = {line.get_label(): line for line in side.get_lines()}
    flown = lines["route"].get_ydata()
    assert flown[0] == mission.launch_amsl_m and min(flown[2:-2]) == pytest.approx(400.0)   # 100 m over the floor
    assert flown[-2] == flown[-3]   # the RTL's return at the last altitude AMSL
    floor = lines["z_min 100 m"].get_ydata() - 100.0
    assert floor.min() == pytest.approx(300.0, abs=2.0) and floor.max() == pytest.approx(400.0, abs=2.0)
