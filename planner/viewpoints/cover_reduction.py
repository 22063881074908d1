"""Dominance reductions of a weighted set cover (min c.x, A x >= 1, x binary).

Two classic rules, each exact (the optimum and the LP relaxation's value are unchanged):
- a candidate (column) that sees a subset of what another, no dearer, sees can be
  swapped for it in any cover: drop it;
- an element (row) seen by a superset of the candidates that see another element is
  seen whenever that one is: drop it.
Each removal can enable the other kind, so they are applied in turns until nothing
changes. Lattice viewpoints a metre apart see nearly the same faces, and ground
vertices are seen from wide cones, so a forest's cover shrinks many times over (the
16 ha stand of bench/planner_scaling.py: 1.78 M nonzeros to 0.15 M), which the
MILP's search and the LP bound both need.
"""
from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

MAX_ROUNDS = 6   # each round removes fewer; the sixth rarely finds anything


@numba.njit(cache=True)
def _within(indices, a0, a1, b0, b1) -> bool:
    """Whether the sorted run indices[a0:a1] is contained in the sorted run indices[b0:b1]."""
    p, r = a0, b0
    while p < a1 and r < b1:
        if indices[r] < indices[p]:
            r += 1
        elif indices[r] == indices[p]:
            p += 1
            r += 1
        else:
            return False
    return p == a1


@numba.njit(cache=True)
def _fewest(indices, a0, a1, t_indptr):
    """The entry of indices[a0:a1] whose transposed run is shortest."""
    best = indices[a0]
    for p in range(a0, a1):
        if t_indptr[indices[p] + 1] - t_indptr[indices[p]] < t_indptr[best + 1] - t_indptr[best]:
            best = indices[p]
    return best


@numba.njit(cache=True)
def dominated_columns(indptr, indices, t_indptr, t_indices, cost):
    """(n,) bool: columns j (CSC runs, sorted) within another column k at cost_k <= cost_j;
    of equal columns at equal cost the first stays. Empty columns are dominated too."""
    n = len(indptr) - 1
    out = np.zeros(n, np.bool_)
    for j in range(n):
        a0, a1 = indptr[j], indptr[j + 1]
        if a1 == a0:
            out[j] = True
            continue
        # Every column holding column j holds its rarest element: only those are tried.
        e = _fewest(indices, a0, a1, t_indptr)
        for q in range(t_indptr[e], t_indptr[e + 1]):
            k = t_indices[q]
            if k == j or out[k] or cost[k] > cost[j] or indptr[k + 1] - indptr[k] < a1 - a0:
                continue
            if indptr[k + 1] - indptr[k] == a1 - a0 and cost[k] == cost[j] and k > j:
                continue
            if _within(indices, a0, a1, indptr[k], indptr[k + 1]):
                out[j] = True
                break
    return out


@numba.njit(cache=True)
def implied_rows(indptr, indices, t_indptr, t_indices):
    """(m,) bool: rows e (CSR runs, sorted) whose candidates hold another row f's;
    of equal rows the first stays. Driven from the smaller row f: every row holding it
    holds f's candidate with the fewest rows, so only that candidate's rows are tried."""
    m = len(indptr) - 1
    out = np.zeros(m, np.bool_)
    for f in range(m):
        a0, a1 = indptr[f], indptr[f + 1]
        if a1 == a0:
            continue   # an element nobody sees: the caller refuses it, it implies nothing
        c = _fewest(indices, a0, a1, t_indptr)
        for q in range(t_indptr[c], t_indptr[c + 1]):
            e = t_indices[q]
            if e == f or out[e] or indptr[e + 1] - indptr[e] < a1 - a0:
                continue
            if indptr[e + 1] - indptr[e] == a1 - a0 and e < f:
                continue
            if _within(indices, a0, a1, indptr[e], indptr[e + 1]):
                out[e] = True
    return out


def reduce_cover(matrix: sp.spmatrix, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): the elements and candidates that survive the dominance rules, as
    indices into `matrix` (elements x candidates, 0/1); matrix[rows][:, cols] has the
    same optimum (and LP value) as `matrix`, and any cover of it covers `matrix`."""
    return _reduce(matrix, cost, np.zeros(matrix.shape[1], bool))


def reduce_multicover(once: sp.spmatrix, more: sp.spmatrix, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) for a cover that sees each row of `once` at least once and each row
    of `more` (the same candidates as columns) as often as it asks: rows of `once` and
    the candidates that survive. The rules, kept exact for a demand above 1: a candidate
    that sees no row of `more` and is dominated on `once` is dropped (its dominator, no
    dearer, takes its place in any cover and sees all it saw); a row of `once` holding
    another's candidates is implied. Rows of `more` and the candidates that see them all
    stay (dropping a dominated one could leave a row asking for three too few)."""
    return _reduce(once, cost, np.diff(sp.csc_matrix(more).indptr) > 0)


def _reduce(matrix: sp.spmatrix, cost: np.ndarray, kept: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two rules in turns until nothing changes; the `kept` columns are never dropped."""
    a = _sorted(sp.csc_matrix(matrix, dtype=np.float64))
    csr = _sorted(a.tocsr())
    cost = np.asarray(cost, float)
    rows, cols = np.arange(a.shape[0]), np.arange(a.shape[1])
    for _ in range(MAX_ROUNDS):
        drop_c = dominated_columns(a.indptr, a.indices, csr.indptr, csr.indices, cost[cols]) & ~kept[cols]
        if drop_c.any():
            a, cols = _sorted(a[:, ~drop_c]), cols[~drop_c]
            csr = _sorted(a.tocsr())
        drop_r = implied_rows(csr.indptr, csr.indices, a.indptr, a.indices)
        if drop_r.any():
            csr, rows = _sorted(csr[~drop_r]), rows[~drop_r]
            a = _sorted(csr.tocsc())
        if not drop_c.any() and not drop_r.any():
            break
    return rows, cols


def _sorted(m: sp.spmatrix) -> sp.spmatrix:
    """`m` with its runs' indices sorted, as the kernels' merges need."""
    m.sort_indices()
    return m
