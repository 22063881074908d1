"""VWSGA stages one by one (Sec. 3.1-3.2): graph and cut and merge, triangulation and
extension, colouring, vantage selection, Eq. 3.1 altitudes, Steiner points, plans."""
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from planner.viewpoints.altitude import altitudes, uncovered_duties
from planner.construction.colouring import (_copies, is_proper, kooshesh_moret, perimeter, propagate_colours,
                                            three_colouring)
from planner.constraints import Constraints
from planner.construction.graph import BOTTOM, TOP, proxy_graph
from planner.construction.triangulation import constrained_delaunay, extend_with_tops
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap
from planner.maps.generators import monte_carlo_map, voronoi_map
from planner.viewpoints.figures import plot_stages
from planner.viewpoints.steiner import add_steiner_points, checked_d_hat, refine_long_edges, subdivide_proxy
from planner.viewpoints.vantage import has_vantage_vertex, hitting_set_greedy, hitting_set_milp, minimum_colour_class
from planner.viewpoints.vwsga import plan_vwsga, vwsga_stages

ORIGIN = GeoOrigin(47.0, -122.0, 100.0)
SQUARE = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
C40 = Constraints(alpha_deg=40.0, z_min=30.0, z_max=35.0)


def frustum(xy, h, scale=0.8, name="f"):
    xy = np.asarray(xy, float)
    c = xy.mean(0)
    return Polyhedron(np.column_stack([xy, np.zeros(len(xy))]),
                      np.column_stack([c + scale * (xy - c), np.full(len(xy), h)]), name)


def union_find_connected(n, edges):
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i
    for a, b in edges:
        parent[find(a)] = find(b)
    return len({find(i) for i in range(n)}) == 1


@pytest.mark.parametrize("proxy", [monte_carlo_map(1), monte_carlo_map(7), voronoi_map(3)], ids=lambda p: p.name)
def test_cut_and_merge_links_every_hole_to_the_boundary_without_crossings(proxy):
    g = proxy_graph(proxy)
    k = len(proxy.polyhedra)
    assert len(g.bridges) == k
    ring_of = np.where(g.poly < 0, 0, g.poly + 1)
    assert union_find_connected(k + 1, [(ring_of[a], ring_of[b]) for a, b in g.bridges])  # a spanning tree
    holes = shapely.union_all([Polygon(p.bottom[:, :2]) for p in proxy.polyhedra])
    for a, b in g.bridges:
        assert ring_of[a] != ring_of[b]
        seg = LineString([g.xy[a], g.xy[b]])
        assert seg.intersection(holes).length < 1e-9  # touches its polygons only at the end points


def test_bridge_is_the_closest_pair():
    near = frustum([[3, 3], [8, 3], [8, 8], [3, 8]], 10.0, name="near")
    g = proxy_graph(ProxyMap(SQUARE, (near,), ORIGIN))
    (a, b), = g.bridges
    assert {tuple(g.xy[a]), tuple(g.xy[b])} == {(3.0, 3.0), (0.0, 0.0)}


def test_triangulation_counts_areas_and_ears():
    proxy = monte_carlo_map(2)
    flat = constrained_delaunay(proxy_graph(proxy), proxy)
    n, h = flat.n, len(proxy.polyhedra)
    assert len(flat.triangles) == n + 2 * h - 2  # a polygon with h holes, no Steiner vertices
    xy = flat.xyz[:, :2]
    a, b, c = xy[flat.triangles[:, 0]], xy[flat.triangles[:, 1]], xy[flat.triangles[:, 2]]
    u, w = b - a, c - a
    area = 0.5 * np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]).sum()
    free = Polygon(SQUARE).area - sum(Polygon(p.bottom[:, :2]).area for p in proxy.polyhedra)
    assert area == pytest.approx(free)
    ext = extend_with_tops(flat, proxy)
    assert ext.n == n + sum(p.n for p in proxy.polyhedra)
    assert ext.ear.sum() == sum(p.n for p in proxy.polyhedra)
    for t in ext.triangles[ext.ear]:
        assert sorted(ext.kind[t].tolist()) == [BOTTOM, BOTTOM, TOP]
        assert len(set(ext.poly[t].tolist())) == 1


@pytest.mark.parametrize("seed", range(5))
def test_colouring_is_proper_on_the_cut_polygon(seed):
    proxy = voronoi_map(seed)
    tri = extend_with_tops(constrained_delaunay(proxy_graph(proxy), proxy), proxy)
    col = three_colouring(tri)
    assert col.algorithm == "kooshesh-moret" and col.conflicts == 0 and col.proper
    # cutting along a tree of b bridges duplicates both end points of each, and the
    # perimeter of the cut polygon is one walk through every copy: a simple polygon
    assert len(col.vertex) == tri.n + 2 * len(tri.bridges)
    assert sorted(perimeter(col.copies).tolist()) == list(range(len(col.vertex)))
    for t in col.copies:
        assert len(set(col.colour[t].tolist())) == 3
    # Algorithm 2 and propagation agree up to renaming the colours
    other = propagate_colours(*_copies(tri))
    assert other.proper
    rename = {}
    assert all(rename.setdefault(a, b) == b for a, b in zip(col.colour.tolist(), other.colour.tolist()))
    assert len(set(rename.values())) == 3


def test_algorithm_2_on_a_fan():
    # pentagon 0..4 fanned from 0: degrees 4, 2, 3, 3, 2
    copies = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    order = perimeter(copies).tolist()
    k = order.index(0)
    assert order[k:] + order[:k] == [0, 1, 2, 3, 4]  # counter-clockwise triangles, so the walk is too
    colour = kooshesh_moret(np.arange(5), np.array([4, 2, 3, 3, 2]))
    assert colour.tolist() == [0, 1, 2, 1, 2] and is_proper(copies, colour)


def test_is_proper_rejects_a_bad_colouring():
    copies = np.array([[0, 1, 2], [1, 2, 3]])
    assert is_proper(copies, np.array([0, 1, 2, 0]))
    assert not is_proper(copies, np.array([0, 1, 2, 1]))


def test_interior_steiner_vertices_break_the_colouring_and_hitting_sets_take_over():
    proxy = monte_carlo_map(0)
    st = vwsga_stages(proxy, C40, variant="vwsga+")
    assert st.colouring.algorithm == "propagation" and perimeter(st.colouring.copies) is None
    assert not st.colouring.proper and st.colouring.conflicts > 0  # odd-degree interior vertices
    assert st.selection.method.startswith("hitting-set")
    assert has_vantage_vertex(st.triangulation.triangles, st.selection.vertices)


def test_minimum_colour_class_respects_eq_3_2_bound_and_merges_duplicates():
    for seed in range(6):
        proxy = monte_carlo_map(seed)
        st = vwsga_stages(proxy, C40, variant="vwsga")
        cls = minimum_colour_class(st.colouring)
        assert len(np.unique(cls)) == len(cls)
        n_b, k = len(proxy.boundary), len(proxy.polyhedra)
        assert len(cls) <= (n_b + sum(2 * p.n for p in proxy.polyhedra) + 2 * k) / 3
        assert st.selection.method == "three-colouring"


def test_hitting_sets_hit_every_triangle_and_milp_is_no_worse():
    st = vwsga_stages(monte_carlo_map(4), Constraints(60.0, 30.0, 45.0), variant="vwsga+")
    tris = st.triangulation.triangles
    greedy = hitting_set_greedy(tris)
    exact = hitting_set_milp(tris)   # a node budget, not a clock: the same answer on a busy machine
    assert has_vantage_vertex(tris, greedy) and has_vantage_vertex(tris, exact)
    assert len(exact) <= len(greedy)
    assert not has_vantage_vertex(tris, exact[1:])  # a minimum set has nothing to spare


def test_eq_3_1_altitudes_by_hand():
    box = frustum([[15, 15], [25, 15], [25, 25], [15, 25]], 12.0, scale=0.8)
    proxy = ProxyMap(SQUARE, (box,), ORIGIN)
    c = Constraints(alpha_deg=60.0, z_min=5.0, z_max=200.0, z_sm=0.5)
    tri = extend_with_tops(constrained_delaunay(proxy_graph(proxy), proxy), proxy)
    tan = math.tan(math.radians(30))
    edges = tri.edges()
    length = np.linalg.norm(tri.xyz[edges[:, 0], :2] - tri.xyz[edges[:, 1], :2], axis=1)
    corner = 0  # boundary vertex (0, 0)
    d_t = length[(edges == corner).any(1)].max()
    b0 = int(np.flatnonzero((tri.kind == BOTTOM) & (tri.corner == 0))[0])
    d_tb = length[(edges == b0).any(1)].max()
    quad = np.concatenate([box.bottom[[3, 0, 1]], box.top[[3, 0, 1]]])
    d_q = np.linalg.norm(quad[:, :2] - box.bottom[0, :2], axis=1).max()
    z = altitudes(proxy, tri, np.array([corner, b0]), c)
    assert z[0] == pytest.approx(d_t / tan)
    assert z[1] == pytest.approx(0.5 + 12.0 + max(d_tb, d_q) / tan)
    # with top faces, the single vantage vertex of the polyhedron also takes the top face
    d_f = np.linalg.norm(box.top[:, :2] - box.bottom[0, :2], axis=1).max()
    z_top = altitudes(proxy, tri, np.array([b0]), c, top_faces=True)
    assert z_top[0] == pytest.approx(0.5 + 12.0 + max(d_tb, d_q, d_f) / tan)
    # z_min floors every altitude
    assert altitudes(proxy, tri, np.array([corner]), Constraints(60.0, 500.0, 600.0))[0] == 500.0


def test_d_hat_rejects_constraints_that_leave_no_window():
    proxy = monte_carlo_map(0)
    with pytest.raises(ProxyError, match=r"z_max.*z_sm.*alpha"):
        checked_d_hat(proxy, Constraints(40.0, 10.0, proxy.z_top))
    with pytest.raises(ProxyError, match="d_hat"):
        plan_vwsga(proxy, Constraints(40.0, 10.0, 12.0), variant="vwsga+")


def test_inset_wider_than_d_hat_is_rejected_naming_the_polyhedron():
    wide = frustum([[5, 5], [35, 5], [35, 35], [5, 35]], 20.0, scale=0.5, name="oak")
    with pytest.raises(ProxyError, match="oak side 0"):
        subdivide_proxy(ProxyMap(SQUARE, (wide,), ORIGIN), 3.0)


def test_steiner_points_bound_every_distance_by_d_hat():
    proxy = monte_carlo_map(3)
    d_hat = checked_d_hat(proxy, C40)
    fine = subdivide_proxy(proxy, d_hat)
    for p in fine.polyhedra:
        n = p.n
        for i in range(n):
            q = np.array([p.bottom[i], p.bottom[(i + 1) % n], p.top[(i + 1) % n], p.top[i]])[:, :2]
            assert np.linalg.norm(q[:, None] - q[None], axis=2).max() <= d_hat + 1e-9
        assert Polygon(p.bottom[:, :2]).is_valid
    orig = {p.name: Polygon(p.bottom[:, :2]).area for p in proxy.polyhedra}
    assert all(Polygon(p.bottom[:, :2]).area == pytest.approx(orig[p.name]) for p in fine.polyhedra)
    graph = add_steiner_points(proxy_graph(fine), d_hat)
    _, tri = refine_long_edges(graph, fine, d_hat)
    e = tri.edges()
    assert np.linalg.norm(tri.xyz[e[:, 0], :2] - tri.xyz[e[:, 1], :2], axis=1).max() <= d_hat + 1e-9


@pytest.mark.parametrize("variant", ["vwsga", "vwsga-capped", "vwsga+"])
def test_plans_respect_their_altitude_rules(variant):
    proxy = monte_carlo_map(5)
    plan = plan_vwsga(proxy, C40, variant=variant)
    z = plan.points[:, 2]
    assert plan.algorithm in ("VWSGA", "VWSGA-capped", "VWSGA+")
    assert z.min() >= C40.z_min
    assert Polygon(SQUARE).buffer(1e-9).contains(shapely.MultiPoint(plan.points[:, :2]))
    if variant == "vwsga":
        assert z.max() > C40.z_max  # the seed's complaint: VWSGA ignores z_max
        assert plan.stats["uncovered_duties"] == 0
    else:
        assert z.max() <= C40.z_max
    if variant == "vwsga-capped":
        assert plan.stats["uncovered_duties"] > 0  # capping costs coverage
    if variant == "vwsga+":
        assert plan.coverage_proxy is not None and len(plan.extra_vertices) == plan.stats["n_steiner"]
        assert plan.stats["d_hat"] == pytest.approx(C40.d_hat(proxy.z_top))
    assert plan.stats["viewpoints_by_method"][plan.method] == len(plan.points)
    assert plan.stats["z_min"] == z.min() and plan.stats["z_max"] == z.max()
    assert (plan.stats["colour_class_misses"] > 0) == (plan.method != "three-colouring")


def test_uncovered_duties_counts_a_lowered_vantage():
    proxy = monte_carlo_map(5)
    st = vwsga_stages(proxy, C40, variant="vwsga")
    tri, v = st.triangulation, st.selection.vertices
    assert uncovered_duties(proxy, tri, v, st.z, C40.tan_half) == 0
    assert uncovered_duties(proxy, tri, v, st.z * 0.5, C40.tan_half) > 0


def test_unknown_variant_is_rejected():
    with pytest.raises(ProxyError, match="variant"):
        plan_vwsga(monte_carlo_map(0), C40, variant="vwsga++")


def test_vwsga_plus_refuses_top_faces_it_cannot_see_under_z_max():
    wide = frustum([[5, 5], [30, 5], [30, 30], [5, 30]], 20.0, scale=0.9, name="barn")
    proxy = ProxyMap(SQUARE, (wide,), ORIGIN)
    c = Constraints(60.0, 25.0, 30.0)
    assert plan_vwsga(proxy, c, variant="vwsga+").points[:, 2].max() <= 30.0
    with pytest.raises(ProxyError, match="top_faces"):
        plan_vwsga(proxy, c, variant="vwsga+", top_faces=True)


def test_stage_figure_is_written(tmp_path):
    out = plot_stages(vwsga_stages(monte_carlo_map(1), C40, variant="vwsga"), tmp_path / "fig33.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_a_polygon_walled_in_by_another_cannot_be_merged():
    ring = Polyhedron(np.array([[5, 5, 0], [35, 5, 0], [35, 35, 0], [5, 35, 0.0]]),
                      np.array([[6, 6, 9], [34, 6, 9], [34, 34, 9], [6, 34, 9.0]]), "hedge")
    inner = frustum([[15, 15], [25, 15], [25, 25], [15, 25]], 10.0, name="shed")  # inside the hedge
    with pytest.raises(ProxyError, match="shed"):
        proxy_graph(ProxyMap(SQUARE, (ring, inner), ORIGIN))


def test_fewest_rule_never_gives_more_viewpoints_and_keeps_the_invariant():
    """vantage="fewest" picks the smallest valid set; every plan still passes its own
    coverage check (plan_vwsga raises otherwise) and covers 100 %."""
    from planner.coverage.coverage import plan_coverage
    from planner.maps.generators import monte_carlo_map

    c = Constraints(alpha_deg=60.0, z_min=25.0, z_max=40.0)
    fewer = 0
    for seed in range(6):
        proxy = monte_carlo_map(seed)
        for variant in ("vwsga", "vwsga+"):
            seed_rule = plan_vwsga(proxy, c, variant=variant)
            fewest = plan_vwsga(proxy, c, variant=variant, vantage="fewest")
            assert len(fewest.points) <= len(seed_rule.points)
            fewer += len(fewest.points) < len(seed_rule.points)
            assert plan_coverage(proxy, fewest, c.alpha_deg).percent == 100.0
            assert fewest.stats["vantage_rule"] == "fewest"
    assert fewer > 0


def test_unknown_vantage_rule_is_a_proxy_error():
    from planner.maps.generators import monte_carlo_map

    with pytest.raises(ProxyError, match="vantage"):
        plan_vwsga(monte_carlo_map(0), Constraints(alpha_deg=60.0, z_min=25.0, z_max=40.0), vantage="best")
