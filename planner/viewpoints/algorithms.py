"""Viewpoint planners by name: the one list that plan_mission, `flighttest plan
--algorithm` and scenario files share. Each is a function (proxy, constraints,
**options) -> ViewpointPlan; `options` names the keyword options it accepts, so a
caller passes only those and an unknown one is refused by name."""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable

from ..constraints import Constraints
from ..coverage.visibility import SEED, VisibilityRule
from ..geometry.proxy import ProxyError, ProxyMap
from ..plan import ViewpointPlan
from .lawnmower import LAWN_OVERLAPS, plan_lawnmower
from .optimal import plan_optimal
from .vwsga import plan_vwsga


@dataclass(frozen=True)
class Algorithm:
    """plan: the planner; options: its keyword options; ordered: its points are a
    route already (lawnmowers); windowed: its altitudes stay inside [z_min, z_max]."""

    name: str
    plan: Callable[..., ViewpointPlan]
    options: frozenset[str]
    ordered: bool = False
    windowed: bool = False
    summary: str = ""


def _vwsga_to_rule(proxy: ProxyMap, constraints: Constraints, *, variant: str, rule: VisibilityRule = SEED,
                   top_faces: bool = False, **options) -> ViewpointPlan:
    """The seed's construction (planner.viewpoints.vwsga), then, for any rule but the seed's, the
    repair that adds the fewest band viewpoints for what its vertices miss
    (planner.viewpoints.cover_repair)."""
    plan = plan_vwsga(proxy, constraints, variant=variant, top_faces=top_faces, **options)
    if rule.name == "seed":
        return plan
    from .cover_repair import repair_plan

    return repair_plan(proxy, plan, constraints, rule, top_faces=top_faces)


def _vwsga(variant: str, summary: str, windowed: bool) -> Algorithm:
    return Algorithm(variant, partial(_vwsga_to_rule, variant=variant), frozenset({"top_faces", "vantage", "rule"}),
                     windowed=windowed, summary=summary)


def _lawn(name: str) -> Algorithm:
    def plan(proxy: ProxyMap, constraints: Constraints, *, overlap: float | None = None, **options) -> ViewpointPlan:
        return plan_lawnmower(proxy, constraints, overlap=LAWN_OVERLAPS[name] if overlap is None else overlap, **options)
    return Algorithm(name, plan, frozenset({"overlap", "angle_deg", "altitude"}), ordered=True,
                     summary=f"lawnmower, {LAWN_OVERLAPS[name]:.0%} side overlap")


REGISTRY: dict[str, Algorithm] = {a.name: a for a in (
    _vwsga("vwsga", "Sec. 3.1, altitudes unbounded", False),
    _vwsga("vwsga-capped", "VWSGA clipped to z_max", True),
    _vwsga("vwsga+", "Sec. 3.2, within [z_min, z_max]", True),
    _lawn("lawn30"),
    _lawn("lawn70"),
    Algorithm("optimal", plan_optimal, frozenset({"top_faces", "time_limit", "altitude_weight", "levels", "grid_m",
                                                  "exact", "route_weight", "rule"}),
              windowed=True, summary="fewest viewpoints by weighted set cover, within [z_min, z_max]"),
)}
NAMES = tuple(REGISTRY)


def algorithm(name: str) -> Algorithm:
    """The registered algorithm `name`, or ProxyError listing the names."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ProxyError(f"unknown algorithm {name!r} (choose from {', '.join(NAMES)})") from None


def plan_viewpoints(name: str, proxy: ProxyMap, constraints: Constraints, **options) -> ViewpointPlan:
    """Run algorithm `name` with those of `options` it accepts; an option set (not
    None) that it does not accept is refused by name."""
    algo = algorithm(name)
    foreign = sorted(k for k, v in options.items() if k not in algo.options and v is not None)
    if foreign:
        raise ProxyError(f"{name} does not take the option(s) {', '.join(foreign)} "
                         f"(it takes {', '.join(sorted(algo.options))})")
    return algo.plan(proxy, constraints, **{k: v for k, v in options.items() if k in algo.options and v is not None})
