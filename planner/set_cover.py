"""The weighted set cover as a 0-1 program solved by HiGHS: what optimal's viewpoint
selection (planner/optimal.py) and the vantage hitting set (planner/vantage.py) solve."""
from __future__ import annotations

import highspy
import numpy as np
import scipy.sparse as sp


def highs_cover(matrix: sp.csc_matrix, cost: np.ndarray, *, integer: bool, time_limit: float,
                start: list[int] | None = None, max_nodes: int | None = None):
    """Solve min cost.x s.t. matrix x >= 1, 0 <= x <= 1 (integer or relaxed) with HiGHS
    under `time_limit` seconds, one thread (reproducible), from the cover `start` when
    given, and within `max_nodes` branch-and-bound nodes when given; (the Highs object
    after the run, x)."""
    m, n = matrix.shape
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_ = cost
    lp.col_lower_, lp.col_upper_ = np.zeros(n), np.ones(n)
    lp.row_lower_, lp.row_upper_ = np.ones(m), np.full(m, highspy.kHighsInf)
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
    h.passModel(lp)
    if integer and start is not None:
        x0 = np.zeros(n)
        x0[start] = 1.0
        sol = highspy.HighsSolution()
        sol.col_value = list(x0)
        h.setSolution(sol)
    h.run()
    return h, np.asarray(h.getSolution().col_value, float)
