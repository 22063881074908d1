"""Route sequencing: open path from a start, both solvers, default never worse than 2-opt."""
import itertools
import math

import numpy as np
import pytest

from planner.constraints import Constraints
from planner.maps.generators import monte_carlo_map
from planner.route.route import SOLVERS, polyline_length, route_length, sequence, travel_yaw_deg
from planner.viewpoints.lawnmower import plan_lawnmower

START = np.array([0.0, 0.0, 30.0])


def random_points(seed, k):
    rng = np.random.default_rng(seed)
    return rng.random((k, 3)) * [40, 40, 15] + [0, 0, 30]


def brute_force(points, start):
    return min(route_length(points, np.array(p), start) for p in itertools.permutations(range(len(points))))


@pytest.mark.parametrize("solver", SOLVERS)
def test_orders_are_permutations(solver):
    for k in (0, 1, 2, 3, 17, 40):
        order = sequence(random_points(k, k).reshape(-1, 3), START, solver=solver)
        assert sorted(order.tolist()) == list(range(k))


@pytest.mark.parametrize("seed", range(4))
def test_default_is_optimal_on_small_open_paths(seed):
    points = random_points(seed, 7)
    order = sequence(points, START)
    assert route_length(points, order, START) == pytest.approx(brute_force(points, START), rel=1e-9)


def test_open_path_does_not_return():
    # Points on a line away from the start: the open route walks out once.
    points = np.array([[x, 0.0, 30.0] for x in (40, 10, 30, 20)])
    order = sequence(points, START)
    assert points[order, 0].tolist() == [10, 20, 30, 40]
    assert route_length(points, order, START) == pytest.approx(40.0)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [12, 30, 60])
def test_default_never_worse_than_two_opt(seed, k):
    points = random_points(100 + seed, k)
    default = route_length(points, sequence(points, START), START)
    baseline = route_length(points, sequence(points, START, solver="2-opt"), START)
    assert default <= baseline * (1 + 1e-6)


def test_default_never_worse_on_grid_ties():
    # Lattice points (like VWSGA+ Steiner grids) have many equal distances.
    xy = np.array([(x, y) for x in range(0, 40, 5) for y in range(0, 40, 5)], float)
    points = np.column_stack([xy, np.full(len(xy), 35.0)])
    default = route_length(points, sequence(points, START), START)
    baseline = route_length(points, sequence(points, START, solver="2-opt"), START)
    assert default <= baseline * (1 + 1e-6)
    assert default == pytest.approx(5.0 * (len(points) - 1) + math.hypot(0, 5.0), rel=0.05)


def test_the_default_route_is_repeatable_and_close_to_fast_tsp():
    """Issue 26.4: fast-tsp's wall-clock budget gave a different route on every run; the
    default counts iterations from a fixed seed. It stays within 2 % of fast-tsp."""
    for seed, k in ((1, 150), (2, 400)):
        points = random_points(seed, k) * [5, 5, 1]
        first, again = sequence(points, START), sequence(points.copy(), START)
        assert np.array_equal(first, again)
        fast = route_length(points, sequence(points, START, solver="fast-tsp"), START)
        assert route_length(points, first, START) <= fast * 1.02


def test_unknown_solver():
    with pytest.raises(ValueError, match="unknown route solver"):
        sequence(random_points(0, 3), START, solver="lin-kernighan")


def test_lengths_and_yaw():
    path = np.array([[0, 10, 30], [10, 10, 30], [10, 10, 40], [0, 0, 40]], float)
    assert polyline_length(np.vstack([START, path])) == pytest.approx(10 + 10 + 10 + math.sqrt(200))
    assert travel_yaw_deg(path, START).tolist() == pytest.approx([0.0, 90.0, 90.0, 225.0])
    # takeoff straight up: first heading falls back to the next leg's
    assert travel_yaw_deg(np.array([[0, 0, 50], [5, 0, 50]], float), START).tolist() == [90.0, 90.0]


def test_lawnmower_order_is_already_short():
    plan = plan_lawnmower(monte_carlo_map(0), Constraints(alpha_deg=40, z_min=30, z_max=40), overlap=0.7)
    as_flown = route_length(plan.points, np.arange(len(plan.points)), START)
    solved = route_length(plan.points, sequence(plan.points, START), START)
    assert solved <= as_flown * (1 + 1e-6)
