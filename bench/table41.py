"""Table 4.1 of the seed, planned: the Monte Carlo study of Sec. 4.2 without flying.

Cells: alpha in {40, 60} deg x altitude window dz = z_max - z_min in {5, ..., 30} m,
`--trials` Monte Carlo maps per cell (the seed: 15, n = 180 per algorithm). Map t is
monte_carlo_map(SEED + t) in every cell, so cells differ only by their constraints.
For VWSGA, LAWN30, LAWN70, VWSGA-capped, VWSGA+ and optimal (issue 13: set cover over
VWSGA+'s faces; no seed value) it runs planner.pipeline's
plan_mission (validation, viewpoints, fast-tsp route from the launch point (-2, -2)
just outside the south-west corner, clear of every generated map's polyhedra,
clearance repairs, mission, Eq. 4.1 coverage) and prints coverage, the seen shares of
side-face area and open ground sampled every 0.5 m (planner/coverage/dense_coverage.py),
waypoints, route distance and the least planned clearance beside the seed's values, then the checks
the issue asks for, timing, and the route length of the default solver against
python-tsp 2-opt.

z_min (not stated in the seed): 25 m, the tallest polyhedron Sec. 4.2 can generate.
The lawnmowers fly at z_min whatever dz, which is what makes the seed's lawnmower
distances constant per FOV (std 0.00 in the 40 and 60 deg sections). Of 25, 27 and
30 m, 25 m brings VWSGA-capped's coverage closest to the seed's (all / 40 / 60:
87.5 / 80.7 / 94.2 %). The regulatory ceiling is off: the seed's VWSGA ignores it.

Usage: .venv/bin/python bench/table41.py [--trials N] [--quick] [--z-min M] [--jobs J]
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.constraints import Constraints  # noqa: E402
from planner.coverage.coverage import coverage  # noqa: E402
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402
from planner.route.route import route_length, sequence  # noqa: E402
from planner.viewpoints.vwsga import plan_vwsga  # noqa: E402

ALPHAS = (40.0, 60.0)
WINDOWS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
ALGORITHMS = ("vwsga", "lawn30", "lawn70", "vwsga-capped", "vwsga+", "optimal")
LABELS = {"vwsga": "VWSGA", "lawn30": "LAWN30", "lawn70": "LAWN70", "vwsga-capped": "VWSGA-capped",
          "vwsga+": "VWSGA+", "optimal": "optimal"}
OPTIMAL_TIME_LIMIT_S = 20.0
SEED = 4100
Z_MIN_M = 25.0
Z_SM_M = 0.5
# Seed Table 4.1: section -> algorithm -> (coverage %, distance m), each (mean, std).
SEED_TABLE = {
    "all": {"vwsga": ((100.00, 0.00), (485.36, 89.91)), "lawn30": ((22.32, 7.64), (332.39, 11.57)),
            "lawn70": ((45.16, 12.77), (475.93, 44.12)), "vwsga-capped": ((87.47, 14.36), (401.92, 68.19)),
            "vwsga+": ((100.00, 0.00), (474.75, 85.96))},
    40.0: {"vwsga": ((100.00, 0.00), (540.63, 76.75)), "lawn30": ((18.89, 5.56), (343.93, 0.00)),
           "lawn70": ((38.73, 10.54), (519.93, 0.00)), "vwsga-capped": ((80.73, 16.06), (425.41, 70.47)),
           "vwsga+": ((100.00, 0.00), (530.59, 76.01))},
    60.0: {"vwsga": ((100.00, 0.00), (378.43, 57.19)), "lawn30": ((25.75, 7.91), (320.85, 0.00)),
           "lawn70": ((51.59, 11.55), (431.93, 0.00)), "vwsga-capped": ((94.21, 8.05), (430.10, 64.75)),
           "vwsga+": ((100.00, 0.00), (418.92, 52.70))},
}


def run_map(job: tuple[int, float, float, float, float]) -> list[dict]:
    """Plan every algorithm on one map of one cell; one row per algorithm."""
    trial, alpha, dz, z_min, two_opt_s, optimal_s = job
    proxy = monte_carlo_map(SEED + trial)
    c = Constraints(alpha_deg=alpha, z_min=z_min, z_max=z_min + dz, z_sm=Z_SM_M, ceiling_agl=math.inf)
    rows = []
    for alg in ALGORITHMS:
        t0 = time.perf_counter()
        result = plan_mission(proxy, c, alg, launch_xy=CLEAR_LAUNCH_XY,
                              options={"time_limit": optimal_s} if alg == "optimal" else None)
        clearance = result.stats["clearance"]
        row = {"trial": trial, "alpha": alpha, "dz": dz, "alg": alg, "coverage": result.coverage.percent,
               "side": 100.0 * result.dense.side_fraction, "ground": 100.0 * result.dense.ground_fraction,
               "waypoints": result.mission.n, "distance": result.route_length_m,
               "clearance": clearance["min_m"], "transit": len(clearance["transit_waypoints"]),
               "repaired": bool(clearance["repairs"]),
               "z_max": float(result.viewpoints.points[:, 2].max()), "z_cap": c.z_max,
               "pipeline_s": time.perf_counter() - t0, "method": result.viewpoints.method}
        if alg in ("vwsga", "vwsga+"):
            t0 = time.perf_counter()
            plan = plan_vwsga(proxy, c, variant=alg)
            row["plan_s"] = time.perf_counter() - t0
            row["by_method"] = plan.stats["viewpoints_by_method"]
            row["class_misses"] = plan.stats["colour_class_misses"]
            if alg == "vwsga+":
                whole = coverage(proxy, plan.points, alpha)
                row["whole_faces_pct"] = 100.0 * whole.faces_seen / whole.faces_total
            if trial == 0 and two_opt_s > 0:
                start = np.array([*CLEAR_LAUNCH_XY, c.z_min])
                lengths, secs = [], []
                for solver in ("fast-tsp", "2-opt"):
                    t0 = time.perf_counter()
                    order = sequence(plan.points, start, solver=solver,
                                     time_limit_s=two_opt_s if solver == "2-opt" else None)
                    secs.append(time.perf_counter() - t0)
                    lengths.append(route_length(plan.points, order, start))
                row["route_ratio"] = lengths[0] / lengths[1]
                row["route_time_ratio"] = secs[0] / secs[1]
                row["route_points"] = len(plan.points)
        rows.append(row)
    return rows


def ms(values) -> str:
    v = np.asarray(values, float)
    return f"{v.mean():7.2f} ± {v.std():6.2f}"


def print_table(rows: list[dict]) -> None:
    head = (f"{'algorithm':<13} {'coverage (%, ↑)':>17} {'side area (%)':>17} {'ground (%)':>17}"
            f" {'waypoints':>17} {'distance (m, ↓)':>17}"
            f" {'min clear (m)':>13} {'repaired':>8}   | seed: {'coverage':>16} {'distance':>17}")
    print(head)
    print("-" * len(head))
    for section in ("all", 40.0, 60.0):
        sub = [r for r in rows if section == "all" or r["alpha"] == section]
        n = len(sub) // len(ALGORITHMS)
        print(("All trials" if section == "all" else f"{section:g}° FOV") + f" (n={n})")
        for alg in ALGORITHMS:
            mine = [r for r in sub if r["alg"] == alg]
            low = min(r["clearance"] for r in mine)
            fixed = sum(r["repaired"] for r in mine)
            seed = "(not in the seed)"
            if alg in SEED_TABLE[section]:
                (cm, cs), (dm, dsd) = SEED_TABLE[section][alg]
                seed = f"{cm:7.2f} ± {cs:6.2f} {dm:7.2f} ± {dsd:6.2f}"
            print(f"{LABELS[alg]:<13} {ms([r['coverage'] for r in mine]):>17} {ms([r['side'] for r in mine]):>17}"
                  f" {ms([r['ground'] for r in mine]):>17} {ms([r['waypoints'] for r in mine]):>17}"
                  f" {ms([r['distance'] for r in mine]):>17} {low:>13.2f} {fixed:>4}/{len(mine):<3}"
                  f"   |       {seed}")


def mean_of(rows, alg, key, alpha=None):
    return float(np.mean([r[key] for r in rows if r["alg"] == alg and (alpha is None or r["alpha"] == alpha)]))


def print_checks(rows: list[dict]) -> bool:
    cov = {a: np.array([r["coverage"] for r in rows if r["alg"] == a]) for a in ALGORITHMS}
    over = max(r["z_max"] - r["z_cap"] for r in rows if r["alg"] == "vwsga+")
    checks = [
        ("VWSGA coverage 100.00 ± 0.00 %", bool(np.all(cov["vwsga"] == 100.0))),
        ("VWSGA+ coverage 100.00 ± 0.00 %", bool(np.all(cov["vwsga+"] == 100.0))),
        ("optimal coverage 100.00 ± 0.00 %", bool(np.all(cov["optimal"] == 100.0))),
        (f"optimal never above z_max (max z - z_max = "
         f"{max(r['z_max'] - r['z_cap'] for r in rows if r['alg'] == 'optimal'):+.3f} m)",
         max(r["z_max"] - r["z_cap"] for r in rows if r["alg"] == "optimal") <= 1e-9),
        ("optimal never more waypoints than VWSGA+ on a map", all(
            o["waypoints"] <= p["waypoints"] for o, p in zip([r for r in rows if r["alg"] == "optimal"],
                                                             [r for r in rows if r["alg"] == "vwsga+"]))),
        (f"VWSGA+ never above z_max (max z - z_max = {over:+.3f} m)", over <= 1e-9),
        (f"VWSGA-capped below 100 % on average ({cov['vwsga-capped'].mean():.2f} %)", cov["vwsga-capped"].mean() < 100),
        (f"every plan keeps the 3 m clearance (least {min(r['clearance'] for r in rows):.3f} m)",
         min(r["clearance"] for r in rows) >= 3.0 - 1e-6),
        (f"LAWN30 < LAWN70 < VWSGA-capped ({cov['lawn30'].mean():.2f} < {cov['lawn70'].mean():.2f} < "
         f"{cov['vwsga-capped'].mean():.2f} %)", cov["lawn30"].mean() < cov["lawn70"].mean() < cov["vwsga-capped"].mean()),
    ]
    print("\nChecks")
    for text, ok in checks:
        print(f"  [{'PASS' if ok else 'FAIL'}] {text}")
    return all(ok for _, ok in checks)


def print_timing(rows: list[dict], wall_s: float, two_opt_s: float) -> None:
    plus = np.array([r["plan_s"] for r in rows if r["alg"] == "vwsga+"])
    base = np.array([r["plan_s"] for r in rows if r["alg"] == "vwsga"])
    pipe = sum(r["pipeline_s"] for r in rows)
    print("\nTiming")
    print(f"  wall time {wall_s:.1f} s for {len(rows)} plans with coverage (pipeline time summed: {pipe:.1f} s)")
    print(f"  VWSGA+ planning per map: mean {plus.mean():.3f} s, max {plus.max():.3f} s "
          f"= {plus.mean() / base.mean():.1f}x VWSGA's {base.mean():.3f} s in this run")
    for dz in WINDOWS:
        cell = [r for r in rows if r["alg"] == "vwsga+" and r["dz"] == dz]
        by = {m: np.mean([r["by_method"][m] for r in cell if r["by_method"].get(m) is not None] or [np.nan])
              for m in ("three-colouring", "hitting-set-greedy")}
        milp = [(r["by_method"]["hitting-set-milp"], r["by_method"]["hitting-set-greedy"]) for r in cell
                if r["by_method"].get("hitting-set-milp") is not None]
        milp_text = (f"MILP {np.mean([m for m, _ in milp]):.1f} vs greedy {np.mean([g for _, g in milp]):.1f} "
                     f"on the {len(milp)} small maps" if milp else "no map small enough for the MILP")
        print(f"    dz = {dz:4.0f} m: {np.mean([r['plan_s'] for r in cell]):.3f} s, "
              f"{np.mean([r['waypoints'] for r in cell]):6.1f} waypoints; viewpoints by colour class "
              f"{by['three-colouring']:.1f} (missing {np.mean([r['class_misses'] for r in cell]):.1f} triangles), "
              f"greedy {by['hitting-set-greedy']:.1f}, {milp_text}; used "
              f"{', '.join(sorted({r['method'] for r in cell}))}")
    ratio = [r for r in rows if "route_ratio" in r]
    if ratio:
        print(f"  route length fast-tsp / python-tsp 2-opt (2-opt budget {two_opt_s:g} s) on map 0 of each cell:")
        for label, keep in (("<= 150 points", lambda k: k <= 150), ("> 150 points", lambda k: k > 150)):
            sel = [r for r in ratio if keep(r["route_points"])]
            if sel:
                lr = np.array([r["route_ratio"] for r in sel])
                tr = np.array([r["route_time_ratio"] for r in sel])
                print(f"    {label}: {len(sel)} sets, length ratio mean {lr.mean():.3f} (min {lr.min():.3f}, "
                      f"max {lr.max():.3f}), time ratio mean {tr.mean():.2f}")


def print_differences(rows: list[dict], z_min: float) -> None:
    print("\nWhere and why we differ from the seed")
    for alpha in ALPHAS:
        seeded = [a for a in ALGORITHMS if a in SEED_TABLE[alpha]]
        d = {a: mean_of(rows, a, "distance", alpha) for a in seeded}
        c = {a: mean_of(rows, a, "coverage", alpha) for a in seeded}
        print(f"  {alpha:g}°: " + ", ".join(
            f"{LABELS[a]} cov {c[a] - SEED_TABLE[alpha][a][0][0]:+.1f} pt / dist {d[a] - SEED_TABLE[alpha][a][1][0]:+.0f} m"
            for a in seeded))
    whole = [r["whole_faces_pct"] for r in rows if "whole_faces_pct" in r]
    print(f"""  - Lawnmowers are seen from their camera triggers (one every transect spacing along each
    transect, QGroundControl's trigger-by-distance with front overlap = side overlap), flown at
    z_min = {z_min:g} m, or 3 m over the map's tallest tree where a transect would come nearer
    than the planner's 3 m clearance. The seed states neither its lawnmower altitude nor its trigger model; a
    higher lawnmower sees more side faces inside its wider cone, which is the likeliest reason our
    LAWN70 sits below the seed's 45 %.
  - VWSGA+ is 100 % on its own subdivided proxy, as the seed counts it (Steiner vertices included).
    Measured on the original, undivided side faces it sees {np.mean(whole):.2f} % of them: a long
    face can need more than one cone at z <= z_max, which Eq. 4.1 (all vertices from ONE viewpoint)
    cannot credit.
  - Distances: ours are the planned 3D polyline (vertical climb at (-2, -2) outside the corner to
    z_min = {z_min:g} m, the route with the transit waypoints that climb over trees within the 3 m
    clearance, return at the last altitude and descent), not a simulated quadrotor
    trajectory; the seed's launch/landing profile and start point are not stated. VWSGA's long
    flat triangles to the area's corners give altitudes near 110 m at 40°, whose climbs dominate.
  - VWSGA+ here bounds every distance Eq. 3.1 uses (quad diagonals, sqrt(2) grid diagonals) by
    d_hat, so it adds more Steiner points than the seed's recipe and chooses vantage vertices by
    hitting set when the colouring breaks; its waypoint count grows as d_hat shrinks (Fig. 4.5).
  - Map shapes are unstated in the seed (footprint radius 2-5 m, tops shrunk 0.75-0.95 here).""")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=15, help="maps per (alpha, dz) cell (seed: 15)")
    ap.add_argument("--quick", action="store_true", help="2 maps per cell and a 2 s 2-opt budget")
    ap.add_argument("--z-min", type=float, default=Z_MIN_M, help=f"z_min in m (default {Z_MIN_M:g})")
    ap.add_argument("--two-opt-s", type=float, default=10.0,
                    help="time budget of python-tsp 2-opt per route comparison (map 0 of each cell); 0 skips")
    ap.add_argument("--optimal-time-limit", type=float, default=OPTIMAL_TIME_LIMIT_S,
                    help=f"optimal's MILP time limit per map, s (default {OPTIMAL_TIME_LIMIT_S:g})")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (the machine is shared: default 1)")
    args = ap.parse_args(argv)
    trials = 2 if args.quick else args.trials
    two_opt = min(args.two_opt_s, 2.0) if args.quick else args.two_opt_s
    jobs = [(t, a, dz, args.z_min, two_opt, args.optimal_time_limit) for a in ALPHAS for dz in WINDOWS for t in range(trials)]
    print(f"Table 4.1 (planned): {trials} maps per cell x {len(ALPHAS) * len(WINDOWS)} cells, z_min = {args.z_min:g} m, "
          f"z_sm = {Z_SM_M:g} m, maps monte_carlo_map({SEED} + t)\n")
    t0 = time.perf_counter()
    if args.jobs > 1:
        with multiprocessing.Pool(args.jobs) as pool:
            rows = [r for rs in pool.map(run_map, jobs) for r in rs]
    else:
        rows = [r for job in jobs for r in run_map(job)]
    wall = time.perf_counter() - t0
    print_table(rows)
    ok = print_checks(rows)
    print_timing(rows, wall, two_opt)
    print_differences(rows, args.z_min)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
