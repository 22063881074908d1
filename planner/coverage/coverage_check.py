"""What a set of camera positions covers of a map, under each visibility rule: the
figures `flighttest coverage` prints for a plan and, from its recorded positions, for a
flight (logs/flown_coverage.py).

- Eq. 4.1 under the seed's rule and under the chosen rule (planner.coverage.visibility), with the
  missed elements by name;
- the dense shares of side-face area and open ground under the chosen rule and "as seen"
  (exact positions, a face from its front at >= the incidence: what one realised
  flight's camera sees; planner.coverage.surface_cover);
- with jitter: the worst of those over N draws that move every position independently
  and uniformly within the tolerance cylinder (jitter m horizontally, jitter_z vertically).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.proxy import ProxyError, ProxyMap
from .coverage import coverage
from .surface_cover import rule_dense
from .visibility import RobustRule, VisibilityRule, rule_record

MAX_DRAWS = 1000


@dataclass(frozen=True)
class CoverageCheck:
    """One set of positions' figures (see the module docstring); worst_*: over the
    jitter draws (None without jitter)."""

    rule: dict
    positions: int
    seed_percent: float
    rule_percent: float
    missed: tuple[str, ...]
    side_percent: float
    ground_percent: float
    seen_side_percent: float
    seen_ground_percent: float
    spacing_m: float
    jitter_m: float | None = None
    jitter_z_m: float | None = None
    draws: int = 0
    worst_seed_percent: float | None = None
    worst_side_percent: float | None = None
    worst_ground_percent: float | None = None

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        out["missed"] = list(self.missed)
        return out


def seen_rule(rule: VisibilityRule) -> RobustRule:
    """The rule of one realised flight: exact positions, faces at >= the rule's incidence."""
    return RobustRule(0.0, 0.0, rule.min_incidence_deg if isinstance(rule, RobustRule) else 5.0)


def check_positions(proxy: ProxyMap, positions: np.ndarray, alpha_deg: float, rule: VisibilityRule, *,
                    spacing_m: float = 0.5, jitter_m: float | None = None, jitter_z_m: float | None = None,
                    draws: int = 20, seed: int = 0) -> CoverageCheck:
    """CoverageCheck of camera `positions` (k, 3) over `proxy` (its boundary vertices
    and side faces for Eq. 4.1; samples every spacing_m for the shares)."""
    views = np.asarray(positions, float).reshape(-1, 3)
    if jitter_m is not None and not (np.isfinite(jitter_m) and 0 <= jitter_m <= 50):
        raise ProxyError(f"--jitter must be within 0..50 m, got {jitter_m!r}")
    if not (isinstance(draws, int) and 1 <= draws <= MAX_DRAWS):
        raise ProxyError(f"--draws must be an integer 1..{MAX_DRAWS}, got {draws!r}")
    seed_cov = coverage(proxy, views, alpha_deg)
    ruled = seed_cov if rule.name == "seed" else coverage(proxy, views, alpha_deg, rule=rule)
    dense = rule_dense(proxy, views, alpha_deg, rule, spacing_m=spacing_m)
    exact = seen_rule(rule)
    seen = rule_dense(proxy, views, alpha_deg, exact, spacing_m=spacing_m)
    out = dict(rule=rule_record(rule), positions=len(views), seed_percent=seed_cov.percent,
               rule_percent=ruled.percent, missed=tuple(ruled.missed), side_percent=100 * dense.side_fraction,
               ground_percent=100 * dense.ground_fraction, seen_side_percent=100 * seen.side_fraction,
               seen_ground_percent=100 * seen.ground_fraction, spacing_m=dense.spacing_m)
    if jitter_m:
        jz = jitter_m / 2 if jitter_z_m is None else jitter_z_m
        rng = np.random.default_rng(seed)
        worst = [np.inf, np.inf, np.inf]
        for _ in range(draws):
            moved = views + shifts(rng, len(views), jitter_m, jz)
            w = rule_dense(proxy, moved, alpha_deg, exact, spacing_m=spacing_m)
            c = coverage(proxy, moved, alpha_deg)
            worst = [min(worst[0], c.percent), min(worst[1], 100 * w.side_fraction),
                     min(worst[2], 100 * w.ground_fraction)]
        out.update(jitter_m=float(jitter_m), jitter_z_m=float(jz), draws=draws, worst_seed_percent=worst[0],
                   worst_side_percent=worst[1], worst_ground_percent=worst[2])
    return CoverageCheck(**out)


def shifts(rng: np.random.Generator, n: int, radius: float, half_height: float) -> np.ndarray:
    """(n, 3) uniform in the vertical cylinder of `radius` and +-`half_height`."""
    ang = rng.uniform(0, 2 * np.pi, n)
    rad = radius * np.sqrt(rng.uniform(0, 1, n))
    return np.column_stack([rad * np.cos(ang), rad * np.sin(ang), rng.uniform(-half_height, half_height, n)])


def check_lines(c: CoverageCheck, *, names: int = 8) -> list[str]:
    """The figures as the text `flighttest coverage` and `report` print."""
    rule = c.rule
    how = (f"every point within {rule['position_tolerance_m']:g} m / +-{rule['altitude_tolerance_m']:g} m, faces at "
           f">= {rule['min_incidence_deg']:g} deg" if rule["name"] == "robust" else "the exact positions")
    lines = [f"coverage of {c.positions} camera positions: Eq. 4.1 {c.seed_percent:.2f} % (seed rule), "
             f"{c.rule_percent:.2f} % ({rule['name']} rule: {how})",
             f"  side-face area {c.side_percent:.2f} %, open ground {c.ground_percent:.2f} % under the {rule['name']} "
             f"rule; as seen from these positions (faces from the front): side {c.seen_side_percent:.2f} %, "
             f"ground {c.seen_ground_percent:.2f} % (sampled every {c.spacing_m:g} m)"]
    if c.missed:
        more = f" (and {len(c.missed) - names} more)" if len(c.missed) > names else ""
        lines.append(f"  missed under the {rule['name']} rule: {', '.join(c.missed[:names])}{more}")
    if c.draws and c.jitter_m:
        lines.append(f"  worst of {c.draws} draws shifting every position by up to {c.jitter_m:g} m horizontally and "
                     f"{c.jitter_z_m:g} m vertically: Eq. 4.1 {c.worst_seed_percent:.2f} %, side "
                     f"{c.worst_side_percent:.2f} %, ground {c.worst_ground_percent:.2f} %")
    return lines
