"""The weighted set cover as a 0-1 program solved by HiGHS: what optimal's viewpoint
selection (planner/viewpoints/optimal.py) and the vantage hitting set (planner/viewpoints/vantage.py) solve."""
from __future__ import annotations

import highspy
import numpy as np
import scipy.sparse as sp


def highs_cover(matrix: sp.csc_matrix, cost: np.ndarray, *, integer: bool, time_limit: float,
                start: list[int] | None = None, max_nodes: int | None = None, presolve: bool = True,
                interior_point: bool = False, demand: np.ndarray | None = None):
    """Solve min cost.x s.t. matrix x >= demand (1 a row unless given: a multicover
    asks some rows to be seen more than once), 0 <= x <= 1 (integer or relaxed) with HiGHS
    under `time_limit` seconds, one thread (reproducible), from the cover `start` when
    given, and within `max_nodes` branch-and-bound nodes when given; (the Highs object
    after the run, x).
    presolve: False leaves HiGHS's presolve out (a heuristic run on a large cover: the
    feasibility jump starts at once and finds a better cover from the raw matrix).
    interior_point: an LP by interior point, without crossover and to a loose 1e-3
    optimality tolerance: its duals are for a bound, and any duals give one
    (planner.viewpoints.optimal._lp_bound), the closer the better (the 50 ha stand's reduced cover:
    2265.3 at 1e-3 in 5.8 s, 2265.6 at 1e-8 in 9.3 s). A large cover's LP is highly
    degenerate, which the simplex method crawls through (the 16 ha stand's: 1.7 s by
    interior point against 14.5 s)."""
    m, n = matrix.shape
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_ = cost
    lp.col_lower_, lp.col_upper_ = np.zeros(n), np.ones(n)
    lp.row_lower_ = np.ones(m) if demand is None else np.asarray(demand, float)
    lp.row_upper_ = np.full(m, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = matrix.indptr, matrix.indices, matrix.data
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * n
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("time_limit", float(max(time_limit, 0.01)))
    h.setOptionValue("threads", 1)
    if max_nodes is not None:
        h.setOptionValue("mip_max_nodes", int(max_nodes))
    if not presolve:
        h.setOptionValue("presolve", "off")
    if interior_point:
        h.setOptionValue("solver", "ipm")
        h.setOptionValue("run_crossover", "off")
        h.setOptionValue("ipm_optimality_tolerance", 1e-3)
    h.passModel(lp)
    if integer and start is not None:
        x0 = np.zeros(n)
        x0[start] = 1.0
        sol = highspy.HighsSolution()
        sol.col_value = list(x0)
        h.setSolution(sol)
    h.run()
    return h, np.asarray(h.getSolution().col_value, float)
