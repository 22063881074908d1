"""`optimal`: viewpoints chosen by weighted set cover (issue 13; VWSGA+'s limitation, Sec. 3.2).

VWSGA+ guarantees Eq. 4.1 coverage by construction, at the price of one vantage vertex
per few triangles of a d_hat mesh (Eq. 3.3). Here the same faces are covered by
optimisation instead:
1. the faces to see are VWSGA+'s: its Eq. 3.3 subdivision of the boundary and side
   faces, its flat-ground Steiner vertices, and (optionally) the top faces;
2. candidate viewpoints inside [z_min, min(z_max, ceiling)]: VWSGA+'s own viewpoints
   (so a cover always exists when VWSGA+ has one), every triangulation vertex and a
   lattice over the area at several altitudes (twice as fine at the top of the window), minus those inside the flight
   clearance of a polyhedron or outside the boundary, minus those that see nothing;
3. a sparse visibility matrix (element x candidate) from the ray caster with exactly
   the Eq. 4.1 rule (planner.coverage.coverage): a flat vertex is an element seen when it is in
   the FOV cone and unoccluded, a side face when one candidate sees all its corners;
4. a weighted set cover, first shrunk by exact dominance reductions
   (planner.viewpoints.cover_reduction), then: a greedy answer with redundancy elimination; the
   MILP with HiGHS from it, to the proof or a time limit, on small covers; HiGHS's
   primal heuristics (feasibility jump) beside the LP relaxation by interior point on
   large ones (a forest's); greedy with 2-for-1 swaps on request (exact=False). Every
   plan reports its lower bound (the MILP's, the LP's) and its gap.
The plan is then re-checked with planner.coverage.coverage.plan_coverage (100.00 % or PlanError).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from ..constraints import Constraints
from .cover_problem import (DEFAULT_GRID_M, DEFAULT_LEVELS, DEFAULT_TIME_LIMIT_S, ROUTE_ROUNDS,  # noqa: F401
                            CoverProblem, _lattice, _prune, cover_problem, coverable_only, shorter_route_swaps,
                            solve_cover, solve_multicover)
from .cover_reduction import reduce_multicover
from ..coverage.coverage import plan_coverage
from ..coverage.visibility import SEED, VisibilityRule, rule_record
from ..geometry.proxy import PlanError, ProxyError, ProxyMap
from ..plan import ViewpointPlan
from .vwsga import plan_vwsga

def plan_optimal(proxy: ProxyMap, constraints: Constraints, *, top_faces: bool = False,
                 time_limit: float = DEFAULT_TIME_LIMIT_S, altitude_weight: float = 0.0,
                 levels: int = DEFAULT_LEVELS, grid_m: float = DEFAULT_GRID_M,
                 exact: bool | None = None, route_weight: float = 0.0, rule: VisibilityRule = SEED) -> ViewpointPlan:
    """Fewest (cheapest) viewpoints that see VWSGA+'s faces by the Eq. 4.1 elements
    under visibility `rule` (planner.coverage.visibility; the LP bound and gap are on that rule).
    Under the seed's rule an element no candidate sees is refused; under another rule
    (robust) it is listed by name in stats["not_coverable"] and the rest are covered.
    route_weight > 0 then shortens the route without adding a viewpoint
    (shorter_route_swaps, from the boundary's first vertex at z_min: where a launch
    usually is; plan_mission sequences the result from its own launch point). It
    weighs route against count only in that a move never trades one for the other:
    every value > 0 gives the same plan, and 0 (the default) leaves the cover as solved.
    Raises PlanError naming an element no candidate sees, or if the plan falls short of
    100 % Eq. 4.1 coverage or leaves [z_min, min(z_max, ceiling)]."""
    if not time_limit > 0:
        raise PlanError(f"time_limit must be positive seconds, got {time_limit!r}")
    if not altitude_weight >= 0:
        raise PlanError(f"altitude_weight must not be negative, got {altitude_weight!r}")
    if not route_weight >= 0:
        raise PlanError(f"route_weight must not be negative, got {route_weight!r}")
    if not (isinstance(levels, int) and levels >= 1):
        raise PlanError(f"levels must be a positive integer, got {levels!r}")
    if not grid_m > 0:
        raise PlanError(f"grid_m must be positive metres, got {grid_m!r}")
    try:   # the faces to see are VWSGA+'s (its Eq. 3.3 subdivision): where it cannot plan, neither can this
        ref = plan_vwsga(proxy, constraints, variant="vwsga+", top_faces=top_faces, vantage="fewest")
    except ProxyError as exc:
        raise type(exc)(f"{exc} (optimal sees the faces VWSGA+ plans for, so it needs what VWSGA+ needs)") from None
    sub = ref.coverage_proxy
    extra = np.asarray(ref.extra_vertices, float).reshape(-1, 3)
    t0 = time.monotonic()
    raw, n_own = _lattice(sub, np.asarray(ref.points, float), extra, constraints, levels, grid_m)
    keep = _prune(sub, raw, constraints, n_own)
    surfaces = None
    if rule.name != "seed":   # the robust rule covers the surfaces' samples too (planner.coverage.surface_cover)
        from ..coverage.surface_cover import PLAN_SPACING_M, MAX_PLAN_SAMPLES, surface_samples

        surfaces = (proxy, surface_samples(proxy, PLAN_SPACING_M, max_samples=MAX_PLAN_SAMPLES))
    problem = cover_problem(sub, extra, raw[keep], constraints, top_faces=top_faces, altitude_weight=altitude_weight,
                            rule=rule, surfaces=surfaces)
    seen_by = np.diff(problem.matrix.tocsr().indptr)
    problem, blind, _ = coverable_only(problem)
    if blind and rule.name == "seed":
        raise PlanError(f"optimal: no candidate viewpoint in [{constraints.z_min:g}, "
                        f"{min(constraints.z_max, constraints.ceiling_agl):g}] m sees {blind[0]}"
                        + (f" (and {len(blind) - 1} more)" if len(blind) > 1 else "")
                        + "; widen the altitude window or the field of view")
    visibility_s = time.monotonic() - t0
    reach = 2 * min(constraints.z_max, constraints.ceiling_agl) * constraints.tan_half
    sol = solve_cover(problem, time_limit=time_limit, exact=exact, reach=reach)
    # VWSGA+'s own viewpoints (the first candidates) are a cover too: a heuristic answer
    # never flies more than they would.
    own = np.flatnonzero(problem.source < n_own)
    if problem.cost[own].sum() < sol.objective - 1e-9 and (problem.matrix[:, own].sum(axis=1) >= 1).all():
        sol = dataclasses.replace(sol, chosen=own, objective=float(problem.cost[own].sum()), method="vwsga+-vertices")
    chosen, swaps = sol.chosen, 0
    if route_weight > 0 and len(chosen) > 1:
        start = np.append(np.asarray(proxy.boundary, float)[0, :2], constraints.z_min)
        for _ in range(ROUTE_ROUNDS):   # a swap moves the tour: sequence again and retry
            chosen, made = shorter_route_swaps(problem, chosen, start)
            swaps += made
            if not made:
                break
    points = problem.candidates[chosen]
    one, n_fragile, n_added = None, 0, 0
    if surfaces is not None:   # what the band sees only exactly: three times over (planner.viewpoints.cover_repair)
        from .cover_repair import FRAGILE_TIMES, fragile_matrix, fragile_pick

        cands = raw[keep]
        n_eq41 = len(seen_by) - len(surfaces[1].xyz)
        _, e = fragile_matrix(proxy, cands, surfaces[1], constraints.tan_half, rule, seen_by[n_eq41:])
        e = e[np.diff(e.indptr) > 0]
        n_fragile = int(e.shape[0])
        # and Eq. 4.1 as the seed counts it stays whole: what the rule cannot cover, the seed's rule does
        seed = _in_columns(cover_problem(sub, extra, cands, constraints, top_faces=top_faces, rule=SEED), len(cands))
        seed_only = seed[(np.diff(seed.indptr) > 0) & (seen_by[:n_eq41] == 0)]
        start = problem.source[chosen]
        have = np.asarray(e[:, start].sum(axis=1)).ravel()
        start = np.union1d(start, fragile_pick(e, have, cands, time_limit=time_limit))
        start = np.union1d(start, _cover_missing(seed_only, start, cands, time_limit))
        if route_weight > 0:   # the swaps kept the count of a single cover: no new solve
            chosen_n = start
        else:
            one = _one_cover(problem, sp.vstack([e, seed_only]).tocsr(),
                             np.concatenate([np.minimum(FRAGILE_TIMES, np.diff(e.indptr)), np.ones(seed_only.shape[0])]),
                             cands, start, constraints, altitude_weight, time_limit)
            chosen_n = one.chosen
        chosen_n = np.union1d(chosen_n, _cover_missing(seed[np.diff(seed.indptr) > 0], chosen_n, cands, time_limit))
        n_added = max(0, len(chosen_n) - len(chosen))   # beyond the robust elements' own cover
        points = cands[chosen_n]
    robust = sol   # the robust elements' own cover, before the fragile rows
    if one is not None:   # the plan's figures are the one cover's: robust elements once, fragile samples thrice
        sol = dataclasses.replace(sol, objective=one.objective, bound=one.bound, lp_bound=one.lp_bound,
                                  method=one.method, solve_s=sol.solve_s + one.solve_s)
    stats = {
        "candidates": int(len(raw)),
        "candidates_kept": int(problem.matrix.shape[1]),
        "elements": int(problem.matrix.shape[0]),
        "visibility_nonzeros": int(problem.matrix.nnz),
        "objective": sol.objective,
        "bound": sol.bound,
        "lp_bound": sol.lp_bound,
        "gap": sol.gap,
        "time_limit_s": float(time_limit),
        "reduced": list(sol.reduced) if sol.reduced else None,   # elements, candidates, nonzeros
        "solve_s": sol.solve_s,
        "visibility_s": visibility_s,
        "altitude_weight": float(altitude_weight),
        "route_weight": float(route_weight),
        "route_swaps": int(swaps),
        "vwsga_plus_viewpoints": int(len(ref.points)),
        "d_hat": ref.stats.get("d_hat"),
        "top_faces": top_faces,
        "rule": rule_record(rule),
        "not_coverable": [b for b in blind if "sample" not in b],
        "not_coverable_samples": sum("sample" in b for b in blind),
        "surface_samples": 0 if surfaces is None else int(len(surfaces[1].xyz)),
        "fragile_added": int(n_added),
        "robust_objective": robust.objective,   # the robust elements alone: their cover and its bound
        "robust_bound": robust.bound,
        "fragile_samples": n_fragile,   # rows of the one cover seen FRAGILE_TIMES times (each as often as it can be)
        "one_cover": one is not None,
    }
    plan = ViewpointPlan(algorithm="optimal", points=points, extra_vertices=ref.extra_vertices,
                         method=sol.method, stats=stats, coverage_proxy=sub)
    check_optimal(proxy, plan, constraints, top_faces=top_faces, rule=rule)
    return plan


def _one_cover(problem: CoverProblem, e: sp.csr_matrix, demand: np.ndarray, cands: np.ndarray, start: np.ndarray,
               constraints: Constraints, altitude_weight: float, time_limit: float):
    """The robust rule's one set cover: every element the band sees robustly once (the
    rows of `problem`) and each row of `e` (over `cands`: the fragile samples, and the
    Eq. 4.1 elements only the seed's rule sees) `demand` times, solved together
    (solve_multicover) from `start` (the robust cover and its fragile rounds, indices
    into `cands`), so its bound is the bound of everything the plan is asked to see;
    first shrunk by the dominance rules that stay exact for a demand above 1
    (cover_reduction.reduce_multicover). CoverSolution, `chosen` indexing `cands`."""
    n = len(cands)
    robust = _in_columns(problem, n)
    z = cands[:, 2]
    cost = 1.0 + altitude_weight * (z - constraints.z_min) / (constraints.z_max - constraints.z_min)
    rows, cols = reduce_multicover(robust, e, cost)
    posed = np.union1d(cols, start)
    matrix = sp.vstack([robust[rows], e.astype(np.float64)]).tocsc()[:, posed]
    cost = cost[posed]
    need = np.concatenate([np.ones(len(rows)), np.asarray(demand, float)])
    sol = solve_multicover(matrix, cost, need, np.searchsorted(posed, start), time_limit=time_limit)
    return dataclasses.replace(sol, chosen=posed[sol.chosen])


def _in_columns(problem: CoverProblem, n: int) -> sp.csr_matrix:
    """`problem`'s matrix (elements x its kept candidates) over all n candidates it was made from."""
    a = problem.matrix.tocsr()
    return sp.csr_matrix((a.data, problem.source[a.indices], a.indptr), shape=(a.shape[0], n))


def _cover_missing(a: sp.csr_matrix, have: np.ndarray, cands: np.ndarray, time_limit: float) -> np.ndarray:
    """Candidate indices (columns of `a`) to add to `have` so that every row of `a` with
    an entry is seen (a small set cover over the rows `have` misses)."""
    missed = np.flatnonzero((np.asarray(a[:, have].sum(axis=1)).ravel() == 0) & (np.diff(a.indptr) > 0))
    if not len(missed):
        return np.zeros(0, np.int64)
    rest = a[missed]
    used = np.flatnonzero(np.diff(rest.tocsc().indptr) > 0)
    small = CoverProblem(cands[used], np.ones(len(used)), sp.csc_matrix(rest[:, used], dtype=np.float64),
                         [f"element {i}" for i in missed])
    return used[solve_cover(small, time_limit=time_limit).chosen]


def check_optimal(proxy: ProxyMap, plan: ViewpointPlan, constraints: Constraints, *, top_faces: bool = False,
                  rule: VisibilityRule = SEED) -> None:
    """The invariant: 100.00 % Eq. 4.1 coverage under `rule` of every element not
    listed as not coverable, every altitude inside [z_min, min(z_max, ceiling)]."""
    top = min(constraints.z_max, constraints.ceiling_agl)
    z = plan.points[:, 2]
    if len(z) and (z.min() < constraints.z_min - 1e-9 or z.max() > top + 1e-9):
        raise PlanError(f"optimal: a viewpoint at {z.min():.2f}..{z.max():.2f} m leaves [{constraints.z_min:g}, {top:g}] m")
    report = plan_coverage(proxy, plan, constraints.alpha_deg, include_top_faces=top_faces, rule=rule)
    excused = len(plan.stats.get("not_coverable", ()))
    if report.faces_seen + report.vertices_seen + excused < report.faces_total + report.vertices_total:
        missed = report.missed_faces(plan.coverage_proxy or proxy)
        raise PlanError(f"optimal: Eq. 4.1 coverage {report.percent:.2f} % < 100 %"
                        + (f"; first unseen face: {missed[0]}" if missed else ""))
