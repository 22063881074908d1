"""Map and constraint validation: each bad input is rejected naming what is wrong."""
import dataclasses
import math

import numpy as np
import pytest

from planner.constraints import Constraints
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap
from planner.geometry.validation import validate_constraints, validate_map
from planner.maps.generators import monte_carlo_map, voronoi_map

ORIGIN = GeoOrigin(47.5, -121.8, 126.9)
SQUARE = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)


def box(x0, y0, size=6.0, height=15.0, inset=1.0, name="tree"):
    bottom = np.array([[x0, y0, 0], [x0 + size, y0, 0], [x0 + size, y0 + size, 0], [x0, y0 + size, 0]], float)
    top = np.array([[x0 + inset, y0 + inset, height], [x0 + size - inset, y0 + inset, height],
                    [x0 + size - inset, y0 + size - inset, height], [x0 + inset, y0 + size - inset, height]])
    return Polyhedron(bottom=bottom, top=top, name=name)


def make(*polyhedra, boundary=SQUARE, epsilon=0.0):
    return ProxyMap(boundary=boundary, polyhedra=tuple(polyhedra), origin=ORIGIN, epsilon=epsilon, name="t")


def test_valid_map_is_returned_unchanged():
    proxy = make(box(5, 5, name="a"), box(20, 20, name="b"))
    assert validate_map(proxy) is proxy
    empty = make()
    assert validate_map(empty) is empty


@pytest.mark.parametrize("seed", range(5))
def test_generated_maps_are_valid(seed):
    for proxy in (monte_carlo_map(seed), voronoi_map(seed)):
        checked = validate_map(proxy)
        assert len(checked.polyhedra) == len(proxy.polyhedra)


def test_clockwise_input_is_normalised_keeping_correspondence():
    tree = box(5, 5)
    cw = Polyhedron(bottom=tree.bottom[::-1].copy(), top=tree.top[::-1].copy(), name="cw")
    proxy = validate_map(make(cw, boundary=SQUARE[::-1].copy()))
    out = proxy.polyhedra[0]
    assert np.array_equal(proxy.boundary, SQUARE[::-1][::-1])
    signed = lambda p: 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert signed(proxy.boundary) > 0 and signed(out.bottom) > 0 and signed(out.top) > 0
    # top vertex i still above (inside, near) bottom vertex i
    assert np.all(np.linalg.norm(out.top[:, :2] - out.bottom[:, :2], axis=1) < 1.5)


def expect(proxy, *fragments):
    with pytest.raises(ProxyError) as info:
        validate_map(proxy)
    for fragment in fragments:
        assert fragment in str(info.value)
    return str(info.value)


def test_self_intersecting_boundary():
    bowtie = np.array([[0, 0], [40, 40], [40, 0], [0, 40]], float)
    expect(make(boundary=bowtie), "boundary", "intersects itself")


def test_self_intersecting_bottom_names_polyhedron():
    tree = box(5, 5, name="oak")
    bottom = tree.bottom[[0, 2, 1, 3]]
    expect(make(box(20, 20), Polyhedron(bottom, tree.top, "oak")), "polyhedron 1 ('oak')", "intersects itself")


def test_overlapping_polyhedra_names_both():
    expect(make(box(5, 5, name="a"), box(20, 20, name="b"), box(8, 8, name="c")),
           "polyhedron 0 ('a')", "polyhedron 2 ('c')", "overlap")


def test_top_leaving_bottom():
    tree = box(5, 5, name="leaner")
    top = tree.top + np.array([4.0, 0, 0])
    expect(make(Polyhedron(tree.bottom, top, "leaner")), "polyhedron 0 ('leaner')", "leaves the bottom")


def test_unequal_vertex_counts():
    tree = box(5, 5)
    top = tree.top[:3]
    expect(make(Polyhedron(tree.bottom, top, "tri")), "polyhedron 0 ('tri')", "4 vertices", "top has 3")


@pytest.mark.parametrize("where", ["bottom", "top"])
def test_nan_vertex(where):
    tree = box(5, 5)
    arrays = {"bottom": tree.bottom.copy(), "top": tree.top.copy()}
    arrays[where][2, 1] = math.nan
    expect(make(Polyhedron(name="n", **arrays)), "polyhedron 0 ('n')", where, "vertex 2", "not finite")


def test_polyhedron_outside_boundary():
    expect(make(box(5, 5), box(50, 50, name="far")), "polyhedron 1 ('far')", "not inside the boundary")


def test_polyhedron_crossing_boundary():
    expect(make(box(37, 10, name="edge")), "polyhedron 0 ('edge')", "boundary")


def test_non_planar_top():
    tree = box(5, 5)
    top = tree.top.copy()
    top[0, 2] += 2.0
    expect(make(Polyhedron(tree.bottom, top, "warped")), "polyhedron 0 ('warped')", "not planar")


def test_tilted_planar_top_is_fine():
    tree = box(5, 5)
    top = tree.top.copy()
    top[:, 2] += 0.5 * top[:, 0]
    validate_map(make(Polyhedron(tree.bottom, top, "tilted")))


def test_top_below_bottom_and_floating_bottom():
    tree = box(5, 5)
    flat = tree.top.copy()
    flat[:, 2] = 0.0
    expect(make(Polyhedron(tree.bottom, flat, "flat")), "polyhedron 0 ('flat')", "not above")
    floating = tree.bottom + np.array([0, 0, 3.0])
    expect(make(Polyhedron(floating, tree.top, "float")), "polyhedron 0 ('float')", "off the flat ground")


def test_degenerate_polygon():
    line = np.array([[0, 0], [20, 0], [40, 0]], float)
    expect(make(boundary=line), "boundary", "no area")


def test_negative_epsilon():
    expect(make(epsilon=-1.0), "epsilon")


def test_bad_origin():
    proxy = dataclasses.replace(make(), origin=GeoOrigin(123.0, 0.0, 0.0))
    expect(proxy, "origin.lat_deg")


GOOD = Constraints(alpha_deg=40.0, z_min=30.0, z_max=40.0, z_sm=0.5)


def test_good_constraints_pass():
    assert validate_constraints(GOOD, make(box(5, 5)), algorithm="vwsga+") is GOOD


@pytest.mark.parametrize("change, fragment", [
    ({"z_max": 30.0}, "z_max"),
    ({"z_max": 20.0}, "z_max"),
    ({"alpha_deg": 0.0}, "alpha_deg"),
    ({"alpha_deg": 180.0}, "alpha_deg"),
    ({"z_sm": -0.1}, "z_sm"),
    ({"z_min": math.nan}, "z_min"),
    ({"alpha_deg": math.inf}, "alpha_deg"),
])
def test_bad_constraints_name_parameter(change, fragment):
    with pytest.raises(ProxyError, match=fragment):
        validate_constraints(dataclasses.replace(GOOD, **change))


def test_d_hat_not_positive_is_rejected_for_vwsga_plus_only():
    tall = make(box(5, 5, height=39.8))
    with pytest.raises(ProxyError, match="d_hat"):
        validate_constraints(GOOD, tall, algorithm="vwsga+")
    validate_constraints(GOOD, tall, algorithm="vwsga")
