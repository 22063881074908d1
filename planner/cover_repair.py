"""Repair of a plan for a visibility rule it was not built for (issue 22).

VWSGA, VWSGA-capped and VWSGA+ keep the seed's construction (Sec. 3.1-3.2), which
guarantees Eq. 4.1 at the exact vantage vertices. Under the robust rule
(planner.visibility) some elements are then missed; the repair adds the fewest
viewpoints it can for them: a small weighted set cover (HiGHS, planner.optimal's
solve_cover) over candidate viewpoints in the altitude band [z_min, min(z_max,
ceiling)] (optimal's lattice, pruned by the clearance), restricted to the missed
elements that some candidate sees: Eq. 4.1's, and the side and ground samples the
robust planners cover (planner.surface_cover). The others are not coverable from the band under
the rule, and are listed by name.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from .constraints import Constraints
from .optimal import DEFAULT_GRID_M, DEFAULT_LEVELS, CoverProblem, _lattice, _prune, cover_problem, solve_cover
from .plan import ViewpointPlan
from .proxy import ProxyMap
from .surface_cover import MAX_PLAN_SAMPLES, PLAN_SPACING_M, sample_matrix, surface_samples
from .visibility import VisibilityRule, element_pairs, rule_record

REPAIR_TIME_LIMIT_S = 5.0
REPAIR_GRID_M = 2.0   # the repair's lattice: a few viewpoints for what the seed's vertices miss need no finer


def band_candidates(sub: ProxyMap, extra: np.ndarray, constraints: Constraints, *, levels: int = DEFAULT_LEVELS,
                    grid_m: float = DEFAULT_GRID_M) -> np.ndarray:
    """Candidate viewpoints in the altitude band: optimal's lattice, inside the boundary
    and clear of every polyhedron by the clearance."""
    raw, _ = _lattice(sub, np.zeros((0, 3)), extra, constraints, levels, grid_m)
    return raw[_prune(sub, raw, constraints, 0)]


def repair_plan(proxy: ProxyMap, plan: ViewpointPlan, constraints: Constraints, rule: VisibilityRule, *,
                top_faces: bool = False, levels: int = DEFAULT_LEVELS, grid_m: float = REPAIR_GRID_M,
                time_limit: float = REPAIR_TIME_LIMIT_S) -> ViewpointPlan:
    """`plan` with the fewest band viewpoints added (by set cover) that make it see,
    under `rule`, every element of its own Eq. 4.1 layout that the band can see.
    stats: repair_added, not_coverable (names), rule, repair_s, repair_method."""
    t0 = time.monotonic()
    sub = plan.coverage_proxy or proxy
    extra = np.asarray(plan.extra_vertices, float).reshape(-1, plan.extra_vertices.shape[-1] if len(
        plan.extra_vertices) else 3)
    extra = extra if extra.shape[1] == 3 else np.column_stack([extra, np.zeros(len(extra))])
    views = plan.points if plan.camera_points is None else plan.camera_points
    samples = surface_samples(proxy, PLAN_SPACING_M, max_samples=MAX_PLAN_SAMPLES)
    have, _, _, _ = element_pairs(sub, views, constraints.tan_half, rule, extra_vertices=extra[:, :2],
                                  include_top_faces=top_faces)
    have = sp.hstack([have, sample_matrix(proxy, views, samples, constraints.tan_half, rule).T]).tocsr()
    covered = np.asarray(have.sum(axis=0)).ravel() > 0
    cands = band_candidates(sub, extra, constraints, levels=levels, grid_m=grid_m)
    problem = cover_problem(sub, extra, cands, constraints, top_faces=top_faces, rule=rule,
                            surfaces=(proxy, samples))
    seen_by = np.diff(problem.matrix.tocsr().indptr)
    names = problem.names
    blind = [names[i] for i in np.flatnonzero((seen_by == 0) & ~covered)]
    need = np.flatnonzero((seen_by > 0) & ~covered)
    added, method = np.zeros((0, 3)), "none needed"
    if len(need):
        a = problem.matrix.tocsr()[need]
        used = np.flatnonzero(np.diff(a.tocsc().indptr) > 0)
        small = CoverProblem(problem.candidates[used], problem.cost[used], sp.csc_matrix(a[:, used]),
                             [names[i] for i in need])
        sol = solve_cover(small, time_limit=time_limit)
        added, method = small.candidates[sol.chosen], sol.method
    # What the band sees robustly is covered; what it sees only exactly, twice over.
    n_eq41 = problem.matrix.shape[0] - len(samples.xyz)
    fragile = fragile_cover(proxy, np.concatenate([views, added]), cands, samples, constraints.tan_half, rule,
                            seen_by[n_eq41:])
    added = np.concatenate([added, fragile])
    stats = {**plan.stats, "rule": rule_record(rule), "repair_added": int(len(added)), "repair_method": method,
             "fragile_added": int(len(fragile)),
             "not_coverable": [b for b in blind if "sample" not in b],
             "not_coverable_samples": sum("sample" in b for b in blind), "surface_samples": int(len(samples.xyz)),
             "repair_candidates": int(len(cands)), "repair_s": time.monotonic() - t0}
    points = np.concatenate([np.asarray(plan.points, float), added]) if len(added) else plan.points
    camera = None if plan.camera_points is None else np.concatenate([plan.camera_points, added])
    return dataclasses.replace(plan, points=points, camera_points=camera, stats=stats)


FRAGILE_TIMES = 3   # each fragile sample seen from this many viewpoints (a shift rarely breaks two)


def fragile_cover(proxy: ProxyMap, points: np.ndarray, cands: np.ndarray, samples, tan_half: float,
                  rule: VisibilityRule, robust_seen_by: np.ndarray, *, times: int = FRAGILE_TIMES,
                  time_limit: float = REPAIR_TIME_LIMIT_S) -> np.ndarray:
    """(a, 3) band viewpoints to add so that every fragile sample (no band viewpoint sees
    it under `rule`, some sees it exactly: from the viewpoint itself, its face from the
    front at >= the incidence) is seen exactly from `times` viewpoints of the plan:
    what no tolerance can promise, a flight still sees unless every one of them misses."""
    from .coverage_check import seen_rule

    exact = seen_rule(rule)
    e = sample_matrix(proxy, cands, samples, tan_half, exact).tocsr()         # samples x candidates
    have = np.asarray(sample_matrix(proxy, points, samples, tan_half, exact).sum(axis=1)).ravel()
    fragile = (robust_seen_by == 0) & (np.diff(e.indptr) > 0)
    added: list[int] = []
    for _ in range(times):
        count = have + (np.asarray(e[:, added].sum(axis=1)).ravel() if added else 0)
        need = np.flatnonzero(fragile & (count < times))
        if not len(need):
            break
        a = e[need]
        if added:
            a = a.tolil()
            a[:, added] = 0
            a = a.tocsr()
            a.eliminate_zeros()
        seen = np.diff(a.indptr) > 0
        need, a = need[seen], a[seen]
        if not len(need):
            break
        used = np.flatnonzero(np.diff(a.tocsc().indptr) > 0)
        small = CoverProblem(cands[used], np.ones(len(used)), sp.csc_matrix(a[:, used].astype(float)),
                             [f"sample {i}" for i in need])
        added += used[solve_cover(small, time_limit=time_limit).chosen].tolist()
    return cands[np.array(sorted(set(added)), np.int64)] if added else np.zeros((0, 3))
