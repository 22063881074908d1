"""Line of sight past frustums (planner/geometry/occlusion.py), checked against geometry we can
reason about exactly: boxes, a non-convex U-shaped prism and a shapely reference."""
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from planner.geometry.occlusion import line_of_sight, polyhedron_triangles
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap, ProxyError

ORIGIN = GeoOrigin(47.0, -122.0, 100.0)
SQUARE = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)


def prism(xy, h, name="p"):
    xy = np.asarray(xy, float)
    return Polyhedron(np.column_stack([xy, np.zeros(len(xy))]), np.column_stack([xy, np.full(len(xy), h)]), name)


def frustum(xy, h, scale, name="f"):
    xy = np.asarray(xy, float)
    c = xy.mean(0)
    top = c + scale * (xy - c)
    return Polyhedron(np.column_stack([xy, np.zeros(len(xy))]), np.column_stack([top, np.full(len(xy), h)]), name)


BOX = prism([[10, 10], [20, 10], [20, 20], [10, 20]], 10.0, "box")
# U-shape open to the north: the notch x in (14, 16), y in (14, 20) is free space
U = prism([[10, 10], [20, 10], [20, 20], [16, 20], [16, 14], [14, 14], [14, 20], [10, 20]], 10.0, "U")


def one(poly):
    return ProxyMap(SQUARE, (poly,), ORIGIN)


def test_segment_through_box_is_blocked_and_over_it_is_not():
    origins = np.array([[0, 15, 5.0], [0, 15, 12.0], [0, 15, 33.0]])
    targets = np.array([[30, 15, 5.0], [30, 15, 0.0], [30, 15, 30.0]])
    # (12 -> 0) is at z = 8 over the west wall; (5 -> 30) clears the roof at z = 13.3
    los = line_of_sight(one(BOX), origins, targets)
    assert los.tolist() == [[False, False, True], [False, False, True], [True, True, True]]


def test_face_vertices_are_not_hidden_by_their_own_faces():
    proxy = one(frustum([[10, 10], [20, 10], [20, 20], [10, 20]], 10.0, 0.8))
    poly = proxy.polyhedra[0]
    verts = np.concatenate([poly.bottom, poly.top])
    # high above the centre every vertex of an upward-leaning frustum is visible
    assert line_of_sight(proxy, np.array([[15, 15, 60.0]]), verts).all()
    # from low on the west side the east bottom corners are behind the body
    los = line_of_sight(proxy, np.array([[0, 15, 1.0]]), poly.bottom)[0]
    assert los.tolist() == [True, False, False, True]


def test_non_convex_notch_is_seen_through():
    proxy = one(U)
    inside_notch = np.array([[15, 17, 0.0]])
    assert line_of_sight(proxy, np.array([[15, 30, 5.0]]), inside_notch)[0, 0]  # along the notch
    assert not line_of_sight(proxy, np.array([[0, 17, 5.0]]), inside_notch)[0, 0]  # through the west arm


def test_surface_contacts_do_not_block():
    proxy = one(BOX)
    # straight above the wall x = 10: the wall is seen edge-on, its far corners stay visible
    above_corner = np.array([[10, 10, 30.0]])
    assert line_of_sight(proxy, above_corner, np.array([[10, 20, 0.0], [10, 20, 10.0], [20, 10, 0.0]])).all()
    # grazing the roof edge (20, 15, 10) exactly, and the same segment 1 cm lower
    assert line_of_sight(proxy, np.array([[0, 15, 30.0]]), np.array([[30, 15, 0.0]]))[0, 0]
    assert not line_of_sight(proxy, np.array([[0, 15, 29.99]]), np.array([[30, 15, 0.0]]))[0, 0]


def test_mask_limits_the_pairs_computed():
    proxy = one(BOX)
    o, t = np.array([[0, 0, 30.0]]), np.array([[40, 40, 0.0], [5, 5, 0.0]])
    assert line_of_sight(proxy, o, t, mask=np.array([[False, True]])).tolist() == [[False, True]]


def test_self_intersecting_top_is_rejected_with_its_name():
    bad = Polyhedron(np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0.0]]),
                     np.array([[1, 1, 5], [9, 9, 5], [9, 1, 5], [1, 9, 5.0]]), "tree-7")
    with pytest.raises(ProxyError, match="tree-7 top"):
        polyhedron_triangles(bad)


def reference_prism_los(poly_xy, h, o, q):
    """Open segment o->q is blocked by a vertical prism iff its part strictly below the
    roof, projected to xy, meets the polygon's interior."""
    z0, z1 = o[2], q[2]
    lo, hi = 0.0, 1.0
    if z0 >= h and z1 >= h:
        return True
    if z0 != z1:
        s = (h - z0) / (z1 - z0)
        if z0 >= h:
            lo = max(lo, s)
        elif z1 >= h:
            hi = min(hi, s)
    a, b = o + lo * (q - o), o + hi * (q - o)
    seg = LineString([a[:2], b[:2]])
    poly = Polygon(poly_xy)
    return not seg.intersects(shapely.buffer(poly, -1e-9))


def test_random_segments_agree_with_shapely_reference():
    rng = np.random.default_rng(3)
    xy = np.array([[10, 10], [20, 10], [20, 20], [16, 20], [16, 14], [14, 14], [14, 20], [10, 20]], float)
    proxy = one(prism(xy, 10.0))
    origins = np.column_stack([rng.uniform(0, 40, 60), rng.uniform(0, 40, 60), rng.uniform(0.5, 30, 60)])
    targets = np.column_stack([rng.uniform(0, 40, 70), rng.uniform(0, 40, 70), rng.uniform(0.5, 30, 70)])
    keep_o = ~np.array([Polygon(xy).contains(shapely.Point(p[:2])) and p[2] < 10 for p in origins])
    keep_t = ~np.array([Polygon(xy).contains(shapely.Point(p[:2])) and p[2] < 10 for p in targets])
    origins, targets = origins[keep_o], targets[keep_t]
    los = line_of_sight(proxy, origins, targets)
    ref = np.array([[reference_prism_los(xy, 10.0, o, q) for q in targets] for o in origins])
    assert los.sum() > 100 and (~los).sum() > 100  # both outcomes are exercised
    assert (los == ref).mean() == 1.0


def test_numpy_caster_agrees_with_the_compiled_kernel_ray_for_ray():
    # Small batches are cast in numpy (occlusion.clear_segments), big ones by numba
    # (ray_kernel): the two must give the same answer for every ray, grazing ones too.
    from planner.geometry.occlusion import _scene, clear_segments
    from planner.geometry.ray_kernel import clear_pairs

    rng = np.random.default_rng(11)
    proxy = ProxyMap(SQUARE, (BOX, U.__class__(U.bottom + [15, 15, 0], U.top + [15, 15, 0], "U2"),
                              frustum([[2, 30], [8, 30], [8, 36], [2, 36]], 12.0, 0.4)), ORIGIN)
    tris, starts, boxes = _scene(proxy, 1e-6)
    o = np.vstack([rng.uniform([-5, -5, 0], [45, 45, 30], (3000, 3)),
                   np.repeat([[15.0, 15.0, 10.0], [0.0, 15.0, 10.0]], 200, axis=0)])   # on the roof, level with it
    q = np.vstack([rng.uniform([-5, -5, 0], [45, 45, 30], (3000, 3)),
                   rng.uniform([-5, -5, 0], [45, 45, 12], (400, 3))])
    q[-100:, 2] = 10.0                                                                 # along the roof's plane
    idx = np.arange(len(o))
    compiled = clear_pairs(o, q, idx, idx, tris, starts, boxes, 1e-6)
    assert 0.2 < compiled.mean() < 0.95   # both kinds of answer occur
    np.testing.assert_array_equal(clear_segments(o, q, tris, starts, boxes, 1e-6, batch=1000), compiled)
    # A scene out of west-edge order: both fall back to testing every box, same answers.
    back = np.argsort(-boxes[:, 0], kind="stable")
    counts = np.diff(starts)[back]
    faces = np.concatenate([np.arange(starts[p], starts[p + 1]) for p in back])
    shuffled = (tris[faces], np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), boxes[back])
    np.testing.assert_array_equal(clear_pairs(o, q, idx, idx, *shuffled, 1e-6), compiled)
    np.testing.assert_array_equal(clear_segments(o, q, *shuffled, 1e-6, batch=1000), compiled)
