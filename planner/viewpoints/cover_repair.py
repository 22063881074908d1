"""Repair of a plan for a visibility rule it was not built for (issue 22).

VWSGA, VWSGA-capped and VWSGA+ keep the seed's construction (Sec. 3.1-3.2), which
guarantees Eq. 4.1 at the exact vantage vertices. Under the robust rule
(planner.coverage.visibility) some elements are then missed; the repair adds the fewest
viewpoints it can for them: a small weighted set cover (HiGHS, planner.viewpoints.optimal's
solve_cover) over candidate viewpoints in the altitude band [z_min, min(z_max,
ceiling)] generated where they can help: in front of and above each missed element,
within its robust cone (local_candidates), pruned by the clearance. The cover's matrix
is candidates x missed elements only: Eq. 4.1's, and the side and ground samples the
robust planners cover (planner.coverage.surface_cover); what the plan sees is found lazily
(a target seen once is not cast again). Memory is bounded by the missed elements and
the chunks of visibility.rule_pairs, not by the map. Missed elements no candidate sees
are not coverable from the band under the rule, and are listed by name.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from ..constraints import Constraints
from ..geometry.proxy import ProxyMap
from ..plan import ViewpointPlan
from .cover_problem import DEFAULT_GRID_M, DEFAULT_LEVELS, CoverProblem, _lattice, _prune, solve_cover
from ..coverage.surface_cover import (MAX_PLAN_SAMPLES, PLAN_SPACING_M, sample_matrix, sample_pair_mask, samples_seen,
                                      surface_samples, take)
from ..coverage.ray_grid import cone_counts
from ..coverage.visibility import (CONE_TOLERANCE_M, RobustRule, VisibilityRule, _face_normals, element_pairs,
                                   elements_seen, rule_record)

REPAIR_TIME_LIMIT_S = 5.0
REPAIR_GRIDS_M = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)   # the lattice local candidates snap to: the finest that
MAX_REPAIR_CANDIDATES = 30_000                        # keeps them under this many (what bounds the repair's time)
ANCHOR_CELL_M = 2.0   # missed targets this close (and facing alike) share their candidates
REACH_FRACTIONS = (0.4, 0.7, 0.95)        # of the robust cone's radius at the target: how far out a candidate stands
SIDE_TURNS_DEG = (-35.0, 0.0, 35.0)       # a side's candidates: straight out of the face and turned either way
GROUND_TURNS_DEG = (0.0, 90.0, 180.0, 270.0)


def band_candidates(sub: ProxyMap, extra: np.ndarray, constraints: Constraints, *, levels: int = DEFAULT_LEVELS,
                    grid_m: float = DEFAULT_GRID_M) -> np.ndarray:
    """Candidate viewpoints in the altitude band: optimal's lattice, inside the boundary
    and clear of every polyhedron by the clearance."""
    raw, _ = _lattice(sub, np.zeros((0, 3)), extra, constraints, levels, grid_m)
    return raw[_prune(sub, raw, constraints, 0)]


def local_candidates(sub: ProxyMap, xyz: np.ndarray, normal: np.ndarray, constraints: Constraints,
                     rule: VisibilityRule, *, levels: int = DEFAULT_LEVELS, grid_m: float | None = None,
                     max_candidates: int = MAX_REPAIR_CANDIDATES) -> tuple[np.ndarray, np.ndarray]:
    """Band viewpoints that may see targets xyz (m, 3) with outward normals (m, 3) under
    `rule`: at each of `levels` altitudes in [z_min, min(z_max, ceiling)], in the
    target's robust cone (horizontal distance d <= (z - h - z_t) tan(alpha/2) - r: Eq. 4.1's
    cone shrunk by the tolerance volume), at REACH_FRACTIONS of that radius out of a side
    face (straight out and turned SIDE_TURNS_DEG) or round and straight above a ground or
    top target; targets within ANCHOR_CELL_M facing alike share them; snapped to a
    grid_m lattice (None: the finest of REPAIR_GRIDS_M that leaves at most max_candidates),
    inside the boundary and clear of the polyhedra by the clearance.
    (candidates (n, 3), own (2, p): the pairs (target, candidate) of each target and
    the candidates made for it.)"""
    if not len(xyz):
        return np.zeros((0, 3)), np.zeros((2, 0), np.int64)
    r = rule.position_tolerance_m if isinstance(rule, RobustRule) else 0.0
    h = rule.altitude_tolerance_m if isinstance(rule, RobustRule) else 0.0
    top = min(constraints.z_max, constraints.ceiling_agl)
    heading = np.arctan2(normal[:, 1], normal[:, 0])
    flat = np.hypot(normal[:, 0], normal[:, 1]) < 0.5        # the ground, a top face: seen from above
    key = np.column_stack([np.floor(xyz / ANCHOR_CELL_M), np.round(heading / (np.pi / 4)) * ~flat, flat])
    _, first, cell = np.unique(key, axis=0, return_index=True, return_inverse=True)
    at, heading, flat = xyz[first], heading[first], flat[first]
    out, made_for = [], []
    for z in np.linspace(constraints.z_min, top, max(1, levels)):
        radius = (z - h - at[:, 2]) * constraints.tan_half - r
        ok = radius > 0
        offsets = [(t, f, ~flat) for t in np.radians(SIDE_TURNS_DEG) for f in REACH_FRACTIONS] + \
            [(t, f, flat) for t in np.radians(GROUND_TURNS_DEG) for f in REACH_FRACTIONS] + [(0.0, 0.0, flat)]
        for turn, f, which in offsets:
            sel = np.flatnonzero(ok & which)
            d, ang = f * radius[sel], heading[sel] + turn
            out.append(np.column_stack([at[sel, 0] + d * np.cos(ang), at[sel, 1] + d * np.sin(ang),
                                        np.full(len(sel), z)]))
            made_for.append(sel)
    raw, made_for = np.concatenate(out), np.concatenate(made_for)
    for grid in (grid_m,) if grid_m is not None else REPAIR_GRIDS_M:
        snapped = np.column_stack([np.round(raw[:, :2] / grid) * grid, raw[:, 2]])
        cands, which = np.unique(snapped, axis=0, return_inverse=True)
        if len(cands) <= max_candidates:
            break
    keep = _prune(sub, cands, constraints, 0) if len(cands) else np.zeros(0, np.int64)
    new_index = np.full(len(cands), -1, np.int64)
    new_index[keep] = np.arange(len(keep))
    cell_pairs = np.unique(np.column_stack([made_for, new_index[which.ravel()]]), axis=0)
    cell_pairs = cell_pairs[cell_pairs[:, 1] >= 0]
    # every target gets the candidates of its cell
    order = np.argsort(cell.ravel(), kind="stable")
    starts = np.searchsorted(cell.ravel()[order], np.arange(len(first) + 1))
    counts = np.diff(starts)[cell_pairs[:, 0]]
    targets = np.concatenate([order[starts[c]:starts[c + 1]] for c in cell_pairs[:, 0]]) if len(cell_pairs) \
        else np.zeros(0, np.int64)
    return cands[keep], np.vstack([targets, np.repeat(cell_pairs[:, 1], counts)]).astype(np.int64)


def repair_plan(proxy: ProxyMap, plan: ViewpointPlan, constraints: Constraints, rule: VisibilityRule, *,
                top_faces: bool = False, levels: int = DEFAULT_LEVELS, grid_m: float | None = None,
                time_limit: float = REPAIR_TIME_LIMIT_S) -> ViewpointPlan:
    """`plan` with the fewest band viewpoints added (by set cover over local_candidates)
    that make it see, under `rule`, every element of its own Eq. 4.1 layout that some
    candidate sees and every surface sample that a candidate made for it sees (the rest
    are not coverable). stats: repair_added, not_coverable (names), rule, repair_s,
    repair_method, repair_candidates, repair_missed."""
    t0 = time.monotonic()
    sub = plan.coverage_proxy or proxy
    extra = np.asarray(plan.extra_vertices, float).reshape(-1, plan.extra_vertices.shape[-1] if len(
        plan.extra_vertices) else 3)
    extra = extra if extra.shape[1] == 3 else np.column_stack([extra, np.zeros(len(extra))])
    views = plan.points if plan.camera_points is None else plan.camera_points
    tan_half = constraints.tan_half
    samples = surface_samples(proxy, PLAN_SPACING_M, max_samples=MAX_PLAN_SAMPLES)
    kw = dict(extra_vertices=extra[:, :2], include_top_faces=top_faces)
    # 1. what the plan's own viewpoints miss (Eq. 4.1's elements, then the samples)
    _, names, n_flat, (counted, targets, faces, _, _) = element_pairs(sub, views[:0], tan_half, rule, **kw)
    e_miss = np.flatnonzero(~elements_seen(sub, views, tan_half, rule, **kw))
    s_miss = np.flatnonzero(~samples_seen(proxy, views, samples, tan_half, rule))
    n_e = len(e_miss)
    # 2. candidates in front of and above what is missed
    face_pts = [targets[np.asarray(faces[f], np.int64)] for f in e_miss[e_miss >= n_flat] - n_flat]
    anchor = np.concatenate([counted[e_miss[e_miss < n_flat]], np.array([p.mean(0) for p in face_pts]).reshape(-1, 3),
                             samples.xyz[s_miss]])
    facing = np.concatenate([np.tile([0.0, 0.0, 1.0], ((e_miss < n_flat).sum(), 1)),
                             np.array([_face_normals(p[None])[0] for p in face_pts]).reshape(-1, 3),
                             samples.normal[s_miss]])
    cands, own = local_candidates(sub, anchor, facing, constraints, rule, levels=levels, grid_m=grid_m)
    missed = take(samples, s_miss)
    # 3. what is known before the lazy cover: Eq. 4.1's missed elements from every
    # candidate (few), each missed sample from the candidates made for it
    m, n = len(anchor), len(cands)
    e_seen = element_pairs(sub, cands, tan_half, rule, elements=e_miss, **kw)[0].tocsc()[:, e_miss] if n and n_e \
        else sp.csc_matrix((n, n_e))
    own = own[:, own[0] >= n_e]
    ok = sample_pair_mask(proxy, cands, missed, own[1], own[0] - n_e, tan_half, rule)
    known = sp.vstack([sp.csr_matrix(e_seen.T, dtype=float),
                       sp.csr_matrix((np.ones(ok.sum()), (own[0][ok] - n_e, own[1][ok])), shape=(len(s_miss), n))]).tocsc()

    def columns(idx: np.ndarray, alive: np.ndarray) -> sp.csc_matrix:
        """(missed x len(idx)): what candidates idx see of the missed samples still alive."""
        live = np.flatnonzero(alive[n_e:])
        s = sample_matrix(proxy, cands[idx], take(missed, live), tan_half, rule).tocoo()
        return sp.csc_matrix((np.ones(s.nnz), (n_e + live[s.row], s.col)), shape=(m, len(idx)))

    r = rule.position_tolerance_m if isinstance(rule, RobustRule) else 0.0
    h = rule.altitude_tolerance_m if isinstance(rule, RobustRule) else 0.0
    cast = np.arange(m) >= n_e      # Eq. 4.1's rows are known whole: only the samples' need casting
    # what a candidate sees lies in its robust cone (a face: its centroid too, the cone being convex)
    a, chosen = lazy_cover(known, columns, lambda idx, live: cone_counts(
        cands[idx], anchor[live], tan_half, tolerance=CONE_TOLERANCE_M - r - h * tan_half), cast=cast,
        alive=np.diff(known.tocsr().indptr) > 0)
    covered = np.diff(a.tocsr().indptr) > 0
    miss_names = [names[i] for i in e_miss] + [f"sample {i}" for i in s_miss]
    blind = [miss_names[i] for i in np.flatnonzero(~covered)]
    added, method = cands[chosen], "lazy-greedy" if len(chosen) else "none needed"
    if len(chosen):   # the fewest it can: a set cover over what is known, from the greedy's answer
        rows = np.flatnonzero(covered)
        used = np.flatnonzero(np.diff(a.indptr) > 0)
        small = CoverProblem(cands[used], np.ones(len(used)), sp.csc_matrix(a.tocsr()[rows][:, used]),
                             [miss_names[i] for i in rows])
        sol = solve_cover(small, time_limit=time_limit)
        if len(sol.chosen) <= len(chosen):
            added, method = small.candidates[sol.chosen], sol.method
    # What the band sees robustly is covered; what it sees only exactly, thrice over.
    blind_s = np.flatnonzero(~covered[n_e:])
    pick = np.isin(own[0] - n_e, blind_s)
    fragile = fragile_cover(proxy, np.concatenate([views, added]), cands, missed, tan_half, rule,
                            covered[n_e:].astype(np.int64), pairs=(own[0][pick] - n_e, own[1][pick]))
    added = np.concatenate([added, fragile])
    stats = {**plan.stats, "rule": rule_record(rule), "repair_added": int(len(added)), "repair_method": method,
             "fragile_added": int(len(fragile)),
             "not_coverable": [b for b in blind if "sample" not in b],
             "not_coverable_samples": sum("sample" in b for b in blind), "surface_samples": int(len(samples.xyz)),
             "repair_missed": int(m), "repair_candidates": int(n), "repair_s": time.monotonic() - t0}
    points = np.concatenate([np.asarray(plan.points, float), added]) if len(added) else plan.points
    camera = None if plan.camera_points is None else np.concatenate([plan.camera_points, added])
    return dataclasses.replace(plan, points=points, camera_points=camera, stats=stats)


LAZY_BATCH = 512   # candidates cast at a time by lazy_cover


def lazy_cover(known: sp.csc_matrix, columns, bound, *, cast: np.ndarray, alive: np.ndarray,
               batch: int = LAZY_BATCH) -> tuple[sp.csc_matrix, np.ndarray]:
    """Greedy set cover of the `alive` rows of known (m targets x n candidates; part of
    what each candidate sees, never more), casting only what it must (lazy greedy).
    columns(idx, live) -> (m x len(idx)): what candidates idx see of the targets `live`
    (cast; only the rows `cast` need it), bound(idx, live) -> (len(idx),): upper bounds
    on how many of them each sees (e.g. how many lie in its cone: no ray cast). A
    candidate is taken when what it is known to see of the uncovered is at least every
    bound of a candidate not cast yet; before a batch of the best-bounded is cast, the
    bounds are refreshed. Stops when no candidate sees an alive row still uncovered
    (those are not coverable). (known with the cast columns added, chosen candidates.)"""
    m, n = known.shape
    a = known.tocsc().astype(bool).astype(float)
    a_rows = a.tocsr()
    alive = alive.copy()
    fresh = np.ones(n, bool)
    gain = np.asarray(a.T @ alive.astype(float)).ravel()
    b = bound(np.arange(n), alive).astype(float) if n else np.zeros(0)
    stale = False
    chosen: list[int] = []
    while n and alive.any():
        best = int(np.argmax(gain))
        top = float(b[fresh].max()) if fresh.any() else 0.0
        if gain[best] >= max(top, 1.0):
            chosen.append(best)
            done = a.indices[a.indptr[best]:a.indptr[best + 1]]
            done = done[alive[done]]
            alive[done] = False
            gain -= np.bincount(a_rows[done].indices, minlength=n)
            stale = True
            continue
        left = np.flatnonzero(fresh)
        if stale and len(left):
            b[left] = bound(left, alive)
            stale = False
            continue
        if gain[best] <= 0 and (not len(left) or b[left].max() <= 0):
            break     # nothing more can be covered
        pick = left[np.argpartition(-b[left], batch)[:batch]] if len(left) > batch else left
        fresh[pick] = False
        b[pick] = 0
        new = columns(pick, alive & cast).tocoo()
        add = sp.csc_matrix((np.ones(new.nnz), (new.row, pick[new.col])), shape=(m, n))
        a = (a + add).astype(bool).astype(float).tocsc()
        a_rows = a.tocsr()
        gain[pick] = np.asarray(a[:, pick].T @ alive.astype(float)).ravel()
    return a, np.array(sorted(set(chosen)), np.int64)


FRAGILE_TIMES = 3   # each fragile sample seen from this many viewpoints (a shift rarely breaks two)


def fragile_cover(proxy: ProxyMap, points: np.ndarray, cands: np.ndarray, samples, tan_half: float,
                  rule: VisibilityRule, robust_seen_by: np.ndarray, *, times: int = FRAGILE_TIMES,
                  time_limit: float = REPAIR_TIME_LIMIT_S, pairs: tuple | None = None) -> np.ndarray:
    """(a, 3) band viewpoints to add so that every fragile sample (no band viewpoint sees
    it under `rule`, some sees it exactly: from the viewpoint itself, its face from the
    front at >= the incidence) is seen exactly from `times` viewpoints of the plan:
    what no tolerance can promise, a flight still sees unless every one of them misses.
    pairs: (samples, candidates) the only pairs to try (e.g. local_candidates' own);
    None: every candidate for every sample."""
    from ..coverage.coverage_check import seen_rule

    blind, e = fragile_matrix(proxy, cands, samples, tan_half, rule, robust_seen_by, pairs=pairs)
    have = np.asarray(sample_matrix(proxy, points, take(samples, blind), tan_half, seen_rule(rule)).sum(axis=1)).ravel()
    added = fragile_pick(e, have, cands, times=times, time_limit=time_limit)
    return cands[added] if len(added) else np.zeros((0, 3))


def fragile_matrix(proxy: ProxyMap, cands: np.ndarray, samples, tan_half: float, rule: VisibilityRule,
                   robust_seen_by: np.ndarray, *, pairs: tuple | None = None) -> tuple[np.ndarray, sp.csr_matrix]:
    """(blind, e): the samples no candidate sees under `rule` (indices into `samples`) and
    which candidates see each of them exactly (csr, blind sample x candidate; a row
    with entries is a fragile sample). pairs as for fragile_cover."""
    from ..coverage.coverage_check import seen_rule

    exact = seen_rule(rule)
    blind = np.flatnonzero(robust_seen_by == 0)     # only these are cast (the rest need nothing here)
    if pairs is None:
        return blind, sample_matrix(proxy, cands, take(samples, blind), tan_half, exact).tocsr()
    where = np.full(len(robust_seen_by), -1, np.int64)
    where[blind] = np.arange(len(blind))
    s_of, c_of = where[pairs[0]], pairs[1]
    s_of, c_of = s_of[s_of >= 0], c_of[s_of >= 0]
    ok = sample_pair_mask(proxy, cands, take(samples, blind), c_of, s_of, tan_half, exact)
    return blind, sp.csr_matrix((np.ones(ok.sum(), bool), (s_of[ok], c_of[ok])), shape=(len(blind), len(cands)))


def fragile_pick(e: sp.csr_matrix, have: np.ndarray, cands: np.ndarray, *, times: int = FRAGILE_TIMES,
                 time_limit: float = REPAIR_TIME_LIMIT_S) -> np.ndarray:
    """Candidate indices (columns of `e`) to add so that every fragile row of `e` is seen
    `times` times, counting the `have` views the plan already gives it: a set cover
    per round, each round's candidates left out of the next."""
    fragile = np.diff(e.indptr) > 0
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
    return np.array(sorted(set(added)), np.int64)
