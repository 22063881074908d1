"""The visibility model's robust rule (planner/coverage/visibility.py): never optimistic, and
conservative by no more than its stated margin."""
import math

import numpy as np
import pytest

from planner.coverage.coverage import coverage, eq41_targets
from planner.coverage.visibility import SEED, RobustRule, growth_factor, layout_own, rule_named
from planner.geometry.clearance import point_clearance
from planner.geometry.occlusion import line_of_sight
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap

ORIGIN = GeoOrigin(47.0, 8.0, 400.0)
TAN_HALF = math.tan(math.radians(60) / 2)


def frustum(x0, y0, x1, y1, h, inset, name):
    b = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    t = np.array([[x0 + inset, y0 + inset, h], [x1 - inset, y0 + inset, h], [x1 - inset, y1 - inset, h],
                  [x0 + inset, y1 - inset, h]], float)
    return Polyhedron(b, t, name)


RING = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
MAP = ProxyMap(RING, (frustum(12, 12, 20, 20, 10, 1.0, "A"), frustum(24, 18, 29, 30, 14, 0.5, "B")), ORIGIN)


def _volume_points(rule: RobustRule, n: int, rng) -> np.ndarray:
    """Points of the tolerance volume: its rims, its top and bottom discs and inside."""
    r, h = rule.position_tolerance_m, rule.altitude_tolerance_m
    ang = rng.uniform(0, 2 * np.pi, n)
    rad = r * np.sqrt(rng.uniform(0, 1, n))
    rad[: n // 2] = r                                      # half on the side wall
    dz = rng.uniform(-h, h, n)
    dz[n // 2: 3 * n // 4] = h                            # a quarter on the top disc
    return np.column_stack([rad * np.cos(ang), rad * np.sin(ang), dz])


def _layout():
    rng = np.random.default_rng(7)
    ground = np.column_stack([rng.uniform(1, 39, (120, 2)), np.zeros(120)])
    counted, targets, *_ = eq41_targets(MAP, extra_vertices=ground)
    views = np.column_stack([rng.uniform(2, 38, (60, 2)), rng.uniform(18, 30, 60)])
    return rng, len(counted), targets, views


def test_robust_pairs_are_seen_from_every_point_of_the_tolerance_volume():
    """Soundness: each (viewpoint, point) pair the robust rule credits is, from each of
    400 points of the volume, inside the cone and in line of sight (the seed's ray caster)."""
    rng, n_flat, targets, views = _layout()
    rule = RobustRule()
    rows, cols = rule.point_pairs(MAP, views, targets, TAN_HALF, layout_own(MAP, n_flat))
    seed_rows, _ = SEED.point_pairs(MAP, views, targets, TAN_HALF, layout_own(MAP, n_flat))
    assert 50 < len(rows) < len(seed_rows)           # some credited, some taken away
    offsets = _volume_points(rule, 400, rng)
    for i, j in zip(rows, cols):
        pts = views[i] + offsets
        reach = np.hypot(*(pts[:, :2] - targets[j, :2]).T)
        assert (reach <= (pts[:, 2] - targets[j, 2]) * TAN_HALF + 1e-6).all()
        assert line_of_sight(MAP, pts, targets[j:j + 1]).all(), (i, j)


def test_robust_is_conservative_by_at_most_its_margin():
    """Completeness up to the margin: a ground point is credited whenever every point
    of its centre sight line at s (0 at the point, 1 at the viewpoint) keeps more than
    g (s R + R / pieces) from every polyhedron, g = growth_factor (the inflated
    polyhedra's reach per metre), R the tolerance volume's radius."""
    rng, n_flat, targets, views = _layout()
    rule = RobustRule()
    rows, cols = rule.point_pairs(MAP, views, targets, TAN_HALF, layout_own(MAP, n_flat))
    credited = set(zip(rows.tolist(), cols.tolist()))
    r, h, big = rule.position_tolerance_m, rule.altitude_tolerance_m, rule.reach_m
    checked, g = 0, growth_factor(MAP)
    assert 1.0 < g < 2.0
    for i in range(len(views)):
        if point_clearance(views[i:i + 1], MAP, horizon=10.0)[0][0] <= big + 1e-6:
            continue
        for j in range(n_flat):                     # ground points: no own polyhedron
            v, t = views[i], targets[j]
            if np.hypot(*(v[:2] - t[:2])) + r > (v[2] - h - t[2]) * TAN_HALF:
                continue
            s = np.linspace(0, 1, 401)
            centre = t + s[:, None] * (v - t)
            step = np.linalg.norm(v - t) / 400
            dist, _ = point_clearance(centre, MAP, horizon=2 * big + 1.0)
            if (dist > g * (s * big + rule.margin_m) + step).all():
                checked += 1
                assert (i, j) in credited, (i, j)
    assert checked > 100


def test_incidence_rule_takes_edge_on_and_back_faces_away():
    """A side face seen steeply from its front counts; the same face from straight above
    its plane (edge-on) or from behind it does not, under the robust rule; the seed counts
    what its corners show."""
    wall = ProxyMap(RING, (frustum(18, 18, 22, 22, 4, 0.0, "W"),), ORIGIN)
    front = np.array([[20.0, 9.0, 30.0]])        # south of the wall, facing its south face (side 0)
    above = np.array([[20.0, 20.0, 40.0]])
    seed = coverage(wall, front, 60.0)
    robust = coverage(wall, front, 60.0, rule=RobustRule())
    assert seed.face_seen[0] and robust.face_seen[0]
    assert robust.rule == "robust" and seed.rule == "seed"
    top = coverage(wall, above, 60.0, rule=RobustRule())
    assert not top.face_seen.any()              # every vertical side is edge-on from straight above
    assert "W side 2" in robust.missed            # the north face, behind the wall from the south


def test_rule_named_refuses_bad_values_by_option():
    with pytest.raises(ProxyError, match="--rule"):
        rule_named("loose")
    with pytest.raises(ProxyError, match="--position-tolerance"):
        rule_named("robust", position_tolerance_m=-1)
    with pytest.raises(ProxyError, match="--min-incidence"):
        rule_named("robust", min_incidence_deg=95)
