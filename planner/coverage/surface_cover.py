"""Sampled surfaces under a visibility rule: which viewpoint sees which sample of the
side faces and open ground (planner.coverage.dense_coverage's samples) by the rule of
planner.coverage.visibility, and the seen shares of side area and ground that follow.

Eq. 4.1 counts a face whole, from one viewpoint; under the robust rule a tall face is
often seen whole from no point of the altitude band, yet every part of it from some.
The samples are what the robust planners cover (planner.viewpoints.optimal, planner.viewpoints.cover_repair)
and what every dense figure of a rule counts: a side sample from in front of its face
at >= the rule's incidence, a ground sample from above likewise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from .dense_coverage import (DEFAULT_SPACING_M, MAX_SAMPLES, DenseCoverage, SurfaceSamples, _surface_area,
                             ground_samples, side_samples)
from ..geometry.occlusion import scene_cache, scene_order
from ..geometry.proxy import ProxyError, ProxyMap
from .visibility import EPS, VisibilityRule, _own, rule_pairs, rule_seen

PLAN_SPACING_M = 1.0         # the samples the robust planners cover (checked at DEFAULT_SPACING_M)
MAX_PLAN_SAMPLES = 60_000    # above it the planning spacing widens


@dataclass(frozen=True)
class RuleDense(DenseCoverage):
    """DenseCoverage's shares, under the visibility rule named `rule`."""

    rule: str = "seed"


def surface_samples(proxy: ProxyMap, spacing_m: float, *, max_samples: int = MAX_SAMPLES) -> SurfaceSamples:
    """Side samples, then ground samples (normal up), every spacing_m or more widely
    where that would take over max_samples."""
    if not np.isfinite(spacing_m) or spacing_m <= 0:
        raise ProxyError(f"sample spacing must be a positive number of metres, got {spacing_m!r}")
    spacing_m = max(spacing_m, float(np.sqrt(_surface_area(proxy) / max_samples)))
    side, ground = side_samples(proxy, spacing_m), ground_samples(proxy, spacing_m)
    up = np.tile([0.0, 0.0, 1.0], (len(ground.xyz), 1))
    return SurfaceSamples(np.concatenate([side.xyz, ground.xyz]), np.concatenate([side.normal, up]),
                          np.concatenate([side.area, ground.area]), np.concatenate([side.polyhedron, ground.polyhedron]))


def _sample_own(proxy: ProxyMap, samples: SurfaceSamples):
    """ray_grid's `own` for samples: a side sample lies just outside its polyhedron's
    face (its normal), which it may skip when that polyhedron is convex (own_faces
    eligible: the first vertex of each has an owner)."""
    if not proxy.polyhedra:
        return None
    cache = scene_cache(proxy)
    if "sample_own" not in cache:
        owner_of_vertex = _own(proxy, 0)[0]
        first = 2 * np.concatenate([[0], np.cumsum([ph.n for ph in proxy.polyhedra])[:-1]]).astype(np.int64)
        where = np.empty(len(proxy.polyhedra), np.int64)
        where[scene_order(proxy, EPS)] = np.arange(len(proxy.polyhedra))   # map index -> scene index
        cache["sample_own"] = (owner_of_vertex[first] >= 0, where)
    eligible, where = cache["sample_own"]
    poly = samples.polyhedron
    owner = np.where((poly >= 0) & eligible[np.maximum(poly, 0)], where[np.maximum(poly, 0)], -1)
    normals = np.repeat(samples.normal[:, None, :], 3, axis=1)
    return owner.astype(np.int64), np.ascontiguousarray(normals)


def sample_pairs(proxy: ProxyMap, views: np.ndarray, samples: SurfaceSamples, tan_half: float,
                 rule: VisibilityRule) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): viewpoint i sees sample j under `rule` (its cone and line of sight,
    and its incidence on the sample's normal)."""
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(views, float)).reshape(-1, 3))
    if not len(views) or not len(samples.xyz):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows, cols = rule_pairs(rule, proxy, views, np.ascontiguousarray(samples.xyz), tan_half,
                            _sample_own(proxy, samples), normals=samples.normal)
    front = _front(views, samples.xyz, samples.normal, rows, cols)
    return rows[front], cols[front]


def _front(views, xyz, normal, rows, cols) -> np.ndarray:
    """Every rule sees a face from its front only (dense_coverage's test), incidence or not."""
    return np.einsum("qa,qa->q", views[rows] - xyz[cols], normal[cols]) >= 0


def sample_pair_mask(proxy: ProxyMap, views: np.ndarray, samples: SurfaceSamples, rows: np.ndarray, cols: np.ndarray,
                     tan_half: float, rule: VisibilityRule) -> np.ndarray:
    """(q,) sample_pairs' answer for given pairs (viewpoint rows[q], sample cols[q])."""
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(views, float)).reshape(-1, 3))
    if not len(rows):
        return np.zeros(0, bool)
    xyz = np.ascontiguousarray(samples.xyz)
    front = _front(views, xyz, samples.normal, rows, cols)
    q = np.flatnonzero(front)
    front[q] = rule.pair_mask(proxy, views, xyz, rows[q], cols[q], tan_half, _sample_own(proxy, samples),
                              normals=samples.normal)
    return front


def samples_seen(proxy: ProxyMap, views: np.ndarray, samples: SurfaceSamples, tan_half: float,
                 rule: VisibilityRule) -> np.ndarray:
    """(m,) whether some viewpoint sees each sample under `rule` (sample_pairs' answer as
    a mask, lazily and in bounded memory: visibility.rule_seen)."""
    views = np.ascontiguousarray(np.atleast_2d(np.asarray(views, float)).reshape(-1, 3))
    if not len(views) or not len(samples.xyz):
        return np.zeros(len(samples.xyz), bool)
    xyz = np.ascontiguousarray(samples.xyz)
    return rule_seen(rule, proxy, views, xyz, tan_half, _sample_own(proxy, samples), normals=samples.normal,
                     keep=lambda vi, ti, r, c: _front(views[vi], xyz[ti], samples.normal[ti], r, c))


def take(samples: SurfaceSamples, idx: np.ndarray) -> SurfaceSamples:
    """The samples idx of `samples`, in that order."""
    return SurfaceSamples(samples.xyz[idx], samples.normal[idx], samples.area[idx], samples.polyhedron[idx])


def sample_matrix(proxy: ProxyMap, views: np.ndarray, samples: SurfaceSamples, tan_half: float,
                  rule: VisibilityRule) -> sparse.csr_matrix:
    """(samples x viewpoints) bool of sample_pairs."""
    rows, cols = sample_pairs(proxy, views, samples, tan_half, rule)
    return sparse.csr_matrix((np.ones(len(rows), bool), (cols, rows)), shape=(len(samples.xyz), len(views)))


def rule_dense(proxy: ProxyMap, views: np.ndarray, alpha_deg: float, rule: VisibilityRule, *,
               spacing_m: float = DEFAULT_SPACING_M) -> RuleDense:
    """Seen shares of side-face area and open ground from `views` under `rule`."""
    samples = surface_samples(proxy, spacing_m)
    seen = samples_seen(proxy, views, samples, np.tan(np.radians(alpha_deg) / 2), rule)
    return dense_of(proxy, samples, seen, rule.name)


def dense_of(proxy: ProxyMap, samples: SurfaceSamples, seen: np.ndarray, rule_name: str) -> RuleDense:
    """RuleDense of samples (surface_samples) seen or not."""
    side = samples.polyhedron >= 0
    n_poly = len(proxy.polyhedra)
    total = np.bincount(samples.polyhedron[side], weights=samples.area[side], minlength=n_poly)
    got = np.bincount(samples.polyhedron[side], weights=samples.area[side] * seen[side], minlength=n_poly)
    spacing = float(np.sqrt(samples.area[~side][0])) if (~side).any() else float("nan")
    return RuleDense(float(got.sum() / total.sum()) if total.sum() > 0 else 1.0,
                     float(seen[~side].mean()) if (~side).any() else 1.0,
                     int(side.sum()), int(seen[side].sum()), int((~side).sum()), int(seen[~side].sum()), spacing,
                     tuple(float(g / a) if a > 0 else 1.0 for g, a in zip(got, total)), rule=rule_name)


def sample_names(proxy: ProxyMap, samples: SurfaceSamples) -> list[str]:
    """A readable name for each sample (its polyhedron, or the ground, and where)."""
    labels = [ph.name or f"polyhedron {p}" for p, ph in enumerate(proxy.polyhedra)]
    return [f"{labels[p]} side sample ({x:.1f}, {y:.1f}, {z:.1f})" if p >= 0 else f"ground sample ({x:.1f}, {y:.1f})"
            for (x, y, z), p in zip(samples.xyz, samples.polyhedron)]
