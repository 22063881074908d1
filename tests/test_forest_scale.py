"""Forest-scale planner speed-ups (issue 13) give the results of the pre-change code:
the same cut-and-merge bridges and the same Eq. 4.1 coverage report, compared against
the reference implementations kept in bench/forest_bench.py, on several seeds."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from bench.forest_bench import reference_coverage, reference_cut_and_merge, reference_two_opt_polish, stand
from planner.constraints import Constraints
from planner.construction import graph
from planner.coverage.coverage import coverage
from planner.geometry.proxy import ProxyError
from planner.maps.generators import CLEARANCE_M, forest_map, monte_carlo_map, voronoi_map
from planner.route.route import _two_opt_polish, distance_matrix, route_length, sequence
from planner.viewpoints.steiner import checked_d_hat, subdivide_proxy
from planner.viewpoints.vwsga import plan_vwsga

CONSTRAINTS = Constraints(alpha_deg=60, z_min=30, z_max=40)


def test_forest_map_places_the_asked_density_apart_and_inside():
    m = forest_map(100, 60, 106, 3)
    assert len(m.polyhedra) == round(106 * 100 * 60 / 10_000)
    feet = [Polygon(p.bottom[:, :2]) for p in m.polyhedra]
    inner = Polygon(m.boundary).buffer(-CLEARANCE_M)
    assert all(inner.contains(f) for f in feet)
    closest = min(a.distance(b) for i, a in enumerate(feet) for b in feet[i + 1:])
    assert closest > CLEARANCE_M
    again = forest_map(100, 60, 106, 3)
    assert all(np.array_equal(p.bottom, q.bottom) and np.array_equal(p.top, q.top)
               for p, q in zip(m.polyhedra, again.polyhedra))


@pytest.mark.parametrize("args, words", [((0, 50, 100, 1), "positive"), ((50, 50, 900, 1), "too dense")])
def test_forest_map_refuses_impossible_stands(args, words):
    with pytest.raises(ProxyError, match=words):
        forest_map(*args)


def _maps():
    return ([monte_carlo_map(s) for s in (0, 3)] + [voronoi_map(s) for s in (1, 2)]
            + [forest_map(80, 80, 106, s) for s in (0, 1, 2)])


@pytest.mark.parametrize("m", _maps(), ids=lambda m: m.name)
def test_cut_and_merge_gives_the_reference_bridges(m):
    rings = graph._rings(m)
    assert np.array_equal(graph.cut_and_merge(rings), reference_cut_and_merge(rings))


def test_cut_and_merge_gives_the_reference_bridges_on_subdivided_rings():
    # VWSGA+'s rings: many vertices per hole, so candidates change as holes get linked
    m = stand(150, seed=4)
    rings = graph._rings(subdivide_proxy(m, checked_d_hat(m, CONSTRAINTS)))
    assert np.array_equal(graph.cut_and_merge(rings), reference_cut_and_merge(rings))


@pytest.mark.parametrize("m", _maps()[::2], ids=lambda m: m.name)
@pytest.mark.parametrize("variant", ["vwsga", "vwsga+"])
def test_coverage_gives_the_reference_report(m, variant):
    plan = plan_vwsga(m, CONSTRAINTS, variant=variant)
    proxy = plan.coverage_proxy or m
    rng = np.random.default_rng(len(m.polyhedra))
    lowered = plan.points - np.column_stack([np.zeros((len(plan.points), 2)), rng.uniform(0, 12, len(plan.points))])
    for views in (plan.points, lowered, lowered[::3]):
        new = coverage(proxy, views, CONSTRAINTS.alpha_deg, extra_vertices=plan.extra_vertices)
        old = reference_coverage(proxy, views, CONSTRAINTS.alpha_deg, extra_vertices=plan.extra_vertices)
        assert new.percent == old.percent
        assert np.array_equal(new.face_seen, old.face_seen)
        assert np.array_equal(new.vertex_seen, old.vertex_seen)
    assert new.percent < 100.0   # the thinned, lowered set misses something: the comparison is not vacuous


def test_coverage_without_viewpoints_sees_nothing():
    report = coverage(monte_carlo_map(0), np.zeros((0, 3)), 60)
    assert report.percent == 0.0 and report.faces_total > 0


def test_chunked_distance_matrix_is_the_dense_one():
    nodes = np.random.default_rng(7).uniform(0, 300, (700, 3))
    assert np.array_equal(distance_matrix(nodes), np.linalg.norm(nodes[:, None] - nodes[None], axis=2))


def test_route_on_a_uint16_matrix_visits_every_point_in_a_short_tour():
    # points on a circle: the best open route walks round it, about one circumference
    angles = np.random.default_rng(2).permutation(np.linspace(0, 2 * np.pi, 300, endpoint=False))
    points = np.column_stack([100 * np.cos(angles), 100 * np.sin(angles), np.full(300, 30.0)])
    start = np.array([100.0, 0.0, 30.0])
    order = sequence(points, start)
    assert sorted(order.tolist()) == list(range(300))
    assert route_length(points, order, start) < 1.02 * 2 * np.pi * 100


@pytest.mark.parametrize("n", [3, 4, 40, 400])
def test_compiled_two_opt_makes_the_reference_moves(n):
    rng = np.random.default_rng(n)
    nodes = rng.uniform(0, 100, (n + 1, 3))
    dist = distance_matrix(nodes)
    for _ in range(3):
        start = np.concatenate([[0], rng.permutation(np.arange(1, n + 1))])
        polished = _two_opt_polish(dist, start)
        assert np.array_equal(polished, reference_two_opt_polish(dist, start))
    assert n < 40 or not np.array_equal(polished, start)   # it did move something


def test_cut_and_merge_names_a_hole_it_cannot_link():
    def square(lo, hi):
        return np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]], float)
    rings = [square(0, 10), square(2, 8), square(4, 6)]   # the last polygon lies inside the second
    with pytest.raises(ProxyError, match="cannot link inner to the boundary"):
        graph.cut_and_merge(rings, names=["outer", "inner"])


def test_a_route_too_large_for_one_matrix_is_solved_by_blocks_and_mended(monkeypatch):
    # forced through the block route on a small set: every point once, still a short tour round the circle
    from planner.route import route
    monkeypatch.setattr(route, "DENSE_MAX_POINTS", 200)
    monkeypatch.setattr(route, "BLOCK_POINTS", 60)
    angles = np.random.default_rng(5).permutation(np.linspace(0, 2 * np.pi, 600, endpoint=False))
    points = np.column_stack([100 * np.cos(angles), 100 * np.sin(angles), np.full(600, 30.0)])
    start = np.array([100.0, 0.0, 30.0])
    order = sequence(points, start)
    assert sorted(order.tolist()) == list(range(600))
    assert route_length(points, order, start) < 1.05 * 2 * np.pi * 100


def test_a_parallelogram_map_tiles_into_a_valid_larger_one_and_other_shapes_are_refused():
    from planner.geometry.validation import validate_map
    from planner.maps.lidar.tiling import tiled

    m = forest_map(60, 40, 106, 2)
    big = validate_map(tiled(m, 3, 2))
    assert len(big.polyhedra) == 6 * len(m.polyhedra)
    assert Polygon(big.boundary).area == pytest.approx(6 * Polygon(m.boundary).area)
    last = big.polyhedra[-1]
    assert np.allclose(last.bottom[:, :2], m.polyhedra[-1].bottom[:, :2] + [120.0, 40.0])
    assert last.name.endswith("@2,1")
    kite = forest_map(60, 40, 106, 2)
    kite = type(kite)(np.array([[0, 0], [60, 0], [70, 40], [0, 40]], float), kite.polyhedra, kite.origin)
    with pytest.raises(ProxyError, match="parallelogram"):
        tiled(kite, 2, 2)
