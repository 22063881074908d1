"""Lawnmower transects: spacing from FOV and altitude, clipping, boustrophedon order."""
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from planner.constraints import Constraints
from planner.geometry.proxy import GeoOrigin, ProxyError, ProxyMap
from planner.viewpoints.lawnmower import footprint_width, plan_lawnmower

C = Constraints(alpha_deg=40.0, z_min=30.0, z_max=40.0)


def area(boundary):
    return ProxyMap(boundary=np.asarray(boundary, float), polyhedra=(), origin=GeoOrigin(47.5, -121.8, 100.0))


SQUARE = area([[0, 0], [40, 0], [40, 40], [0, 40]])
L_SHAPE = area([[0, 0], [40, 0], [40, 15], [15, 15], [15, 40], [0, 40]])


def segments(plan):
    pts = plan.points[:, :2]
    return [pts[i:i + 2] for i in range(0, len(pts), 2)]


def test_spacing_altitude_and_names():
    plan = plan_lawnmower(SQUARE, C, overlap=0.3)
    assert plan.algorithm == "LAWN30" and plan.ordered and plan.method == "transects"
    assert np.all(plan.points[:, 2] == C.z_min)
    assert math.isclose(plan.stats["footprint_m"], 2 * 30 * math.tan(math.radians(20)))
    assert math.isclose(plan.stats["spacing_m"], footprint_width(30, 40) * 0.7)
    xs = sorted({round(s[0, 0], 9) for s in segments(plan)})
    assert np.allclose(np.diff(xs), plan.stats["spacing_m"])
    assert math.isclose(xs[0], 40 - xs[-1])  # centred: equal margins
    assert plan_lawnmower(SQUARE, C, overlap=0.7).algorithm == "LAWN70"


def test_more_overlap_more_transects_and_altitude_option():
    lawn30 = plan_lawnmower(SQUARE, C, overlap=0.3)
    lawn70 = plan_lawnmower(SQUARE, C, overlap=0.7)
    assert lawn70.stats["transects"] > lawn30.stats["transects"]
    high = plan_lawnmower(SQUARE, C, overlap=0.3, altitude=60.0)
    assert np.all(high.points[:, 2] == 60.0) and high.stats["transects"] < lawn30.stats["transects"]


@pytest.mark.parametrize("proxy", [SQUARE, L_SHAPE])
@pytest.mark.parametrize("angle", [0.0, 48.0, 148.0])
def test_transects_clipped_and_cover_area(proxy, angle):
    plan = plan_lawnmower(proxy, C, overlap=0.7, angle_deg=angle)
    poly = Polygon(proxy.boundary)
    lines = [LineString(s) for s in segments(plan)]
    assert all(poly.buffer(1e-6).covers(line) for line in lines)
    # The camera disc (footprint diameter) swept along the transects sees the whole area.
    radius = plan.stats["footprint_m"] / 2
    swath = lines[0].buffer(radius)
    for line in lines[1:]:
        swath = swath.union(line.buffer(radius))
    assert poly.difference(swath).area < 1e-6 * poly.area
    # and the transects are no further apart than the spacing (gaps only at the ends)
    middle = [line.interpolate(0.5, normalized=True) for line in lines]
    assert all(min(m.distance(other) for other in lines if other is not line) <= plan.stats["spacing_m"] + 1e-6
               for m, line in zip(middle, lines) if len(lines) > 1)


@pytest.mark.parametrize("angle", [0.0, 48.0])
def test_boustrophedon_and_transect_angle(angle):
    plan = plan_lawnmower(SQUARE, C, overlap=0.3, angle_deg=angle)
    heading = math.radians(angle)
    along = np.array([math.sin(heading), math.cos(heading)])
    directions = [np.sign((s[1] - s[0]) @ along) for s in segments(plan)]
    assert directions == [(-1) ** k for k in range(len(directions))]
    for s in segments(plan):  # every transect runs along the requested heading
        unit = (s[1] - s[0]) / np.linalg.norm(s[1] - s[0])
        assert abs(abs(unit @ along) - 1) < 1e-9


def test_turnaround_extends_each_end():
    plain = plan_lawnmower(SQUARE, C, overlap=0.3)
    turned = plan_lawnmower(SQUARE, C, overlap=0.3, turnaround_m=5.0)
    for a, b in zip(segments(plain), segments(turned)):
        assert math.isclose(np.linalg.norm(b[1] - b[0]), np.linalg.norm(a[1] - a[0]) + 10.0)


def test_concave_area_splits_transects():
    u_shape = area([[0, 0], [40, 0], [40, 40], [28, 40], [28, 12], [12, 12], [12, 40], [0, 40]])
    plan = plan_lawnmower(u_shape, C, overlap=0.7, angle_deg=90.0)  # east-west transects
    lines = segments(plan)
    offsets = {round(s[0, 1], 6) for s in lines}
    assert len(lines) == plan.stats["transects"] > len(offsets)   # the arms split upper lines in two
    assert not any(LineString(s).crosses(Polygon(u_shape.boundary).exterior) for s in lines)


@pytest.mark.parametrize("kwargs", [{"overlap": 1.0}, {"overlap": -0.1}, {"overlap": 0.3, "altitude": -5.0}])
def test_bad_options(kwargs):
    with pytest.raises(ProxyError):
        plan_lawnmower(SQUARE, C, **kwargs)


def test_camera_triggers_along_every_transect():
    """Eq. 4.1 sees a lawnmower from its camera triggers, spaced at most one footprint
    step apart along each transect, not from the transect ends alone."""
    from planner.coverage.coverage import coverage, plan_coverage
    from planner.maps.generators import monte_carlo_map

    proxy = monte_carlo_map(4)
    c = Constraints(alpha_deg=60.0, z_min=25.0, z_max=35.0)
    plan = plan_lawnmower(proxy, c, overlap=0.7)
    shots = plan.camera_points
    assert len(shots) > len(plan.points)
    assert np.allclose(shots[:, 2], plan.stats["altitude_m"])
    gaps = np.linalg.norm(np.diff(shots[:, :2], axis=0), axis=1)
    along = gaps[gaps <= plan.stats["spacing_m"] + 1e-9]
    assert len(along) >= len(shots) - plan.stats["transects"]   # only the hops between transects are longer
    ends_only = coverage(proxy, plan.points, c.alpha_deg)
    assert plan_coverage(proxy, plan, c.alpha_deg).percent > ends_only.percent
