"""The public LiDAR samples (../shared/data/lidar, or $FLIGHTTEST_LIDAR_DIR) become maps
that validate and that VWSGA+ plans on with full coverage; the CLI does the same.

MixedConifer, Megaplot and pycrown_POINTS are height-normalised (ground near 0 m) and
pycrown_CHM.tif has no elevation: they are refused unless a ground altitude is given,
and these tests give an assumed one (GROUND_AMSL_M, not the sites' surveyed altitude)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from shapely.geometry import Polygon

from planner.constraints import Constraints
from planner.geometry.validation import validate_map
from planner.maps.lidar.build import proxy_from_file
from planner.maps.lidar.errors import EmptyAreaError, UnknownGroundError
from planner.maps.lidar.raster import read_geotiff
from planner.maps.lidar.samples import ENV, sample_dir
from planner.maps.lidar.segmentation import SegmentParams
from planner.maps.mapfile import load_map
from planner.pipeline import plan_mission

SAMPLES = sample_dir()
pytestmark = pytest.mark.skipif(
    SAMPLES is None, reason=f"LiDAR samples not found: set {ENV} or provide ../shared/data/lidar")


GROUND_AMSL_M = 2000.0   # assumed for the normalised samples (their files do not say)


def sample(name):
    return SAMPLES / name


@pytest.fixture(scope="module")
def conifer():
    return proxy_from_file(sample("lidR_MixedConifer.laz"), ground_amsl=GROUND_AMSL_M)


@pytest.mark.parametrize("name, detected", [
    ("lidR_MixedConifer.laz", "ground returns have median 0.0"),
    ("lidR_Megaplot.laz", "ground returns have median 0.00 m"),
    ("pycrown_POINTS.laz", "ground returns have median 0.0"),
    ("pycrown_CHM.tif", "a canopy height model without a DTM has no elevation"),
])
def test_samples_without_a_ground_altitude_are_refused(name, detected):
    with pytest.raises(UnknownGroundError) as info:
        proxy_from_file(sample(name))
    message = str(info.value)
    assert message.startswith(name) and detected in message
    assert "give --ground-amsl M or --origin LAT,LON,ALT or --dtm FILE" in message


@pytest.mark.parametrize("name, low, high", [("lidR_Topography.laz", 785.0, 820.0),
                                             ("lasR_bcts_1.laz", 320.0, 340.0)])
def test_samples_with_real_elevation_stand_on_their_terrain(name, low, high):
    proxy = proxy_from_file(sample(name)).proxy
    assert low < proxy.origin.ground_amsl_m < high
    assert proxy.terrain is not None and low < proxy.terrain.heights_amsl.min() < proxy.terrain.heights_amsl.max() < high
    assert "the DTM at the origin" in proxy.meta["ground_amsl_from"]


def test_mixed_conifer_cloud_gives_a_valid_map(conifer):
    proxy = conifer.proxy
    assert validate_map(proxy) is proxy
    # README: 130 trees by a 5 m local-maximum count, 205 labelled by lidR; touching
    # crowns are merged into clumps, so fewer polyhedra than trees, but many of them
    assert 50 <= len(proxy.polyhedra) <= 205
    heights = [p.z_max for p in proxy.polyhedra]
    assert max(heights) == pytest.approx(32.0, abs=0.2)  # the CHM maximum of the README
    assert min(heights) >= 2.0
    assert 0.3 < conifer.cover < 0.9
    # a 90 x 90 m plot, normalised heights: almost no relief, flat at the given altitude
    assert Polygon(proxy.boundary).area == pytest.approx(90 * 90, rel=0.02)
    assert proxy.epsilon < 0.5 and proxy.origin.ground_amsl_m == GROUND_AMSL_M and proxy.terrain is None
    assert (proxy.origin.lat_deg, proxy.origin.lon_deg) == pytest.approx((34.4577, -111.2040), abs=1e-3)
    assert conifer.canopy.ground == "classified" and conifer.points == 37_657


@pytest.mark.parametrize("shape", ["box", "contour"])
def test_polyhedra_hold_most_of_lidrs_segmented_trees(shape):
    """MixedConifer labels 205 trees (lidR's segmentation, extra-bytes treeID): the apex
    (highest point) of at least 80 % of those 10 m or taller lies in a polyhedron."""
    import laspy
    from pyproj import Transformer
    from shapely.geometry import Point

    from planner.geometry.geodesy import geodetic_to_enu

    las = laspy.read(sample("lidR_MixedConifer.laz"))
    tree_id = np.asarray(las.treeID)
    labelled = tree_id < 1e300  # DBL_MAX marks points of no tree
    x, y, z, ids = (np.asarray(a)[labelled] for a in (las.x, las.y, las.z, tree_id))
    order = np.lexsort((z, ids))
    last = np.r_[ids[order][1:] != ids[order][:-1], True]
    apex = np.column_stack([x, y, z])[order][last]
    assert len(apex) == 205
    tall = apex[apex[:, 2] >= 10]
    proxy = proxy_from_file(sample("lidR_MixedConifer.laz"), params=SegmentParams(shape=shape),
                            ground_amsl=GROUND_AMSL_M).proxy
    lon, lat = Transformer.from_crs(26912, 4326, always_xy=True).transform(tall[:, 0], tall[:, 1])
    local = geodetic_to_enu(proxy.origin, np.column_stack([lat, lon, np.full(len(tall), proxy.origin.ground_amsl_m)]))
    bottoms = [Polygon(p.bottom[:, :2]).buffer(0.5) for p in proxy.polyhedra]
    held = [any(b.contains(Point(q[:2])) for b in bottoms) for q in local]
    assert np.mean(held) >= 0.8


def test_vwsga_plus_plans_on_the_conifer_map(conifer):
    # The corner (0, 0) stands 2.55 m from a crown: the crew launches 2 m outside it.
    result = plan_mission(conifer.proxy, Constraints(alpha_deg=85, z_min=40, z_max=80), "vwsga+",
                          launch_xy=(-2.0, -2.0))
    assert result.coverage.percent == pytest.approx(100.0)
    z = result.viewpoints.points[:, 2]
    assert z.min() >= 40 - 1e-6 and z.max() <= 80 + 1e-6
    assert result.mission.n > 10 and result.route_length_m > 200


def test_contour_shape_on_the_conifer_cloud():
    result = proxy_from_file(sample("lidR_MixedConifer.laz"), params=SegmentParams(shape="contour"),
                             ground_amsl=GROUND_AMSL_M)
    proxy = result.proxy
    assert validate_map(proxy) is proxy
    assert any(p.n > 4 for p in proxy.polyhedra)  # real outlines, not boxes
    assert result.cover < 0.6  # outlines hug the crowns closer than boxes do


def test_pycrown_chm_raster_with_its_dtm():
    result = proxy_from_file(sample("pycrown_CHM.tif"), dtm=sample("pycrown_DTM.tif"))
    proxy = result.proxy
    chm = read_geotiff(sample("pycrown_CHM.tif"))
    assert chm.shape == (195, 278) and chm.pixel_m == (1.0, 1.0)
    assert validate_map(proxy) is proxy and result.canopy.ground == "given"
    assert 100 <= len(proxy.polyhedra) <= 400
    assert proxy.z_top == pytest.approx(float(chm.values.max()), abs=0.5)
    # the DTM gives the ground altitude at the south-west corner and its 211 m of
    # relief become the map's terrain
    dtm = read_geotiff(sample("pycrown_DTM.tif")).values
    assert proxy.origin.ground_amsl_m == pytest.approx(float(dtm[-1, 0]), abs=0.01)
    assert proxy.terrain is not None
    assert proxy.terrain.heights_amsl.min() == pytest.approx(float(dtm.min()), abs=2.0)
    assert proxy.terrain.heights_amsl.max() == pytest.approx(float(dtm.max()), abs=2.0)
    assert proxy.meta["dtm_range_m"] == pytest.approx([float(dtm.min()), float(dtm.max())])


def test_pycrown_normalised_cloud_with_its_dtm():
    """POINTS.laz is normalised; DTM.tif (455..666 m) is the ground it was normalised by."""
    proxy = proxy_from_file(sample("pycrown_POINTS.laz"), dtm=sample("pycrown_DTM.tif"), resolution=1.0).proxy
    dtm = read_geotiff(sample("pycrown_DTM.tif")).values
    assert proxy.meta["ground"] == "given" and proxy.terrain is not None
    assert proxy.terrain.relief_m == pytest.approx(float(dtm.max() - dtm.min()), abs=5.0)


def test_pycrown_chm_raster_cropped_to_an_area():
    x0, y0, x1, y1 = read_geotiff(sample("pycrown_CHM.tif")).extent
    area = (x0 + 50, y0 + 50, x0 + 150, y0 + 130)
    proxy = proxy_from_file(sample("pycrown_CHM.tif"), area=area, ground_amsl=GROUND_AMSL_M).proxy
    assert Polygon(proxy.boundary).area == pytest.approx(100 * 80, rel=0.03)
    with pytest.raises(EmptyAreaError, match="no raster cells"):
        proxy_from_file(sample("pycrown_CHM.tif"), area=(0, 0, 10, 10), ground_amsl=GROUND_AMSL_M)


def test_pycrown_chm_agrees_with_the_chm_from_its_point_cloud():
    """Our CHM from POINTS.laz at 1 m against pycrown's own CHM.tif: same grid size, and
    the two canopy maps agree on where the canopy stands."""
    from planner.maps.lidar.chm import canopy_model
    from planner.maps.lidar.pointcloud import read_cloud

    ours = canopy_model(read_cloud(sample("pycrown_POINTS.laz")), resolution=1.0).chm.values
    theirs = read_geotiff(sample("pycrown_CHM.tif")).values
    rows, cols = min(ours.shape[0], theirs.shape[0]), min(ours.shape[1], theirs.shape[1])
    a, b = ours[:rows, :cols], theirs[:rows, :cols]
    assert abs(ours.shape[0] - theirs.shape[0]) <= 1 and abs(ours.shape[1] - theirs.shape[1]) <= 1
    tall_a, tall_b = a > 10, b > 10
    assert (tall_a & tall_b).sum() / (tall_a | tall_b).sum() > 0.8  # intersection over union
    assert np.median(np.abs(a - b)[tall_b]) < 2.0


def test_vwsga_plus_plans_on_the_pycrown_raster_map():
    proxy = proxy_from_file(sample("pycrown_CHM.tif"), ground_amsl=GROUND_AMSL_M).proxy
    result = plan_mission(proxy, Constraints(alpha_deg=85, z_min=60, z_max=110), "vwsga+")
    assert result.coverage.percent == pytest.approx(100.0)
    assert result.viewpoints.points[:, 2].max() <= 110 + 1e-6


def test_cli_writes_a_map_that_loads_and_a_figure(tmp_path):
    out, png = tmp_path / "conifer.json", tmp_path / "conifer.png"
    run = subprocess.run([sys.executable, "-m", "flighttest.cli", "proxy",
                          str(sample("lidR_MixedConifer.laz")), "--out", str(out),
                          "--figure", str(png), "--shape", "box", "--min-height", "5", "--ground-amsl", "2000"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "trees (polyhedra)" in run.stdout and "points/s" in run.stdout
    assert "ground 2000.00 m AMSL (--ground-amsl)" in run.stdout and "terrain: flat" in run.stdout
    proxy = load_map(out)
    assert proxy.origin.ground_amsl_m == 2000.0
    assert min(p.z_max for p in proxy.polyhedra) >= 5.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_flighttest_plan_accepts_the_proxy_map(tmp_path, capsys):
    from flighttest.cli import main

    out, mission = tmp_path / "conifer.json", tmp_path / "conifer.plan"
    assert main(["proxy", str(sample("lidR_MixedConifer.laz")), "--out", str(out), "--min-area", "8",
                 "--ground-amsl", "2000"]) == 0
    assert "trees (polyhedra)" in capsys.readouterr().out
    argv = ["plan", str(out), "--algorithm", "vwsga+", "--alpha", "85", "--z-min", "40", "--z-max", "80",
            "--out", str(mission)]
    assert main(argv) == 2  # launching at the corner (0, 0), 2.55 m from a crown, is refused
    assert "the nearest clear launch point is" in capsys.readouterr().err
    assert main([*argv, "--launch=-2,-2"]) == 0
    assert "100.00 %" in capsys.readouterr().out and mission.stat().st_size > 1000
    # the .plan's altitudes are the given ground plus heights above it, not 40-80 m AMSL
    from planner.mission.missionfile import read_plan

    plan = read_plan(mission)
    assert plan.launch_amsl_m == 2000.0 and min(w.alt_amsl_m for w in plan.waypoints) >= 2040.0 - 1e-6


@pytest.mark.parametrize("argv, message", [
    (["--area", "0,0,10,10"], "no points in the area"),
    (["--area", "5,0,1,10"], "XMIN < XMAX"),
    (["--blur", "4"], "--blur"),
    (["--origin", "1,2,3,4"], "--origin"),
    (["--min-height", "40", "--ground-amsl", "2000"], "min-height"),
    ([], "height-normalised"),
    (["--ground-amsl", "2000", "--origin", "34.4577,-111.204,1900"], "give one of them"),
    (["--ground-amsl", "20000"], "--ground-amsl 20000 is outside"),
])
def test_cli_bad_input_is_a_clear_error(tmp_path, capsys, argv, message):
    from flighttest.cli import main

    code = main(["proxy", str(sample("lidR_MixedConifer.laz")), "--out", str(tmp_path / "m.json"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("flighttest proxy: error:") and message in err
    assert not (tmp_path / "m.json").exists()


def test_cli_corrupt_and_truncated_files(tmp_path, capsys):
    from flighttest.cli import main

    bad, cut = tmp_path / "bad.laz", tmp_path / "cut.laz"
    bad.write_bytes(b"not a point cloud")
    cut.write_bytes(sample("lidR_MixedConifer.laz").read_bytes()[:150_000])  # half the file
    for path in (bad, cut):
        assert main(["proxy", str(path), "--out", str(tmp_path / "m.json")]) == 2
        err = capsys.readouterr().err
        assert path.name in err and "not a readable LAS/LAZ file" in err
