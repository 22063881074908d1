"""Planner scaling (issue 13 item 4): time, memory and waypoints against polyhedra count
for VWSGA, VWSGA+ and optimal, each plan made through plan_mission (what `flighttest
plan` does: validation, viewpoints, route, clearance repairs, mission check, Eq. 4.1
and dense coverage).

Maps: planner.maps.generators.forest_map at 106 trees/ha on a square sized for n trees
(1,700 polyhedra: 400 x 400 m, 16 ha; 5,300: ~707 x 707 m, 50 ha), and the pycrown
LiDAR sample's map (../shared/data/lidar/pycrown_CHM.tif, 187 crowns on 5.4 ha)
tiled 3 x 3 (planner/maps/lidar/tiling.py: 1,683 crowns on 48.8 ha). Constraints: alpha
60 deg, z 30-40 m AGL (the LiDAR row: 48-58 m, its crowns reach 44.6 m); VWSGA's
altitudes are unbounded by design (Eq. 3.1), so its runs get a 5,000 m ceiling.

Each run is its own process (honest peak RSS). Per run: wall and CPU seconds, peak
MB, waypoints, route km, the seconds (wall) of each plan_mission stage (viewpoints,
route, clearance repairs, Eq. 4.1 coverage, dense coverage, the rest), and for
optimal its method, bound and gap. Then the fitted growth exponent of wall time in n
per algorithm, and the issue's targets checked: <= 10 s wall at 1,700 polyhedra,
<= 30 s wall and <= 2 GB at ~5,300 (the machine may be shared: wall time counts
other processes' load too, CPU time does not).

Usage: .venv/bin/python bench/planner_scaling.py [--quick] [--n 200,500] [--algorithms vwsga+,optimal]
       [--no-lidar]
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import pipeline  # noqa: E402
from planner.constraints import Constraints  # noqa: E402
from planner.geometry.proxy import ProxyMap  # noqa: E402
from planner.maps.generators import forest_map  # noqa: E402

TREES_PER_HA = 106.0
FULL = (200, 500, 1000, 1700, 3000, 5300)
QUICK = (200, 500, 1000)
ALGORITHMS = ("vwsga", "vwsga+", "optimal")
TARGETS = {1700: (10.0, None), 5300: (30.0, 2048.0)}   # n: (wall s, peak MB)
STAGES = {"plan_viewpoints": "viewpoints", "sequence": "route", "make_clear": "repairs",
          "plan_coverage": "eq41", "plan_dense_coverage": "dense"}
LIDAR = "lidar"


def forest(n: int, seed: int = 1) -> ProxyMap:
    side = math.sqrt(n / TREES_PER_HA * 10_000)
    return forest_map(side, side, TREES_PER_HA, seed)


def lidar_map() -> ProxyMap | None:
    from planner.maps.lidar.build import proxy_from_file
    from planner.maps.lidar.samples import sample_dir
    from planner.maps.lidar.tiling import tiled

    folder = sample_dir()
    if folder is None or not (folder / "pycrown_CHM.tif").exists():
        return None
    return tiled(proxy_from_file(folder / "pycrown_CHM.tif", ground_amsl=2000.0).proxy, 3, 3)


def constraints(algorithm: str, z_min: float = 30.0) -> Constraints:
    return Constraints(alpha_deg=60.0, z_min=z_min, z_max=z_min + 10.0,
                       ceiling_agl=5000.0 if algorithm == "vwsga" else 122.0)


def one_run(what: str, algorithm: str) -> dict:
    proxy = lidar_map() if what == LIDAR else forest(int(what))
    z_min = 48.0 if what == LIDAR else 30.0
    warm = forest(5)   # compile the numba kernels before the clock starts
    pipeline.plan_mission(warm, constraints(algorithm, z_min), algorithm, launch_xy=(-2.0, -2.0))
    spent = dict.fromkeys(STAGES.values(), 0.0)
    for name, stage in STAGES.items():
        def timed(*args, _fn=getattr(pipeline, name), _stage=stage, **kwargs):
            start = time.perf_counter()
            try:
                return _fn(*args, **kwargs)
            finally:
                spent[_stage] += time.perf_counter() - start
        setattr(pipeline, name, timed)
    launch = tuple(np.asarray(proxy.boundary, float)[0] + [-2.0, -2.0])
    cpu0, wall0 = time.process_time(), time.perf_counter()
    result = pipeline.plan_mission(proxy, constraints(algorithm, z_min), algorithm, launch_xy=launch)
    wall = time.perf_counter() - wall0
    spent["rest"] = wall - sum(spent.values())
    stats = result.viewpoints.stats
    return {"what": what, "n": len(proxy.polyhedra), "algorithm": algorithm, "wall": wall,
            "cpu": time.process_time() - cpu0, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "waypoints": result.mission.n, "route_km": result.route_length_m / 1000, "coverage": result.coverage.percent,
            "stages": spent, "method": result.viewpoints.method,
            "bound": stats.get("bound"), "gap": stats.get("gap"), "tiles": stats.get("tiles")}


def _exponent(ns, ts) -> float:
    ok = [(n, t) for n, t in zip(ns, ts) if t > 0]
    if len(ok) < 2:
        return float("nan")
    return float(np.polyfit(np.log([n for n, _ in ok]), np.log([t for _, t in ok]), 1)[0])


def _row(r: dict) -> str:
    extra = ""
    if r["algorithm"] == "optimal":
        extra = f"  {r['method']} bound {r['bound']:g} gap {100 * r['gap']:.1f} %" + \
            (f" ({r['tiles']} tiles)" if r.get("tiles") else "")
    return (f"{r['algorithm']:8} {r['what']:>6} {r['n']:>5} {r['wall']:>7.1f} {r['cpu']:>7.1f} {r['peak_mb']:>7.0f} "
            f"{r['waypoints']:>6} {r['route_km']:>7.1f} {r['coverage']:>7.2f} "
            + " ".join(f"{r['stages'][s]:>6.1f}" for s in (*STAGES.values(), "rest")) + extra)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"n = {', '.join(map(str, QUICK))} only, no LiDAR row")
    parser.add_argument("--n", help="comma-separated polyhedra counts (overrides --quick)")
    parser.add_argument("--algorithms", default=",".join(ALGORITHMS))
    parser.add_argument("--no-lidar", action="store_true", help="leave out the tiled LiDAR row")
    parser.add_argument("--one", help=argparse.SUPPRESS)   # what:algorithm, run in a child process
    args = parser.parse_args(argv)
    if args.one:
        what, algorithm = args.one.rsplit(":", 1)
        print(json.dumps(one_run(what, algorithm)))
        return 0
    ns = [int(v) for v in args.n.split(",")] if args.n else list(QUICK if args.quick else FULL)
    runs = [str(n) for n in ns] + ([] if args.quick or args.no_lidar else [LIDAR])
    print("plan_mission on forest_map at 106 trees/ha (and the pycrown sample tiled 3 x 3); wall and CPU s, peak MB")
    print(f"{'algo':8} {'map':>6} {'n':>5} {'wall':>7} {'cpu':>7} {'peakMB':>7} {'wps':>6} {'km':>7} {'cov %':>7} "
          + " ".join(f"{s:>6}" for s in (*STAGES.values(), "rest")))
    verdicts = []
    for algorithm in args.algorithms.split(","):
        rows = []
        for what in runs:
            done = subprocess.run([sys.executable, __file__, "--one", f"{what}:{algorithm}"],
                                  capture_output=True, text=True)
            if done.returncode:
                print(f"{algorithm:8} {what:>6} failed: {(done.stderr.strip().splitlines() or ['?'])[-1]}")
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(_row(row), flush=True)
        forests = [r for r in rows if r["what"] != LIDAR]
        if len(forests) >= 2:
            print(f"{algorithm}: wall time grows as n^{_exponent([r['n'] for r in forests], [r['wall'] for r in forests]):.2f}"
                  f", CPU as n^{_exponent([r['n'] for r in forests], [r['cpu'] for r in forests]):.2f}")
        for r in forests:
            if r["n"] in TARGETS:
                wall_max, mb_max = TARGETS[r["n"]]
                met = r["wall"] <= wall_max and (mb_max is None or r["peak_mb"] <= mb_max)
                verdicts.append(f"{algorithm} at {r['n']}: {r['wall']:.1f} s wall (<= {wall_max:g} s)"
                                + (f", {r['peak_mb']:.0f} MB (<= {mb_max:g} MB)" if mb_max else "")
                                + f": {'met' if met else 'NOT met'}")
    print("\ntargets (issue 13 item 4):")
    for v in verdicts or ["none of the target sizes (1,700, 5,300) was run"]:
        print("  " + v)
    return 0


if __name__ == "__main__":
    sys.exit(main())
