"""The seed's SMT formulation of sorties (Appendix B), solved by z3's Optimize: the
baseline the VRP solver (planner/operations/sorties.py) is measured against, for small
instances (a few dozen viewpoints at most).

As the seed writes it, for K sorties: every viewpoint belongs to one subset V^k
(Eq. B.1) which is flown as a closed circuit of length d_k (Eq. B.2); h_k is the
distance from the sortie's home to the nearest of its viewpoints (Eq. B.3); each
sortie must satisfy t_k = 2 h_k / v_h + d_k / v_s < T_max (Eq. B.4), and the total
time sum t_k is minimised (Eq. B.5). The circuits are successor variables with one
root per sortie and Miller-Tucker-Zemlin orders (every circuit holds its root, so no
stray sub-circuit survives). T_max is what the energy budget buys in level flight at
cruise speed once the takeoff climb and the landing descent at home are paid: Eq. B.4
counts only the distances h_k and d_k, and on a small map those vertical phases are a
third of a sortie. Stops, turns and braking at each waypoint remain outside Eq. B.4,
so planner/operations/sorties.py measures every SMT route under the energy model and solves
again with a smaller T_max while one overdraws. The seed's tiling of large graphs (Eq. B.7-B.10) is not needed at the
sizes z3 can take whole.

A circuit is flown from its home to its root, round the circuit, and home from the
last viewpoint before the root (never longer than the seed's out-and-back from the
root, by the triangle inequality).
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .budget import RTL_RETURN_ALT_M, FlightModel


@dataclass(frozen=True)
class SmtAnswer:
    """status: "optimal" (proven), "feasible" (the best found when time ran out),
    "unsat" (no K sorties can satisfy Eq. B.4) or "timeout" (nothing found in time).
    routes: (home, circuit from its root) per sortie; objective: sum t_k (s)."""

    status: str
    routes: tuple[tuple[int, tuple[int, ...]], ...] = ()
    objective_s: float | None = None


def solve_smt(stops, homes_xyz: np.ndarray, model: FlightModel, budget_j: float, *, k: int | None,
              time_limit_s: float, takeoff_m: float, at_least: int = 1) -> list[tuple[int, tuple[int, ...]]] | None:
    """Routes as (home, stops in flying order) for exactly `k` sorties, or for the fewest
    K >= `at_least` (the caller's lower bound, planner.operations.sorties.lower_bound_k) that z3
    finds feasible, trying the next K only when z3 proves K unsatisfiable; None when it
    proves none or runs out of `time_limit_s` (per K) before it finds one."""
    vertical = model.takeoff(takeoff_m).energy_j + model.landing(max(takeoff_m, RTL_RETURN_ALT_M)).energy_j
    t_max = max(budget_j - vertical, 0.0) / model.flying_j_per_s(model.cruise_ms)
    first = k if k is not None else max(at_least, 1)
    for kk in ([k] if k is not None else range(first, stops.n + 1)):
        answer = smt_sorties(stops.xyz, homes_xyz, kk, t_max, model.cruise_ms, model.transit_ms, time_limit_s)
        if answer.routes:
            return list(answer.routes)
        if answer.status == "timeout":
            return None
    return None
    return None


def smt_sorties(points: np.ndarray, homes: np.ndarray, k: int, t_max_s: float, v_s: float, v_h: float,
                time_limit_s: float) -> SmtAnswer:
    """Eq. B.1-B.5 for `k` sorties over (n, 3) `points` from (h, 3) `homes` (v_s, v_h
    in m/s, T_max in s), solved by z3 within `time_limit_s`."""
    import z3

    points, homes = np.asarray(points, float), np.asarray(homes, float)
    n, h = len(points), len(homes)
    if k < 1 or k > n:
        return SmtAnswer("unsat")
    dist = np.linalg.norm(points[:, None] - points[None], axis=2)
    reach = np.linalg.norm(homes[:, None] - points[None], axis=2)
    q = lambda x: z3.RealVal(Fraction(round(float(x), 3)).limit_denominator(1000))   # noqa: E731

    a = [z3.Int(f"a{i}") for i in range(n)]             # the sortie of viewpoint i (Eq. B.1)
    s = [[z3.Bool(f"s{i}_{j}") for j in range(n)] for i in range(n)]   # j follows i on its circuit
    root = [z3.Bool(f"r{i}") for i in range(n)]
    u = [z3.Int(f"u{i}") for i in range(n)]             # position on the circuit from its root
    home = [z3.Int(f"b{c}") for c in range(k)]          # the home of sortie c (Eq. B.3)
    first = [z3.Int(f"f{c}") for c in range(k)]         # the index of sortie c's root
    opt = z3.Optimize()
    opt.set("timeout", int(time_limit_s * 1000))
    for i in range(n):
        opt.add(a[i] >= 0, a[i] < k, u[i] >= 0, u[i] < n)
        opt.add(z3.PbEq([(s[i][j], 1) for j in range(n)], 1), z3.PbEq([(s[j][i], 1) for j in range(n)], 1))
        opt.add(z3.Implies(s[i][i], root[i]), z3.Implies(root[i], u[i] == 0))
        for j in range(n):
            if i != j:
                opt.add(z3.Implies(s[i][j], a[i] == a[j]))
                opt.add(z3.Implies(z3.And(s[i][j], z3.Not(root[j])), u[j] == u[i] + 1))
    t_total = []
    for c in range(k):
        opt.add(home[c] >= 0, home[c] < h)
        opt.add(z3.PbEq([(z3.And(root[i], a[i] == c), 1) for i in range(n)], 1))   # one circuit each, none empty
        for i in range(n):
            opt.add((first[c] == i) == z3.And(root[i], a[i] == c))
        if c:
            opt.add(first[c - 1] < first[c])   # sorties in the order of their roots: no symmetric twins
        d_k = z3.Sum([z3.If(z3.And(s[i][j], a[i] == c), q(dist[i, j]), 0) for i in range(n) for j in range(n)
                      if i != j] or [z3.RealVal(0)])   # Eq. B.2
        h_k = z3.Sum([z3.If(z3.And(root[i], a[i] == c, home[c] == m), q(reach[m, i]), 0)
                      for i in range(n) for m in range(h)])   # Eq. B.3, the optimiser picks the nearest
        t_k = 2 * h_k / q(v_h) + d_k / q(v_s)   # Eq. B.4
        opt.add(t_k < q(t_max_s))
        t_total.append(t_k)
    opt.minimize(z3.Sum(t_total))   # Eq. B.5
    verdict = opt.check()
    if verdict == z3.unsat:
        return SmtAnswer("unsat")
    try:
        m = opt.model()
    except z3.Z3Exception:
        return SmtAnswer("timeout")
    if verdict != z3.sat and not len(m):
        return SmtAnswer("timeout")
    value = lambda e: m.eval(e, model_completion=True)   # noqa: E731
    successor = [next(j for j in range(n) if z3.is_true(value(s[i][j]))) for i in range(n)]
    routes = []
    for c in range(k):
        r = value(first[c]).as_long()
        circuit, i = [r], successor[r]
        while i != r:
            circuit.append(i)
            i = successor[i]
        routes.append((value(home[c]).as_long(), tuple(circuit)))
    total = value(z3.Sum(t_total))
    return SmtAnswer("optimal" if verdict == z3.sat else "feasible", tuple(routes), float(total.as_fraction()))
