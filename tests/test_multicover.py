"""The robust rule's one set cover (planner.viewpoints.optimal._one_cover): rows seen once
beside rows seen up to three times. Its reductions must keep the optimum, its bound must
be a bound, and its answer must see every row as often as it asks."""
from __future__ import annotations

import highspy
import numpy as np
import pytest
import scipy.sparse as sp

from planner.viewpoints.cover_problem import solve_multicover
from planner.viewpoints.cover_reduction import reduce_multicover
from planner.viewpoints.set_cover import highs_cover


def _instance(seed: int):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(15, 40))
    once = sp.csr_matrix((rng.random((int(rng.integers(10, 40)), n)) < 0.2).astype(float))
    more = sp.csr_matrix((rng.random((int(rng.integers(3, 15)), n)) < 0.25).astype(float))
    once = once[np.diff(once.indptr) > 0]
    more = more[np.diff(more.indptr) > 0]
    demand = np.minimum(3, np.diff(more.indptr)).astype(float)
    cost = 1.0 + rng.integers(0, 3, n) * 0.5
    return once, more, demand, cost


def _optimum(matrix, cost, demand) -> float:
    h, _ = highs_cover(sp.csc_matrix(matrix), cost, integer=True, time_limit=30, demand=demand)
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return h.getInfo().objective_function_value


@pytest.mark.parametrize("seed", range(25))
def test_the_reductions_keep_the_optimum_of_a_multicover(seed):
    once, more, demand, cost = _instance(seed)
    whole = sp.vstack([once, more]).tocsc()
    need = np.concatenate([np.ones(once.shape[0]), demand])
    rows, cols = reduce_multicover(once, more, cost)
    reduced = sp.vstack([once[rows], more]).tocsc()[:, cols]
    assert _optimum(reduced, cost[cols], np.concatenate([np.ones(len(rows)), demand])) == \
        pytest.approx(_optimum(whole, cost, need))


@pytest.mark.parametrize("seed", range(10))
def test_a_multicover_sees_each_row_as_often_as_it_asks_and_its_bound_holds(seed):
    once, more, demand, cost = _instance(100 + seed)
    whole = sp.vstack([once, more]).tocsc()
    need = np.concatenate([np.ones(once.shape[0]), demand])
    start = np.arange(whole.shape[1])   # every candidate: a cover, the dearest one
    sol = solve_multicover(whole, cost, need, start, time_limit=10)
    seen = np.asarray(whole[:, sol.chosen].sum(axis=1)).ravel()
    assert (seen >= need).all()
    best = _optimum(whole, cost, need)
    assert sol.bound <= best + 1e-6 <= sol.objective + 2e-6
    assert sol.objective < cost.sum()   # it did better than the start it was given
