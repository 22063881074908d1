"""Synthetic LiDAR: known trees over sloped ground, written as real LAS files with
laspy, must come back as polyhedra at the right places and heights.

Stated tolerances (CHM 0.5 m, 20 pts/m^2, 5 cm noise): a tree's polyhedron footprint
centre within 1.0 m of its stem, its height within 1.0 m of the apex (a cone's apex
is hit by few returns, so the CHM maximum reads up to ~0.8 m low); no missed and no
false trees; shrubs under --min-height are not trees.
"""
from __future__ import annotations

import laspy
import numpy as np
import pytest
from pyproj import CRS, Transformer
from shapely.geometry import Point, Polygon

from planner.geometry.geodesy import geodetic_to_enu
from planner.maps.lidar.build import proxy_from_canopy, proxy_from_file
from planner.maps.lidar.chm import canopy_from_raster
from planner.maps.lidar.errors import (CanopyCoverError, CloudReadError, EmptyAreaError, LidarError, NoCanopyError,
                                       NoCrsError, NoGroundError)
from planner.geometry.validation import validate_map
from planner.maps.lidar.raster import raster
from planner.maps.lidar.segmentation import SegmentParams
from planner.maps.mapfile import load_map, save_map

UTM33 = CRS.from_epsg(32633)
X0, Y0 = 500_000.0, 5_200_000.0          # south-west corner of the synthetic plot
SIZE = 60.0
POSITION_TOL_M = 1.0
HEIGHT_TOL_M = 1.0

# (x, y, apex height, crown radius, crown kind) relative to the plot's SW corner
TREES = [
    (10.0, 12.0, 18.0, 3.0, "cone"), (28.0, 9.0, 12.0, 2.5, "ellipsoid"),
    (47.0, 14.0, 24.0, 3.5, "cone"), (14.0, 33.0, 9.0, 2.0, "ellipsoid"),
    (33.0, 30.0, 21.0, 4.0, "ellipsoid"), (50.0, 36.0, 15.0, 3.0, "cone"),
    (9.0, 50.0, 16.0, 3.0, "ellipsoid"), (27.0, 49.0, 6.0, 1.8, "cone"),
    (46.0, 52.0, 19.0, 3.2, "ellipsoid"),
]
SHRUBS = [(20.0, 21.0, 1.2, 1.0), (40.0, 44.0, 1.4, 1.2)]  # lower than the 2 m min height


def ground_z(x, y):
    """Sloped terrain: 10 % east, 5 % north, 9 m of relief over the plot."""
    return 300.0 + 0.10 * x + 0.05 * y


def canopy_height(x, y, trees=TREES, shrubs=SHRUBS):
    h = np.zeros_like(x)
    for tx, ty, height, radius, kind in trees:
        r = np.hypot(x - tx, y - ty) / radius
        base = 0.4 * height  # crown base: the trunk below is not seen from above
        crown = base + (height - base) * ((1 - r) if kind == "cone" else np.sqrt(np.clip(1 - r**2, 0, 1)))
        h = np.where(r < 1, np.maximum(h, crown), h)
    for sx, sy, height, radius in shrubs:
        r = np.hypot(x - sx, y - sy) / radius
        h = np.where(r < 1, np.maximum(h, height * (1 - r**2)), h)
    return h


def write_las(path, *, density=20.0, classify=True, crs=UTM33, trees=TREES, shrubs=SHRUBS,
              flat_canopy=None, seed=1, corner=(X0, Y0), unit_m=1.0):
    """First returns over the canopy plus 15 % ground returns through it; class 2 for
    ground and 5 for vegetation when `classify`, all class 1 otherwise. The plot's SW
    corner at `corner` (CRS units), x, y, z written in units of `unit_m` metres."""
    rng = np.random.default_rng(seed)
    n = int(density * SIZE * SIZE)
    x, y = rng.uniform(0, SIZE, n), rng.uniform(0, SIZE, n)
    h = canopy_height(x, y, trees, shrubs) if flat_canopy is None else np.full(n, flat_canopy)
    through = rng.random(n) < 0.15
    h = np.where(through, 0.0, h)
    z = ground_z(x, y) + h + rng.normal(0, 0.05, n)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = [0.01, 0.01, 0.01]
    header.offsets = [corner[0], corner[1], 0.0]
    if crs is not None:
        header.add_crs(crs)
    las = laspy.LasData(header)
    las.x, las.y, las.z = corner[0] + x / unit_m, corner[1] + y / unit_m, z / unit_m
    las.classification = np.where(h < 0.3, 2, 5).astype(np.uint8) if classify else np.ones(n, np.uint8)
    las.write(path)
    return path


def to_enu(proxy, xy):
    lon, lat = Transformer.from_crs(UTM33, "EPSG:4326", always_xy=True).transform(xy[:, 0] + X0, xy[:, 1] + Y0)
    lla = np.column_stack([lat, lon, np.full(len(xy), proxy.origin.ground_amsl_m)])
    return geodetic_to_enu(proxy.origin, lla)[:, :2]


def match(proxy):
    """(per tree: polyhedron index or None, false polyhedra count, shrubs detected)."""
    stems = to_enu(proxy, np.array([t[:2] for t in TREES]))
    shrubs = to_enu(proxy, np.array([s[:2] for s in SHRUBS]))
    bottoms = [Polygon(p.bottom[:, :2]) for p in proxy.polyhedra]
    hits = [next((k for k, b in enumerate(bottoms) if b.buffer(0.5).contains(Point(s))), None)
            for s in stems]
    used = {k for k in hits if k is not None}
    shrub_hits = sum(any(b.contains(Point(s)) for b in bottoms) for s in shrubs)
    return hits, len(bottoms) - len(used), shrub_hits, stems


@pytest.fixture(scope="module")
def cloud(tmp_path_factory):
    return write_las(tmp_path_factory.mktemp("las") / "trees.las")


@pytest.mark.parametrize("shape", ["box", "contour"])
def test_recovers_known_trees(cloud, shape):
    result = proxy_from_file(cloud, params=SegmentParams(shape=shape))
    proxy = result.proxy
    hits, false, shrub_hits, stems = match(proxy)
    missed = [TREES[i] for i, k in enumerate(hits) if k is None]
    assert missed == [] and false == 0 and shrub_hits == 0, (missed, false, shrub_hits)
    for (tx, ty, height, radius, kind), k, stem in zip(TREES, hits, stems):
        poly = proxy.polyhedra[k]
        centre = np.array(Polygon(poly.bottom[:, :2]).centroid.coords[0])
        assert np.linalg.norm(centre - stem) < POSITION_TOL_M, (kind, centre, stem)
        assert abs(poly.z_max - height) < HEIGHT_TOL_M, (kind, poly.z_max, height)
        assert np.allclose(poly.bottom[:, 2], 0.0)
    assert result.canopy.ground == "classified"
    # the slope's 9 m of relief become the map's terrain (epsilon: what its grid misses),
    # the origin stands on the DTM
    assert 8.5 < proxy.terrain.relief_m < 9.5 and proxy.epsilon < 0.5
    assert abs(proxy.origin.ground_amsl_m - ground_z(0.0, 0.0)) < 0.5


def test_unclassified_cloud_uses_the_morphological_ground_filter(tmp_path):
    path = write_las(tmp_path / "raw.las", classify=False)
    result = proxy_from_file(path)
    hits, false, shrub_hits, _ = match(result.proxy)
    assert result.canopy.ground == "estimated"
    assert None not in hits and false == 0 and shrub_hits == 0
    for (_, _, height, _, _), k in zip(TREES, hits):
        assert abs(result.proxy.polyhedra[k].z_max - height) < HEIGHT_TOL_M


def test_box_tops_sit_inside_their_bottoms_and_the_map_round_trips(cloud, tmp_path):
    proxy = proxy_from_file(cloud).proxy
    for poly in proxy.polyhedra:
        bottom, top = Polygon(poly.bottom[:, :2]), Polygon(poly.top[:, :2])
        assert len(poly.bottom) == len(poly.top) == 4
        assert bottom.contains_properly(top)
        assert np.ptp(poly.top[:, 2]) == 0.0  # a flat top at the crown's height
    save_map(proxy, tmp_path / "map.json")
    again = load_map(tmp_path / "map.json")
    assert len(again.polyhedra) == len(proxy.polyhedra)
    assert again.meta["ground"] == "classified" and again.meta["source"] == "trees.las"


def test_origin_option_moves_the_local_frame(cloud):
    default = proxy_from_file(cloud).proxy
    lat, lon = default.origin.lat_deg, default.origin.lon_deg + 0.0001  # ~7 m east
    moved = proxy_from_file(cloud, origin=(lat, lon, 123.0)).proxy
    assert moved.origin.ground_amsl_m == 123.0
    shift = default.polyhedra[0].bottom[:, 0] - moved.polyhedra[0].bottom[:, 0]
    assert np.allclose(shift, shift[0], atol=0.01) and 6.5 < shift[0] < 8.5
    with pytest.raises(LidarError, match="km from the area"):
        proxy_from_file(cloud, origin=(-33.9, 151.2))
    with pytest.raises(LidarError, match="not a valid WGS84"):
        proxy_from_file(cloud, origin=(95.0, 10.0))


def test_numpy_chm_with_its_transform():
    """A CHM handed over as an array: two round crowns of 12 m and 20 m on a 0.5 m grid
    whose north-west corner is at (500100, 5200060) in UTM 33N."""
    cols, rows = np.meshgrid(np.arange(120) + 0.5, np.arange(80) + 0.5)
    x, y = 500_100 + cols * 0.5, 5_200_060 - rows * 0.5
    chm = np.zeros_like(x)
    for cx, cy, h in [(500_115.0, 5_200_040.0, 12.0), (500_140.0, 5_200_030.0, 20.0)]:
        chm = np.maximum(chm, h * np.clip(1 - np.hypot(x - cx, y - cy) ** 2 / 9.0, 0, None))
    canopy = canopy_from_raster(raster(chm, (500_100, 0.5, 0, 5_200_060, 0, -0.5), crs=32633))
    proxy = proxy_from_canopy(canopy, ground_amsl=150.0).proxy   # a bare CHM has no elevation
    assert sorted(round(p.z_max) for p in proxy.polyhedra) == [12, 20]
    # the origin is the SW corner (500100, 5200020): the 20 m crown is 40 m east, 10 m north
    tall = max(proxy.polyhedra, key=lambda p: p.z_max)
    assert np.allclose(tall.bottom[:, :2].mean(axis=0), [40.0, 10.0], atol=0.6)
    with pytest.raises(LidarError, match="north-up"):
        raster(chm, (500_100, 0.5, 0.1, 5_200_060, 0, -0.5))


def test_cloud_in_us_survey_feet(tmp_path):
    """The seed's King County survey is in Washington State Plane North, US survey feet:
    x, y and z in feet must still give metres in the map."""
    feet = CRS.from_epsg(2285)  # NAD83 / Washington North (ftUS)
    unit = feet.axis_info[0].unit_conversion_factor
    path = write_las(tmp_path / "feet.las", crs=feet, corner=(1_300_000.0, 220_000.0), unit_m=unit)
    proxy = proxy_from_file(path).proxy
    assert Polygon(proxy.boundary).area == pytest.approx(SIZE * SIZE, rel=0.02)
    assert len(proxy.polyhedra) == len(TREES)
    assert sorted(round(p.z_max) for p in proxy.polyhedra) == pytest.approx(
        sorted(t[2] for t in TREES), abs=HEIGHT_TOL_M)
    assert 8.5 < proxy.terrain.relief_m < 9.5 and abs(proxy.origin.ground_amsl_m - 300.0) < 0.5


def test_cloud_without_crs_needs_an_origin(tmp_path):
    path = write_las(tmp_path / "nocrs.las", crs=None)
    with pytest.raises(NoCrsError, match="--origin"):
        proxy_from_file(path)
    proxy = proxy_from_file(path, origin=(47.5, -121.9)).proxy
    assert (proxy.origin.lat_deg, proxy.origin.lon_deg) == (47.5, -121.9)
    assert len(proxy.polyhedra) == len(TREES)
    assert np.allclose(proxy.boundary.min(axis=0), 0.0, atol=0.1)


def test_area_crop_and_an_area_without_points(cloud):
    half = proxy_from_file(cloud, area=(X0, Y0, X0 + 30, Y0 + 60)).proxy
    # the five trees west of x = 30 m, and the 4 m crown at x = 33 m that reaches x = 29 m
    assert len(half.polyhedra) == 6
    with pytest.raises(EmptyAreaError, match="no points in the area"):
        proxy_from_file(cloud, area=(X0 + 1000, Y0, X0 + 1100, Y0 + 100))


@pytest.mark.parametrize("shape", ["box", "contour"])
def test_polygon_area_of_interest_is_the_boundary(cloud, shape):
    triangle = np.array([[X0 + 2, Y0 + 2], [X0 + 58, Y0 + 2], [X0 + 2, Y0 + 58]])
    result = proxy_from_file(cloud, area=triangle, params=SegmentParams(shape=shape))
    proxy = result.proxy
    assert len(proxy.boundary) == 3
    assert Polygon(proxy.boundary).area == pytest.approx(0.5 * 56 * 56, rel=0.01)
    hits, _, _, _ = match(proxy)
    for (tx, ty, *_), k in zip(TREES, hits):
        if tx + ty < 52:
            assert k is not None, (tx, ty)   # well inside: found
        if tx + ty > 68:
            assert k is None, (tx, ty)       # well outside: not in the map
    # the DTM inside the triangle spans less relief than the whole plot's 9 m
    low, high = proxy.meta["dtm_range_m"]
    assert high - low < 8.0
    with pytest.raises(LidarError, match="polygon"):
        proxy_from_file(cloud, area=[X0, Y0, X0 + 10, Y0 + 10, X0, Y0 + 10, X0 + 10, Y0])  # bow tie


def test_all_ground_cloud_is_refused(tmp_path):
    path = write_las(tmp_path / "bare.las", trees=[], shrubs=[])
    with pytest.raises(NoCanopyError, match="min-height"):
        proxy_from_file(path)


@pytest.mark.parametrize("c", [-2.0, 0.5])
def test_all_vegetation_cloud_is_refused(tmp_path, c):
    # a closed 15 m roof of leaves over the plot, with 15 % ground returns through it:
    # with c < 0 no crown stands out of it, with c > 0 the whole roof is one crown
    path = write_las(tmp_path / "closed.las", flat_canopy=15.0)
    with pytest.raises(CanopyCoverError, match="vegetation"):
        proxy_from_file(path, params=SegmentParams(c=c))


def test_cloud_of_vegetation_points_only_is_refused(tmp_path):
    path = write_las(tmp_path / "leaves.las", classify=False)
    las = laspy.read(path)
    las.classification = np.full(len(las.points), 5, np.uint8)
    las.write(path)
    with pytest.raises(NoGroundError, match="all vegetation"):
        proxy_from_file(path)


def test_corrupt_and_unknown_files(tmp_path):
    bad = tmp_path / "broken.laz"
    bad.write_bytes(b"LASF" + bytes(300))
    with pytest.raises(CloudReadError, match="broken.laz"):
        proxy_from_file(bad)
    with pytest.raises(CloudReadError, match="no such file"):
        proxy_from_file(tmp_path / "missing.las")
    with pytest.raises(LidarError, match="unknown input type"):
        proxy_from_file(tmp_path / "cloud.xyz")


@pytest.mark.parametrize("bad, message", [
    (dict(blur=4), "--blur"), (dict(block=1), "--block"), (dict(close=0), "--close"),
    (dict(min_height=0), "--min-height"), (dict(shape="circle"), "--shape"), (dict(rdp=-1), "--rdp"),
])
def test_bad_parameters_are_named(cloud, bad, message):
    with pytest.raises(LidarError, match=message):
        proxy_from_file(cloud, params=SegmentParams(**bad))


def test_every_output_validates(cloud):
    for params in (SegmentParams(), SegmentParams(shape="contour", rdp=1.5),
                   SegmentParams(block=9, c=0.0, blur=3)):
        proxy = proxy_from_file(cloud, params=params).proxy
        assert validate_map(proxy) is proxy  # already CCW and valid: returned unchanged


def test_a_flipped_byte_in_a_point_record_is_dropped_with_a_note(cloud, tmp_path):
    header = laspy.read(cloud).header
    data = bytearray(cloud.read_bytes())
    size, start = header.point_format.size, header.offset_to_point_data
    data[start + 50 * size + 11] ^= 0x40   # Z of point 50: +10,737 km
    data[start + 70 * size + 3] ^= 0x40    # X of point 70
    damaged = tmp_path / "damaged.las"
    damaged.write_bytes(bytes(data))
    result = proxy_from_file(damaged)
    assert any("2 point(s) outside the header's bounding box dropped" in n for n in result.canopy.notes)
    assert max(p.z_max for p in result.proxy.polyhedra) < 25.0
    hits, _, _, _ = match(result.proxy)
    assert sum(h is not None for h in hits) >= len(TREES) - 1


def test_returns_higher_than_any_tree_are_dropped_and_counted(tmp_path):
    path = write_las(tmp_path / "bird.las")
    las = laspy.read(path)
    z = np.array(las.z)
    z[:3] += 400.0   # three returns from a bird 400 m up; the header's box holds them
    las.z = z
    las.write(path)
    result = proxy_from_file(path)
    assert any("3 point(s) more than 150 m above the ground dropped" in n for n in result.canopy.notes)
    assert max(p.z_max for p in result.proxy.polyhedra) < 25.0


def test_implausible_chm_cells_are_no_canopy():
    values = np.zeros((40, 40))
    values[10:14, 10:14] = 12.0
    values[30, 30] = 21_474_836.0
    canopy = canopy_from_raster(raster(values, (0.0, 0.5, 0.0, 20.0, 0.0, -0.5), crs=UTM33))
    assert canopy.chm.values.max() == 12.0
    assert "1 CHM cell(s) higher than 150 m" in canopy.notes[0]
