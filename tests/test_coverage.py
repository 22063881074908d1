"""Eq. 4.1 coverage (planner/coverage/coverage.py) on layouts whose answer is known."""
import math

import numpy as np
import pytest

from planner.constraints import Constraints
from planner.coverage.coverage import coverage, plan_coverage
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
from planner.maps.generators import monte_carlo_map
from planner.viewpoints.vwsga import plan_vwsga

ORIGIN = GeoOrigin(47.0, -122.0, 100.0)
SQUARE = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)


def frustum(xy, h, scale=0.8, name="f"):
    xy = np.asarray(xy, float)
    c = xy.mean(0)
    return Polyhedron(np.column_stack([xy, np.zeros(len(xy))]),
                      np.column_stack([c + scale * (xy - c), np.full(len(xy), h)]), name)


BOX = frustum([[15, 15], [25, 15], [25, 25], [15, 25]], 10.0, name="box")
ONE = ProxyMap(SQUARE, (BOX,), ORIGIN)


def test_high_above_the_centre_sees_all_side_faces_but_not_the_far_corners():
    r = coverage(ONE, np.array([[20, 20, 100.0]]), 20.0)
    # cone radius at the ground: 100 tan 10 = 17.6 m < 28.3 m to the corners
    assert (r.faces_seen, r.faces_total, r.vertices_seen, r.vertices_total) == (4, 4, 0, 4)
    assert r.percent == pytest.approx(100 * 4 / 8)
    assert r.face_side.tolist() == [0, 1, 2, 3] and (r.face_polyhedron == 0).all()
    # from 40 m the top face hides the bottom corners (the segment passes 5.3 m from
    # the axis at z = 10, inside the 5.66 m top), so no side face is whole
    assert coverage(ONE, np.array([[20, 20, 40.0]]), 60.0).faces_seen == 0


def test_low_on_the_west_sees_only_the_west_face():
    r = coverage(ONE, np.array([[5, 20, 12.0]]), 170.0)
    assert r.face_seen.tolist() == [False, False, False, True]  # side 3 runs (15,25) -> (15,15)
    assert r.missed_faces(ONE) == ["box side 0", "box side 1", "box side 2"]


def test_a_face_needs_all_its_vertices_from_one_viewpoint():
    # two viewpoints each see half of side 0 (the south face); neither sees it whole
    views = np.array([[12, 5, 10.5], [28, 5, 10.5]])
    r = coverage(ONE, views, 90.0)
    each = [coverage(ONE, v[None], 90.0) for v in views]
    assert not r.face_seen[0] and not any(e.face_seen[0] for e in each)
    assert coverage(ONE, np.array([[20, 5, 30.0]]), 90.0).face_seen[0]


def test_occluder_hides_a_face_and_top_faces_are_optional():
    wall = Polyhedron(np.array([[5, 10, 0], [8, 10, 0], [8, 30, 0], [5, 30, 0.0]]),
                      np.array([[5, 10, 30], [8, 10, 30], [8, 30, 30], [5, 30, 30.0]]), "wall")
    proxy = ProxyMap(SQUARE, (BOX, wall), ORIGIN)
    view = np.array([[1, 20, 12.0]])
    assert coverage(ONE, view, 170.0).face_seen[3]
    assert not coverage(proxy, view, 170.0).face_seen[3]
    tops = coverage(ONE, np.array([[20, 20, 100.0]]), 20.0, include_top_faces=True)
    assert tops.faces_total == 5 and tops.face_side[-1] == -1 and tops.face_seen[-1]


def test_extra_vertices_count_and_the_cone_rim_is_inside():
    tan = math.tan(math.radians(20))
    rim = 10.0 / tan  # altitude that puts (10, 0) exactly on the cone's rim from (0, 0)
    r = coverage(ProxyMap(SQUARE, (), ORIGIN), np.array([[0, 0, rim]]), 40.0,
                 extra_vertices=np.array([[10.0, 0.0], [10.5, 0.0]]))
    assert r.vertices_total == 6 and r.vertex_seen.tolist() == [True, False, False, False, True, False]
    assert r.percent == pytest.approx(100 * 2 / 6)


def test_vertical_walls_and_a_non_convex_prism_are_covered():
    """LiDAR bounding boxes are prisms (walls seen edge-on from above their corners)."""
    xy = np.array([[10, 10], [20, 10], [20, 20], [16, 20], [16, 14], [14, 14], [14, 20], [10, 20]], float)
    u = Polyhedron(np.column_stack([xy, np.zeros(8)]), np.column_stack([xy, np.full(8, 12.0)]), "U")
    box = Polyhedron(np.array([[25, 25, 0], [32, 25, 0], [32, 30, 0], [25, 30, 0.0]]),
                     np.array([[25, 25, 18], [32, 25, 18], [32, 30, 18], [25, 30, 18.0]]), "box")
    proxy = ProxyMap(SQUARE, (u, box), ORIGIN)
    for c in (Constraints(40.0, 25.0, 35.0), Constraints(60.0, 25.0, 45.0)):
        for variant in ("vwsga", "vwsga+"):
            report = plan_coverage(proxy, plan_vwsga(proxy, c, variant=variant), c.alpha_deg)
            assert report.percent == 100.0, (variant, c, report.missed_faces(proxy))


def test_plans_cover_the_proxy_they_claim():
    proxy = monte_carlo_map(11)
    c = Constraints(40.0, 30.0, 40.0)
    for variant in ("vwsga", "vwsga+"):
        assert plan_coverage(proxy, plan_vwsga(proxy, c, variant=variant), 40.0).percent == 100.0
    capped = plan_vwsga(proxy, c, variant="vwsga-capped")
    assert plan_coverage(proxy, capped, 40.0).percent < 100.0
    # VWSGA with top faces as well (Sec. 3.1, P* vertices)
    full = plan_vwsga(proxy, c, variant="vwsga", top_faces=True)
    assert plan_coverage(proxy, full, 40.0, include_top_faces=True).percent == 100.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grid_pass_finds_exactly_the_pairs_every_ray_against_every_polyhedron_finds(seed):
    """planner.coverage.ray_grid's cells must not lose a blocking polyhedron nor a target in the
    cone, and a ray leaving its own polyhedron's vertex outward may skip that polyhedron
    only where that cannot change the answer: the same pairs as line_of_sight over the
    whole scene, on a dense forest with a non-convex prism and a squat, steep-sided
    frustum (whose shrunk copy is not inside it) among the trees, viewpoints low and
    high, some exactly above polyhedron vertices, targets laid out as Eq. 4.1's."""
    from planner.coverage.coverage import CONE_TOLERANCE_M, _seen_pairs, eq41_targets
    from planner.coverage.visibility import _own
    from planner.geometry.occlusion import line_of_sight
    from planner.maps.generators import forest_map

    trees = forest_map(60.0, 60.0, 250.0, seed)
    ell = Polyhedron(np.array([[70, 0, 0], [80, 0, 0], [80, 4, 0], [74, 4, 0], [74, 10, 0], [70, 10, 0]], float),
                     np.array([[70, 0, 9], [80, 0, 9], [80, 4, 9], [74, 4, 9], [74, 10, 9], [70, 10, 9]], float), "ell")
    squat = frustum([[70, 30], [80, 30], [80, 40], [70, 40]], 0.5, scale=0.1, name="squat")
    ring = np.array([[0, 0], [90, 0], [90, 60], [0, 60]], float)
    proxy = ProxyMap(ring, trees.polyhedra + (ell, squat), trees.origin)
    counted, targets, *_ = eq41_targets(proxy)
    owner = _own(proxy, 0)[0]
    assert (owner >= 0).sum() == len(owner) - 12 - 8   # the prism and the squat frustum are not eligible
    rng = np.random.default_rng(seed)
    corners = targets[len(counted):]
    views = np.concatenate([np.column_stack([rng.uniform(-5, 95, (150, 2)), rng.uniform(2, 60, 150)]),
                            corners[rng.choice(len(corners), 50)] + [0, 0, 5.0]])
    targets = np.concatenate([targets, np.column_stack([rng.uniform(0, 90, (200, 2)), np.zeros(200)])])
    tan_half = math.tan(math.radians(70) / 2)
    dist = np.linalg.norm(views[:, None, :2] - targets[None, :, :2], axis=2)
    cone = dist <= (views[:, None, 2] - targets[None, :, 2]) * tan_half + CONE_TOLERANCE_M
    expected = line_of_sight(proxy, views, targets, mask=cone)
    assert cone.sum() > 10_000 and 0 < expected.sum() < cone.sum()   # many rays, some blocked
    np.testing.assert_array_equal(_seen_pairs(proxy, views, targets, tan_half).toarray() > 0, expected)
    # The own-polyhedron shortcut (targets after the counted ones are the polyhedra's, as
    # Eq. 4.1 lays them out; the 200 extra ground points come last, which it leaves alone).
    own = _seen_pairs(proxy, views, targets[:len(targets) - 200], tan_half, n_flat=len(counted)).toarray() > 0
    np.testing.assert_array_equal(own, expected[:, :len(targets) - 200])


def test_a_viewpoint_kilometres_up_does_not_widen_the_grid():
    # VWSGA's altitudes are unbounded (Eq. 3.1): a cone 10,000 km wide must cost no more
    # memory than the map, and see what line_of_sight says it sees.
    from planner.coverage.coverage import _seen_pairs, eq41_targets
    from planner.geometry.occlusion import line_of_sight

    views = np.array([[20.0, 20.0, 1e7], [-5e6, 3e6, 2e7], [5.0, 20.0, 12.0]])
    targets = eq41_targets(ONE)[1]
    got = _seen_pairs(ONE, views, targets, math.tan(math.radians(40) / 2)).toarray() > 0
    dist = np.linalg.norm(views[:, None, :2] - targets[None, :, :2], axis=2)
    cone = dist <= (views[:, None, 2] - targets[None, :, 2]) * math.tan(math.radians(40) / 2) + 1e-6
    np.testing.assert_array_equal(got, line_of_sight(ONE, views, targets, mask=cone))
    assert got[0].all() and got[1].any()   # the tapering box hides nothing from straight above
