"""Dominance reductions of the set cover (planner/viewpoints/cover_reduction.py): exact, so the
optimum and the LP value must be those of the whole matrix, proven by HiGHS on both."""
import highspy
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from planner.viewpoints.cover_reduction import dominated_columns, implied_rows, reduce_cover
from planner.viewpoints.set_cover import highs_cover


def _optimum(a, cost, integer=True):
    h, x = highs_cover(sp.csc_matrix(a), cost, integer=integer, time_limit=30)
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return h.getInfo().objective_function_value, x


def _random_cover(seed, m, n, density, weighted):
    rng = np.random.default_rng(seed)
    a = (rng.random((m, n)) < density).astype(float)
    a[np.arange(m), rng.integers(0, n, m)] = 1.0   # every element seen by someone
    cost = rng.integers(1, 4, n).astype(float) if weighted else np.ones(n)
    return a, cost


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(1, 40), n=st.integers(1, 40),
       density=st.floats(0.02, 0.5), weighted=st.booleans())
def test_the_reduced_cover_keeps_the_optimum_and_the_lp_value(seed, m, n, density, weighted):
    a, cost = _random_cover(seed, m, n, density, weighted)
    rows, cols = reduce_cover(sp.csc_matrix(a), cost)
    small = a[np.ix_(rows, cols)]
    assert len(rows) >= 1 and len(cols) >= 1
    whole, _ = _optimum(a, cost)
    reduced, x = _optimum(small, cost[cols])
    assert reduced == pytest.approx(whole)
    assert _optimum(small, cost[cols], integer=False)[0] == pytest.approx(_optimum(a, cost, integer=False)[0])
    # The reduced cover's answer, in the whole matrix's columns, covers every element.
    pick = cols[x > 0.5]
    assert (a[:, pick].sum(axis=1) >= 1).all()


def test_known_dominance_cases():
    # columns: 0 = {0, 1}, 1 = {0} (within 0), 2 = {0, 1} (equal to 0: the first stays), 3 = {2}
    a = sp.csc_matrix(np.array([[1, 1, 1, 0], [1, 0, 1, 0], [0, 0, 0, 1]], float))
    csr = a.tocsr()
    assert dominated_columns(a.indptr, a.indices, csr.indptr, csr.indices, np.ones(4)).tolist() == \
        [False, True, True, False]
    # A dearer superset does not dominate: column 1 at cost 1 stays when column 0 costs 2.
    assert not dominated_columns(a.indptr, a.indices, csr.indptr, csr.indices, np.array([2.0, 1, 2, 1]))[1]
    # rows: row 0 is seen by {0, 1, 2} which holds row 1's {0, 2}: row 0 is implied.
    assert implied_rows(csr.indptr, csr.indices, a.indptr, a.indices).tolist() == [True, False, False]
    # Together: columns 1 and 2 go, then rows 0 and 1 are both seen by column 0 only
    # (equal rows: the first stays).
    rows, cols = reduce_cover(a, np.ones(4))
    assert rows.tolist() == [0, 2] and cols.tolist() == [0, 3]
