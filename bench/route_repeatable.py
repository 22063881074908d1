"""Repeatable routes (issue 26.4): the default route solver `ils` against `fast-tsp`.

`ils` counts its kicks from a fixed seed; fast-tsp searches for a wall-clock budget
(1 ms a point, 0.05-1 s). For random points in a 40 m-per-sqrt(100)-points square band
and for the viewpoints of real VWSGA+ plans on forest stands, each solver is run twice
on the same input. Printed per case: points, route length of each (m) and their ratio
(ils / fast-tsp; below 1 is ils shorter), seconds of each, and whether each gave the
same order both times.

Usage: .venv/bin/python bench/route_repeatable.py [--quick] [--sizes 100,300,1000,3000] [--seed 0]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import pipeline  # noqa: E402
from planner.constraints import Constraints  # noqa: E402
from planner.maps.generators import forest_map  # noqa: E402
from planner.route.route import route_length, sequence  # noqa: E402

SOLVERS = ("ils", "fast-tsp")


def random_case(k: int, seed: int) -> np.ndarray:
    side = 40.0 * math.sqrt(k / 100)
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, side, (k, 2)), rng.uniform(25, 30, k)])


def forest_case(trees: int, seed: int) -> np.ndarray:
    side = math.sqrt(trees / 106.0 * 10_000)
    proxy = forest_map(side, side, 106.0, seed)
    result = pipeline.plan_mission(proxy, Constraints(alpha_deg=60.0, z_min=30.0, z_max=40.0), "vwsga+",
                                   launch_xy=(-2.0, -2.0))   # the seed rule (plan_mission's default)
    return np.array([[w.x, w.y, w.z] for w in result.mission.waypoints])


def measure(points: np.ndarray) -> dict:
    start = np.array([points[:, 0].min() - 2.0, points[:, 1].min() - 2.0, points[:, 2].min()])
    out = {}
    for solver in SOLVERS:
        t0 = time.perf_counter()
        first = sequence(points, start, solver=solver)
        seconds = time.perf_counter() - t0
        again = sequence(points.copy(), start, solver=solver)
        out[solver] = (route_length(points, first, start), seconds, bool(np.array_equal(first, again)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="random 100 and 300 points only")
    ap.add_argument("--sizes", default="100,300,1000,3000", help="random point counts")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sizes = (100, 300) if args.quick else tuple(int(s) for s in args.sizes.split(","))
    measure(random_case(30, 99))   # compile the kernels before any clock
    cases = [(f"random {k}", random_case(k, args.seed + k)) for k in sizes]
    if not args.quick:
        cases += [(f"VWSGA+ {n} trees", forest_case(n, args.seed + 1)) for n in (100, 300)]
    print(f"{'case':<20} {'points':>6} {'ils m':>9} {'fast-tsp m':>10} {'ratio':>7} {'ils s':>6} "
          f"{'fast s':>6}  same order twice (ils, fast-tsp)")
    for name, points in cases:
        r = measure(points)
        (li, si, ri), (lf, sf, rf) = r["ils"], r["fast-tsp"]
        print(f"{name:<20} {len(points):>6} {li:>9.1f} {lf:>10.1f} {li / lf:>7.4f} {si:>6.2f} {sf:>6.2f}  "
              f"{'yes' if ri else 'NO'}, {'yes' if rf else 'no'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
