"""The weighted set cover of candidate viewpoints that `optimal` (planner/viewpoints/optimal.py)
solves and the repairs (planner/viewpoints/cover_repair.py) reuse: the candidate lattice in the
altitude window, the element x candidate visibility problem under a rule, and its
solution (exact reductions, greedy with redundancy elimination, HiGHS's MILP or its
heuristics beside an LP bound), each answer with its lower bound and gap.
"""
from __future__ import annotations

import dataclasses
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import shapely
from shapely.geometry import Polygon

from ..constraints import Constraints
from ..coverage.eq41_elements import eq41_targets
from ..coverage.visibility import SEED, VisibilityRule, element_pairs
from ..geometry.clearance import point_clearance
from ..geometry.proxy import ProxyMap
from ..route.route import sequence
from .cover_reduction import reduce_cover
from .set_cover import highs_cover

DEFAULT_TIME_LIMIT_S = 10.0    # a plan in seconds: the pycrown stand's MILP finds 162 at 2.9 s, proves it at 43 s
DEFAULT_LEVELS = 3              # lattice altitudes between z_min and the top of the window
DEFAULT_GRID_M = 1.0            # lattice spacing, widened so the lattice stays under MAX_LATTICE
MAX_LATTICE = 20_000
EXACT_MAX_NONZEROS = 20_000     # (of the reduced matrix) the MILP is run to the proof up to this size
HEURISTIC_TIME_LIMIT_S = 1.0    # above it, HiGHS's heuristics run under this limit (see _heuristic_cover)
ROUTE_ROUNDS = 3                # route_weight: rounds of shorter_route_swaps at most


@dataclass(frozen=True, eq=False)
class CoverProblem:
    """matrix: (elements x candidates) sparse 0/1, CSC; cost (n,) of each candidate;
    names: one readable name per element (for the refusal of an unseeable one);
    source (n,): each candidate's index in the candidates cover_problem was given."""

    candidates: np.ndarray
    cost: np.ndarray
    matrix: sp.csc_matrix
    names: list[str]
    source: np.ndarray | None = None


@dataclass(frozen=True)
class CoverSolution:
    """chosen: candidate indices; objective: their total cost; bound: a proven lower
    bound on the optimum (the MILP's dual bound, which starts at the LP relaxation's;
    the LP relaxation's when the MILP is not run to the proof; at least a
    disjoint-element packing bound); gap = (objective - bound) / objective; method names
    what found `chosen` ("milp-highs" proven optimal, "milp-highs-timelimit" stopped by
    the time limit, "milp-highs-heuristic" HiGHS's primal heuristics on a large cover,
    "greedy-local" greedy with redundancy elimination and swaps; plan_optimal's
    "vwsga+-vertices": VWSGA+'s own viewpoints, where they were fewer)."""

    chosen: np.ndarray
    objective: float
    bound: float
    method: str
    lp_bound: float | None
    solve_s: float
    reduced: tuple[int, int, int] | None = None   # the reduced cover's (elements, candidates, nonzeros)

    @property
    def gap(self) -> float:
        return max(0.0, (self.objective - self.bound) / self.objective) if self.objective > 0 else 0.0


def _targets(sub: ProxyMap, extra: np.ndarray, top_faces: bool):
    """Eq. 4.1's points and faces over the subdivided proxy, as planner.coverage.coverage counts
    them (eq41_targets), with a readable name for each element (flat vertices, then faces)."""
    counted, pts, faces, face_poly, face_side = eq41_targets(sub, extra_vertices=extra[:, :2],
                                                             include_top_faces=top_faces)
    labels = [ph.name or f"polyhedron {p}" for p, ph in enumerate(sub.polyhedra)]
    names = [f"ground vertex ({x:.2f}, {y:.2f})" for x, y, _ in counted] + \
        [f"{labels[p]} top" if side < 0 else f"{labels[p]} side piece {side} (of the Eq. 3.3 subdivision)"
         for p, side in zip(face_poly, face_side)]
    return pts, len(counted), faces, names


def _lattice(sub: ProxyMap, vwsga_points: np.ndarray, extra: np.ndarray, constraints: Constraints,
             levels: int, grid_m: float) -> tuple[np.ndarray, int]:
    """Candidate viewpoints before pruning (see the module docstring), and how many of
    them, first, are VWSGA+'s own."""
    top = min(constraints.z_max, constraints.ceiling_agl)
    zs = np.linspace(constraints.z_min, top, max(1, levels))
    ring = np.asarray(sub.boundary, float)[:, :2]
    lo, hi = ring.min(0), ring.max(0)
    # The top of the window has the widest cones, which a count prefers: it gets a lattice
    # twice as fine (four times the points) as the lower levels.
    step = max(grid_m, math.sqrt(np.prod(hi - lo) * (len(zs) + 3) / MAX_LATTICE))
    mesh = np.concatenate([ring, extra[:, :2]] + [np.asarray(ph.bottom, float)[:, :2] for ph in sub.polyhedra]
                          + [np.asarray(ph.top, float)[:, :2] for ph in sub.polyhedra])
    # A forest's mesh (every polyhedron vertex) at every level would outnumber the lattice
    # many times over: past MAX_LATTICE in all, it stands at the top level only.
    mesh_everywhere = len(mesh) * len(zs) <= MAX_LATTICE
    cands = []
    for z in zs:
        d = step / 2 if z == zs[-1] else step
        gx, gy = np.arange(lo[0], hi[0] + 1e-9, d), np.arange(lo[1], hi[1] + 1e-9, d)
        grid = np.array(np.meshgrid(gx, gy)).reshape(2, -1).T
        here = mesh if mesh_everywhere or z == zs[-1] else np.zeros((0, 2))
        xy = np.unique(np.round(np.concatenate([grid, here]), 6), axis=0)
        cands.append(np.column_stack([xy, np.full(len(xy), z)]))
    cands = np.concatenate(cands)
    own = vwsga_points[vwsga_points[:, 2] <= top + 1e-9]
    return np.concatenate([own, cands]), len(own)


def _prune(sub: ProxyMap, cands: np.ndarray, constraints: Constraints, n_keep: int) -> np.ndarray:
    """Indices of candidates inside the boundary and at least the clearance from every
    polyhedron (so the route's repairs never move them); the first n_keep (VWSGA+'s own
    viewpoints) are kept whatever their clearance, as VWSGA+ flies them."""
    area = Polygon(np.asarray(sub.boundary, float)[:, :2]).buffer(1e-6)
    ok = shapely.contains_xy(area, cands[:, 0], cands[:, 1])
    if constraints.clearance > 0 and sub.polyhedra:
        dist, _ = point_clearance(cands, sub, horizon=constraints.clearance)
        ok &= dist >= constraints.clearance
    ok[:n_keep] = True
    return np.flatnonzero(ok)


def cover_problem(sub: ProxyMap, extra: np.ndarray, cands: np.ndarray, constraints: Constraints, *,
                  top_faces: bool = False, altitude_weight: float = 0.0, rule: VisibilityRule = SEED,
                  surfaces: tuple | None = None) -> CoverProblem:
    """The visibility matrix of Eq. 4.1 (element x candidate) under `rule`
    (planner.coverage.visibility: a flat vertex where the rule sees it, a face where one
    candidate sees all its corners and passes the rule's incidence test) and each
    candidate's cost 1 + altitude_weight x (z - z_min) / (z_max - z_min). Candidates
    that see nothing are dropped. surfaces: (proxy, SurfaceSamples) whose samples are
    elements too, after Eq. 4.1's (planner.coverage.surface_cover: what the robust rule covers)."""
    _, _, _, names = _targets(sub, extra, top_faces)
    seen, _, _, _ = element_pairs(sub, np.asarray(cands, float), constraints.tan_half, rule,
                                  extra_vertices=extra[:, :2], include_top_faces=top_faces)
    if surfaces is not None:
        from ..coverage.surface_cover import sample_matrix, sample_names

        where, samples = surfaces
        seen = sp.hstack([seen, sample_matrix(where, cands, samples, constraints.tan_half, rule).T]).tocsr()
        names = names + sample_names(where, samples)
    kept = np.flatnonzero(np.diff(seen.tocsr().indptr) > 0)
    matrix = sp.csc_matrix(seen.tocsr()[kept].T.astype(np.float64))
    z = cands[kept, 2]
    cost = 1.0 + altitude_weight * (z - constraints.z_min) / (constraints.z_max - constraints.z_min)
    return CoverProblem(cands[kept], cost, matrix, names, kept)


def coverable_only(problem: CoverProblem) -> tuple[CoverProblem, list[str], np.ndarray]:
    """The problem over the elements some candidate sees, the names of the others (not
    coverable from the band under the rule) and the kept element rows."""
    seen_by = np.diff(problem.matrix.tocsr().indptr)
    rows = np.flatnonzero(seen_by > 0)
    blind = [problem.names[i] for i in np.flatnonzero(seen_by == 0)]
    sub = dataclasses.replace(problem, matrix=sp.csc_matrix(problem.matrix.tocsr()[rows]),
                              names=[problem.names[i] for i in rows])
    return sub, blind, rows


def _greedy(a_csr: sp.csr_matrix, a_csc: sp.csc_matrix, cost: np.ndarray) -> list[int]:
    """Chvatal's greedy: the candidate with the most newly seen elements per unit cost."""
    gain = np.diff(a_csc.indptr).astype(float)
    covered = np.zeros(a_csr.shape[0], dtype=bool)
    chosen = []
    while not covered.all():
        j = int(np.argmax(gain / cost))
        chosen.append(j)
        new = a_csc.indices[a_csc.indptr[j]:a_csc.indptr[j + 1]]
        new = new[~covered[new]]
        covered[new] = True
        np.subtract.at(gain, a_csr[new].indices, 1.0)
    return chosen


def _drop_redundant(a_csc: sp.csc_matrix, cost: np.ndarray, chosen: list[int], count: np.ndarray,
                    demand: np.ndarray | None = None) -> list[int]:
    """Remove chosen candidates all of whose elements the other chosen ones see (as many
    times as `demand` asks, once by default), dearest first."""
    keep = list(chosen)
    for j in sorted(chosen, key=lambda j: -cost[j]):
        col = a_csc.indices[a_csc.indptr[j]:a_csc.indptr[j + 1]]
        if (count[col] - (1 if demand is None else demand[col])).min(initial=1) >= 1:
            count[col] -= 1
            keep.remove(j)
    return keep


def _swaps(a_csr, a_csc, cost, chosen: list[int], reach: float, cands: np.ndarray, deadline: float) -> list[int]:
    """2-for-1 moves: replace two nearby chosen candidates by one cheaper candidate that
    sees every element only they saw; repeat until none helps or the deadline passes."""
    chosen = list(chosen)
    count = np.asarray(a_csc[:, chosen].sum(axis=1)).ravel()
    improved = True
    while improved and time.monotonic() < deadline:
        improved = False
        for ia in range(len(chosen)):
            for ib in range(ia + 1, len(chosen)):
                a, b = chosen[ia], chosen[ib]
                if np.hypot(*(cands[a, :2] - cands[b, :2])) > 2 * reach:
                    continue
                ca = a_csc.indices[a_csc.indptr[a]:a_csc.indptr[a + 1]]
                cb = a_csc.indices[a_csc.indptr[b]:a_csc.indptr[b + 1]]
                lost = count.copy()
                lost[ca] -= 1
                lost[cb] -= 1
                need = np.flatnonzero(lost == 0)
                if not len(need):  # both redundant: _drop_redundant takes them
                    continue
                hits = np.bincount(a_csr[need].indices, minlength=a_csc.shape[1])
                fits = np.flatnonzero((hits == len(need)) & (cost < cost[a] + cost[b] - 1e-9))
                if not len(fits):
                    continue
                c = int(fits[np.argmin(cost[fits])])
                cc = a_csc.indices[a_csc.indptr[c]:a_csc.indptr[c + 1]]
                count = lost
                count[cc] += 1
                chosen = [j for j in chosen if j not in (a, b)] + [c]
                improved = True
                break
            if improved or time.monotonic() > deadline:
                break
        chosen = _drop_redundant(a_csc, cost, chosen, count)
    return chosen


def solve_cover(problem: CoverProblem, *, time_limit: float = DEFAULT_TIME_LIMIT_S, exact: bool | None = None,
                reach: float = math.inf) -> CoverSolution:
    """The dominance reductions first (planner.viewpoints.cover_reduction: the same optimum over a
    fraction of the matrix), then greedy + redundancy elimination, then by `exact`:
    - True (by default when the reduced matrix has at most EXACT_MAX_NONZEROS): the
      MILP from that cover until proven optimal or `time_limit`; its dual bound;
    - None on a larger matrix: HiGHS's primal heuristics (_heuristic_cover) for the
      cover, and at the same time, on the other core, the LP relaxation by interior
      point for the bound (_lp_bound); a MILP there spends seconds on its root LP
      alone, then crawls (the 16 ha stand: 785 viewpoints at 60 s, 777 this way in 1.5 s);
    - False: 2-for-1 swaps from the greedy cover (until time_limit / 4) and the LP bound.
    reach: how far apart (xy) two candidates can both see one element (limits swaps)."""
    import highspy

    t0 = time.monotonic()
    rows, cols = reduce_cover(problem.matrix, problem.cost)
    a_csr = problem.matrix.tocsr()[rows][:, cols]
    a_csc = a_csr.tocsc()
    cost = problem.cost[cols]
    chosen = _greedy(a_csr, a_csc, cost)
    count = np.asarray(a_csc[:, chosen].sum(axis=1)).ravel()
    best, method = np.array(sorted(_drop_redundant(a_csc, cost, chosen, count))), "greedy-local"
    bound, lp_bound = _packing_bound(a_csr, cost), None
    heuristic = exact is None and a_csc.nnz > EXACT_MAX_NONZEROS
    if exact is False:
        best = np.array(sorted(_swaps(a_csr, a_csc, cost, list(best), reach, problem.candidates[cols],
                                      t0 + max(1.0, time_limit / 4))))
        lp_bound = _lp_bound(a_csc, cost, max(1.0, time_limit - (time.monotonic() - t0)))
    elif heuristic:
        with ThreadPoolExecutor(max_workers=2) as pool:   # HiGHS lets go of the GIL while it solves
            bounding = pool.submit(_lp_bound, a_csc, cost, time_limit)
            found = _heuristic_cover(a_csc, cost, best, min(HEURISTIC_TIME_LIMIT_S, time_limit))
            lp_bound = bounding.result()
        if found is not None and cost[found].sum() < cost[best].sum() - 1e-9:
            best, method = found, "milp-highs-heuristic"
    elif time.monotonic() - t0 < time_limit:
        h, x = highs_cover(a_csc, cost, integer=True, time_limit=time_limit - (time.monotonic() - t0),
                           start=list(best))
        info = h.getInfo()
        proven = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
        pick = _found_cover(h, x, a_csc)
        if pick is not None and (proven or cost[pick].sum() < cost[best].sum() - 1e-9):
            best, method = pick, "milp-highs" if proven else "milp-highs-timelimit"
        # The MILP's dual bound starts at its root LP relaxation's, so no separate LP is solved.
        dual = info.objective_function_value if proven else info.mip_dual_bound
        if math.isfinite(dual):
            bound = max(bound, dual)
    if lp_bound is not None:
        bound = max(bound, lp_bound)
    objective = float(cost[best].sum())
    if bool(np.all(cost == cost[0])):  # a count is an integer: so is its bound
        bound = math.ceil(bound / cost[0] - 1e-6) * cost[0]
    return CoverSolution(cols[best], objective, float(min(bound, objective)), method, lp_bound,
                         time.monotonic() - t0, reduced=(len(rows), len(cols), int(a_csc.nnz)))


def _heuristic_cover(a_csc: sp.csc_matrix, cost: np.ndarray, start: np.ndarray, limit: float) -> np.ndarray | None:
    """HiGHS's MIP solver run for its primal heuristics: no presolve, so its feasibility
    jump (a local search over the 0-1 cover) starts at once and runs to its own effort
    limit before the first time check; a short `limit` then stops the run before the
    root LP. The cover it returns, without its redundant candidates (None if none)."""
    h, x = highs_cover(a_csc, cost, integer=True, time_limit=limit, start=list(start), presolve=False)
    pick = _found_cover(h, x, a_csc)
    if pick is None:
        return None
    count = np.asarray(a_csc[:, pick].sum(axis=1)).ravel()
    return np.array(sorted(_drop_redundant(a_csc, cost, pick.tolist(), count)))


def _found_cover(h, x: np.ndarray, a_csc: sp.csc_matrix) -> np.ndarray | None:
    """The candidates a HiGHS MIP run picked, if it found a solution and that solution
    covers every element; None otherwise."""
    import highspy

    if len(x) != a_csc.shape[1] or \
            h.getInfo().primal_solution_status != int(highspy.SolutionStatus.kSolutionStatusFeasible):
        return None
    pick = np.flatnonzero(x > 0.5)
    return pick if (np.asarray(a_csc[:, pick].sum(axis=1)).ravel() >= 1).all() else None


def _lp_bound(a_csc: sp.csc_matrix, cost: np.ndarray, limit: float, demand: np.ndarray | None = None) -> float | None:
    """A lower bound on the cover's optimum from the LP relaxation's duals (interior
    point, no crossover, loose tolerance). By weak duality with the bounds 0 <= x <= 1
    (which every cover keeps), any row duals y >= 0 give
    b.y - sum_j max(0, (A^T y)_j - c_j) <= c.x for every cover x of A x >= b (b = 1
    unless `demand`); None when the LP gives no duals within `limit` seconds."""
    h, _ = highs_cover(a_csc, cost, integer=False, time_limit=limit, interior_point=True, demand=demand)
    y = np.maximum(np.asarray(h.getSolution().row_dual, float), 0.0)
    if len(y) != a_csc.shape[0] or not np.isfinite(y).all() or not y.any():
        return None
    b = np.ones(len(y)) if demand is None else np.asarray(demand, float)
    return float(b @ y - np.maximum(a_csc.T @ y - cost, 0.0).sum())


def solve_multicover(matrix: sp.csc_matrix, cost: np.ndarray, demand: np.ndarray, start: np.ndarray, *,
                     time_limit: float = DEFAULT_TIME_LIMIT_S) -> CoverSolution:
    """The fewest (cheapest) columns with matrix x >= demand, from the cover `start`:
    HiGHS's MILP from it under `time_limit` while, on the other core, the LP relaxation by
    interior point gives the bound (as solve_cover does on a large cover; a MILP's own
    dual bound is taken when it gets further). The answer never costs more than `start`
    less its redundant columns. No dominance reductions: they hold for demand 1 only."""
    import highspy

    t0 = time.monotonic()
    a_csc = sp.csc_matrix(matrix, dtype=np.float64)
    demand = np.asarray(demand, float)

    def trimmed(pick) -> np.ndarray:
        count = np.asarray(a_csc[:, pick].sum(axis=1)).ravel()
        return np.array(sorted(_drop_redundant(a_csc, cost, list(pick), count, demand)), np.int64)

    best, method = trimmed(np.asarray(start, np.int64)), "multicover-start"
    with ThreadPoolExecutor(max_workers=2) as pool:   # HiGHS lets go of the GIL while it solves
        bounding = pool.submit(_lp_bound, a_csc, cost, time_limit, demand)
        h, x = highs_cover(a_csc, cost, integer=True, time_limit=time_limit, start=list(best), demand=demand)
        lp_bound = bounding.result()
    proven = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    found = h.getInfo().primal_solution_status == int(highspy.SolutionStatus.kSolutionStatusFeasible)
    if found and len(x) == a_csc.shape[1]:
        pick = np.flatnonzero(x > 0.5)
        if (np.asarray(a_csc[:, pick].sum(axis=1)).ravel() >= demand - 1e-9).all():
            pick = trimmed(pick)
            if cost[pick].sum() < cost[best].sum() - 1e-9 or proven:
                best, method = pick, "multicover-highs" if proven else "multicover-highs-timelimit"
    info = h.getInfo()
    dual = info.objective_function_value if proven else info.mip_dual_bound
    bound = max(v for v in (0.0, lp_bound, dual) if v is not None and math.isfinite(v))
    objective = float(cost[best].sum())
    if bool(np.all(cost == cost[0])):  # a count is an integer: so is its bound
        bound = math.ceil(bound / cost[0] - 1e-6) * cost[0]
    return CoverSolution(best, objective, float(min(bound, objective)), method, lp_bound, time.monotonic() - t0,
                         reduced=(a_csc.shape[0], a_csc.shape[1], int(a_csc.nnz)))


def shorter_route_swaps(problem: CoverProblem, chosen: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, int]:
    """Count-keeping moves for a shorter route (route_weight): the chosen viewpoints are
    sequenced from `start` (planner.route.route, as plan_mission does), then each in tour order
    is replaced by the candidate, no dearer, that sees every element only it saw and
    sits where its two tour neighbours' detour through it is shortest, if that is shorter
    than through the old one. The count and the cost never rise, so the bound still
    holds; (chosen, swaps made)."""
    a_csc = problem.matrix.tocsc()
    a_csr = a_csc.tocsr()
    pts, cost = problem.candidates, problem.cost
    tour = np.asarray(chosen)[sequence(pts[chosen], start)].tolist()
    count = np.asarray(a_csc[:, tour].sum(axis=1)).ravel()
    swaps = 0
    for pos, j in enumerate(tour):
        col = a_csc.indices[a_csc.indptr[j]:a_csc.indptr[j + 1]]
        need = col[count[col] == 1]
        fits = np.flatnonzero(np.bincount(a_csr[need].indices, minlength=len(cost)) == len(need)) if len(need) \
            else np.arange(len(cost))
        fits = fits[(cost[fits] <= cost[j]) & (fits != j)]
        if not len(fits):
            continue
        prev = start if pos == 0 else pts[tour[pos - 1]]
        via = np.linalg.norm(pts[fits] - prev, axis=1)
        here = np.linalg.norm(pts[j] - prev)
        if pos + 1 < len(tour):
            via = via + np.linalg.norm(pts[fits] - pts[tour[pos + 1]], axis=1)
            here += np.linalg.norm(pts[j] - pts[tour[pos + 1]])
        k = int(np.argmin(via))
        if via[k] < here - 1e-6:
            c = int(fits[k])
            count[col] -= 1
            count[a_csc.indices[a_csc.indptr[c]:a_csc.indptr[c + 1]]] += 1
            tour[pos] = c
            swaps += 1
    return np.array(sorted(tour)), swaps


def _packing_bound(a_csr: sp.csr_matrix, cost: np.ndarray) -> float:
    """A lower bound that needs no solver: elements no two of which any one candidate
    sees each need their own viewpoint (picked greedily, the hardest to see first)."""
    seen_by = np.diff(a_csr.indptr)
    used = np.zeros(a_csr.shape[1], dtype=bool)
    total = 0.0
    for e in np.argsort(seen_by, kind="stable"):
        cols = a_csr.indices[a_csr.indptr[e]:a_csr.indptr[e + 1]]
        if len(cols) and not used[cols].any():
            used[cols] = True
            total += float(cost[cols].min())
    return total
