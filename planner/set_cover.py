"""The weighted set cover as a 0-1 program solved by HiGHS: what optimal's viewpoint
selection (planner/optimal.py) and the vantage hitting set (planner/vantage.py) solve."""
from __future__ import annotations

import time

import highspy
import numpy as np
import scipy.sparse as sp


def highs_cover(matrix: sp.csc_matrix, cost: np.ndarray, *, integer: bool, time_limit: float,
                start: list[int] | None = None, max_nodes: int | None = None, stall_s: float | None = None,
                interior_point: bool = False):
    """Solve min cost.x s.t. matrix x >= 1, 0 <= x <= 1 (integer or relaxed) with HiGHS
    under `time_limit` seconds, one thread (reproducible), from the cover `start` when
    given, and within `max_nodes` branch-and-bound nodes when given; (the Highs object
    after the run, x).
    stall_s: the MILP also stops when its best cover has not improved for this long
    (HiGHS checks between its stages: the root LP is not cut short).
    interior_point: the LP (the MILP's root LP) by interior point, without crossover for
    an LP: a large cover's LP is highly degenerate, which the simplex method crawls
    through (the 16 ha stand's reduced cover: 1.7 s against 14.5 s)."""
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
    if interior_point:
        h.setOptionValue("mip_lp_solver" if integer else "solver", "ipm")
        if not integer:
            h.setOptionValue("run_crossover", "off")
    h.passModel(lp)
    if integer and start is not None:
        x0 = np.zeros(n)
        x0[start] = 1.0
        sol = highspy.HighsSolution()
        sol.col_value = list(x0)
        h.setSolution(sol)
    if integer and stall_s is not None:
        _stop_when_stalled(h, stall_s)
    h.run()
    return h, np.asarray(h.getSolution().col_value, float)


def _stop_when_stalled(h: highspy.Highs, stall_s: float) -> None:
    """Interrupt the MILP once its best cover is stall_s seconds old."""
    last = [time.monotonic()]

    def improved(_event):
        last[0] = time.monotonic()

    def check(event):
        if time.monotonic() - last[0] > stall_s:
            event.interrupt()

    h.cbMipImprovingSolution.subscribe(improved)
    h.cbMipInterrupt.subscribe(check)
