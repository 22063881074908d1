"""VWSGA+ against `optimal` (issue 13): how many viewpoints the same 100 % Eq. 4.1 coverage needs.

Per Sec. 4.2 Monte Carlo map (monte_carlo_map(seed), seeds 1-10) at dz = z_max - z_min of
5 and 30 m (z_min 25 m, the tallest tree the generator makes) and alpha 40 and 60 deg:
the waypoints of VWSGA+ and of optimal, the set cover's lower bound (LP, or the MILP's
proven bound), optimal / bound, VWSGA+ / optimal, both route lengths (fast-tsp from the
launch point (-2, -2), takeoff to RTL, as plan_mission flies them), optimal's method
and solve time, and both coverages re-checked with planner.coverage.coverage.plan_coverage.

Targets (issue 13): optimal within 1.3x of the bound on every map; at dz = 5 m,
alpha = 40 deg at least 90 % fewer waypoints than VWSGA+; 100.00 % coverage.

With --route-weight W, each map's optimal is planned again with route_weight W (the
same count, count-keeping swaps for a shorter tour) and its waypoints, route and
coverage are printed beside.

Usage: .venv/bin/python bench/viewpoints.py [--quick] [--seeds 1-10] [--time-limit S] [--route-weight W]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.constraints import Constraints  # noqa: E402
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402

Z_MIN_M = 25.0
WINDOWS = (5.0, 30.0)
ALPHAS = (40.0, 60.0)
BOUND_RATIO_TARGET = 1.3
FEWER_TARGET = 0.90


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    try:
        seeds = list(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must be N or N-M, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"seeds {text!r} is an empty range")
    return seeds


def run(seed: int, alpha: float, dz: float, time_limit: float, route_weight: float = 0.0) -> dict:
    proxy = monte_carlo_map(seed)
    c = Constraints(alpha_deg=alpha, z_min=Z_MIN_M, z_max=Z_MIN_M + dz)
    plus = plan_mission(proxy, c, "vwsga+", launch_xy=CLEAR_LAUNCH_XY)
    t0 = time.perf_counter()
    opt = plan_mission(proxy, c, "optimal", launch_xy=CLEAR_LAUNCH_XY, options={"time_limit": time_limit})
    wall = time.perf_counter() - t0
    s = opt.viewpoints.stats
    weighted = None
    if route_weight > 0:   # the same cover, then route_weight's count-keeping swaps
        weighted = plan_mission(proxy, c, "optimal", launch_xy=CLEAR_LAUNCH_XY,
                                options={"time_limit": time_limit, "route_weight": route_weight})
    return {"seed": seed, "alpha": alpha, "dz": dz, "plus": len(plus.viewpoints.points),
            "optimal": len(opt.viewpoints.points), "bound": s["bound"], "method": opt.viewpoints.method,
            "plus_route": plus.route_length_m, "optimal_route": opt.route_length_m, "solve_s": s["solve_s"],
            "wall_s": wall, "plus_cov": plus.coverage.percent, "optimal_cov": opt.coverage.percent,
            "weighted": None if weighted is None else len(weighted.viewpoints.points),
            "weighted_route": None if weighted is None else weighted.route_length_m,
            "weighted_cov": None if weighted is None else weighted.coverage.percent,
            "z_ok": bool(opt.viewpoints.points[:, 2].max() <= c.z_max + 1e-9
                         and opt.viewpoints.points[:, 2].min() >= c.z_min - 1e-9)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=_seeds, default=list(range(1, 11)), help="map seeds, N or N-M (default 1-10)")
    ap.add_argument("--quick", action="store_true", help="three maps (seeds 1-3)")
    ap.add_argument("--time-limit", type=float, default=60.0, help="optimal's MILP time limit per map, s (default 60)")
    ap.add_argument("--route-weight", type=float, default=0.0, metavar="W",
                    help="also plan optimal with route_weight W and print its waypoints and route beside")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.route_weight) and args.route_weight >= 0):
        ap.error(f"--route-weight must be a non-negative number, got {args.route_weight:g}")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        ap.error(f"--time-limit must be a positive number of seconds, got {args.time_limit:g}")
    seeds = args.seeds[:3] if args.quick else args.seeds
    head = (f"{'dz':>3} {'alpha':>5} {'seed':>4} {'VWSGA+':>6} {'optimal':>7} {'bound':>5} {'opt/bnd':>7} "
            f"{'V+/opt':>6} {'V+ route m':>10} {'opt route m':>11} {'cov V+/opt %':>13} {'solve s':>7}  method"
            + ("  | route_weight: wps, route m, cov %" if args.route_weight > 0 else ""))
    print(f"VWSGA+ vs optimal on monte_carlo_map(seed), seeds {seeds[0]}-{seeds[-1]}, z_min {Z_MIN_M:g} m, "
          f"MILP time limit {args.time_limit:g} s\n")
    print(head)
    print("-" * len(head))
    rows = []
    for dz in WINDOWS:
        for alpha in ALPHAS:
            for seed in seeds:
                r = run(seed, alpha, dz, args.time_limit, args.route_weight)
                rows.append(r)
                print(f"{dz:>3.0f} {alpha:>5.0f} {seed:>4} {r['plus']:>6} {r['optimal']:>7} {r['bound']:>5.0f} "
                      f"{r['optimal'] / r['bound']:>7.2f} {r['plus'] / r['optimal']:>6.1f} {r['plus_route']:>10.1f} "
                      f"{r['optimal_route']:>11.1f} {r['plus_cov']:>6.2f}/{r['optimal_cov']:<6.2f} "
                      f"{r['solve_s']:>7.1f}  {r['method']}"
                      + (f"  | {r['weighted']} {r['weighted_route']:.1f} {r['weighted_cov']:.2f}"
                         if r["weighted"] is not None else ""), flush=True)
    print("\nPer cell (mean; min-max)")
    for dz in WINDOWS:
        for alpha in ALPHAS:
            cell = [r for r in rows if r["dz"] == dz and r["alpha"] == alpha]
            fewer = np.array([1 - r["optimal"] / r["plus"] for r in cell])
            ratio = np.array([r["plus"] / r["optimal"] for r in cell])
            route = np.array([r["optimal_route"] / r["plus_route"] for r in cell])
            print(f"  dz {dz:>2.0f} m, alpha {alpha:>2.0f}: VWSGA+ {np.mean([r['plus'] for r in cell]):6.1f}, optimal "
                  f"{np.mean([r['optimal'] for r in cell]):5.1f} waypoints; {100 * fewer.mean():.1f} % fewer "
                  f"({100 * fewer.min():.1f}-{100 * fewer.max():.1f}); VWSGA+/optimal {ratio.min():.1f}-{ratio.max():.1f}x; "
                  f"route optimal/VWSGA+ {route.mean():.2f}"
                  + (f"; route_weight route / optimal's {np.mean([r['weighted_route'] / r['optimal_route'] for r in cell]):.3f}"
                     if cell[0]["weighted"] is not None else ""))
    tight = [r for r in rows if r["dz"] == 5.0 and r["alpha"] == 40.0]
    worst = max(r["optimal"] / r["bound"] for r in rows)
    least_fewer = min(1 - r["optimal"] / r["plus"] for r in tight)
    checks = [
        (f"optimal within {BOUND_RATIO_TARGET:g}x of the bound on every map (worst {worst:.3f})",
         worst <= BOUND_RATIO_TARGET),
        (f"at dz 5 m, alpha 40: at least {FEWER_TARGET:.0%} fewer waypoints than VWSGA+ (least {least_fewer:.1%})",
         least_fewer >= FEWER_TARGET),
        ("100.00 % Eq. 4.1 coverage on every optimal plan", all(r["optimal_cov"] == 100.0 for r in rows)),
        ("every optimal viewpoint inside [z_min, z_max]", all(r["z_ok"] for r in rows)),
    ]
    print("\nChecks")
    for text, ok in checks:
        print(f"  [{'PASS' if ok else 'FAIL'}] {text}")
    print(f"\noptimal planning wall time per map (pipeline, incl. VWSGA+ faces and visibility): mean "
          f"{np.mean([r['wall_s'] for r in rows]):.1f} s, max {max(r['wall_s'] for r in rows):.1f} s")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
