"""The price of robustness (issue 22): per map family and algorithm, planned to the seed's
visibility rule and to the robust one, the viewpoints, route length and planning time,
and what the plan keeps when every viewpoint is moved.

Families (maps not tuned on: seeds --seed, alpha 40 deg, z 25-30 m by default):
montecarlo (planner.maps.generators.monte_carlo_map, Sec. 4.2), voronoi (Appendix A),
alley (adversarial: rows of tall narrow frustums 3 m apart, whose ground and lower
sides are seen from nearly overhead only) and lidar (a 40 x 40 m window of the
lidR MixedConifer sample's proxy, planner.maps.lidar; skipped where the sample is absent).

Per plan (plan_mission, coordinates as written): viewpoints (and how many the repair
added), route length, planning wall time; Eq. 4.1 under the seed's and the robust rule;
the side-face and ground shares seen from the exact viewpoints (faces from the front at
>= 5 deg) and the worst of --draws draws that move every viewpoint uniformly within
2 m horizontally and 1 m vertically. Beside each map: what the altitude band can see
(a 1 m lattice at three altitudes: exactly, and robustly) — the yardstick of "within
1 point". With --forest: the robust planning time of VWSGA+ and optimal on the
1,700-tree, 16 ha stand (bench/forest_bench.py's). Figures, not assertions; the JSON
of every figure goes to --json.

Usage: .venv/bin/python bench/coverage_robust.py [--families montecarlo,voronoi,alley,lidar]
       [--algorithms vwsga,vwsga-capped,vwsga+,optimal,lawn30] [--rules seed,robust] [--seed 101] [--draws 20] [--forest]
       [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.constraints import Constraints  # noqa: E402
from planner.coverage.coverage_check import seen_rule, shifts  # noqa: E402
from planner.coverage.surface_cover import rule_dense  # noqa: E402
from planner.coverage.visibility import ROBUST, SEED  # noqa: E402
from planner.geometry.proxy import Polyhedron, ProxyMap  # noqa: E402
from planner.maps.generators import forest_map, monte_carlo_map, voronoi_map  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402
from planner.viewpoints.cover_repair import band_candidates  # noqa: E402

FAMILIES = ("montecarlo", "voronoi", "alley", "lidar")
ALGORITHMS = ("vwsga", "vwsga-capped", "vwsga+", "optimal", "lawn30")
SPACING_M = 1.0


def alley_map(seed: int) -> ProxyMap:
    """Rows of tall, narrow square frustums 3 m apart (a boundary-hugging map)."""
    rng = np.random.default_rng(seed)
    base = monte_carlo_map(seed)
    polys = []
    for i, x in enumerate(np.arange(8.0, 33.0, 6.0)):
        for j, y in enumerate(np.arange(8.0, 33.0, 6.0)):
            w, h = 1.5 + rng.uniform(0, 0.5), rng.uniform(12.0, 20.0)
            b = np.array([[x - w, y - w, 0], [x + w, y - w, 0], [x + w, y + w, 0], [x - w, y + w, 0]], float)
            t = b.copy()
            t[:, :2] = (b[:, :2] - [x, y]) * 0.85 + [x, y]
            t[:, 2] = h
            polys.append(Polyhedron(b, t, f"R{i}C{j}"))
    return ProxyMap(base.boundary, tuple(polys), base.origin, name=f"alley-{seed}")


def lidar_map() -> ProxyMap | None:
    """A 40 x 40 m window of the MixedConifer proxy (whole polyhedra inside it), or None."""
    try:
        from planner.maps.lidar.build import proxy_from_file
        from planner.maps.lidar.samples import sample_dir
        path = Path(sample_dir()) / "lidR_MixedConifer.laz"
        if not path.exists():
            return None
        proxy = proxy_from_file(path, ground_amsl=300.0).proxy
    except Exception as exc:   # a missing sample or reader: the family is skipped, saying why
        print(f"lidar: skipped ({exc})", flush=True)
        return None
    lo = np.asarray(proxy.boundary, float)[:, :2].min(0) + 10.0
    inside = [p for p in proxy.polyhedra if (np.asarray(p.bottom)[:, :2] >= lo + 1).all()
              and (np.asarray(p.bottom)[:, :2] <= lo + 39).all()]
    ring = np.array([lo, lo + [40, 0], lo + [40, 40], lo + [0, 40]])
    return ProxyMap(ring, tuple(inside), proxy.origin, name="mixedconifer-40m")


def family_map(name: str, seed: int) -> ProxyMap | None:
    return {"montecarlo": lambda: monte_carlo_map(seed), "voronoi": lambda: voronoi_map(seed),
            "alley": lambda: alley_map(seed), "lidar": lidar_map}[name]()


def band(proxy: ProxyMap, c: Constraints) -> dict:
    """What a 1 m lattice at three altitudes of the band sees: exactly and robustly."""
    cands = band_candidates(proxy, np.zeros((0, 3)), c, grid_m=1.0)
    exact = rule_dense(proxy, cands, c.alpha_deg, seen_rule(ROBUST), spacing_m=SPACING_M)
    robust = rule_dense(proxy, cands, c.alpha_deg, ROBUST, spacing_m=SPACING_M)
    return {"candidates": len(cands), "side": 100 * exact.side_fraction, "ground": 100 * exact.ground_fraction,
            "robust_side": 100 * robust.side_fraction, "robust_ground": 100 * robust.ground_fraction}


def measure(proxy: ProxyMap, c: Constraints, algorithm: str, rule, draws: int, seed: int) -> dict:
    t0 = time.monotonic()
    result = plan_mission(proxy, c, algorithm, rule=rule, launch_xy=tuple(np.asarray(proxy.boundary)[0, :2]))
    plan_s = time.monotonic() - t0
    plan = result.viewpoints
    views = plan.points if plan.camera_points is None else plan.camera_points
    exact = seen_rule(ROBUST)
    seen = rule_dense(proxy, views, c.alpha_deg, exact, spacing_m=SPACING_M)
    rng = np.random.default_rng(seed)
    worst_side, worst_ground = np.inf, np.inf
    for _ in range(draws):
        moved = views + shifts(rng, len(views), 2.0, 1.0)
        d = rule_dense(proxy, moved, c.alpha_deg, exact, spacing_m=SPACING_M)
        worst_side, worst_ground = min(worst_side, 100 * d.side_fraction), min(worst_ground, 100 * d.ground_fraction)
    v = result.stats["visibility"]
    return {"rule": rule.name, "viewpoints": int(len(plan.points)), "repair_added": v["repair_added"],
            "export_repair_added": v["export_repair_added"], "route_m": result.route_length_m, "plan_s": plan_s,
            "eq41_seed": result.coverage.percent, "eq41_rule": v["percent"], "eq41_coverable": v["coverable_percent"],
            "not_coverable": len(v["not_coverable"]), "side": 100 * seen.side_fraction,
            "ground": 100 * seen.ground_fraction, "worst_side": worst_side, "worst_ground": worst_ground,
            "bound": plan.stats.get("bound"), "objective": plan.stats.get("objective"),
            "robust_bound": plan.stats.get("robust_bound")}


def _of_bound(row: dict) -> str:
    """optimal's viewpoints over its cover's lower bound (and over the robust elements'
    own bound, where the fragile samples were covered too); blank for the others."""
    if not row.get("bound"):
        return ""
    text = f"{row['viewpoints'] / row['bound']:>7.2f}x of {row['bound']:g}"
    if row.get("robust_bound"):
        text += f" ({row['viewpoints'] / row['robust_bound']:.2f}x of the robust elements' {row['robust_bound']:g})"
    return text


def forest_timing(c: Constraints, algorithms=("vwsga+", "optimal")) -> list[dict]:
    """Robust planning wall time (the viewpoint planner with its repair, as
    plan_viewpoints runs it) on the 1,700-tree stand (bench/forest_bench.py's)."""
    from planner.viewpoints.algorithms import plan_viewpoints

    stand = forest_map(400.0, 400.0, 106.0, 0)
    out = []
    for algorithm in algorithms:
        t0 = time.monotonic()
        try:
            plan = plan_viewpoints(algorithm, stand, c, rule=ROBUST)
            row = {"algorithm": algorithm, "trees": len(stand.polyhedra), "plan_s": time.monotonic() - t0,
                   "viewpoints": int(len(plan.points)), "repair_added": plan.stats.get("repair_added"),
                   "surface_samples": plan.stats.get("surface_samples")}
        except Exception as exc:   # reported, not hidden: the figure is what the run gave
            row = {"algorithm": algorithm, "trees": len(stand.polyhedra), "plan_s": time.monotonic() - t0,
                   "error": str(exc)}
        print(f"forest {row}", flush=True)
        out.append(row)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--algorithms", default=",".join(ALGORITHMS))
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--alpha", type=float, default=40.0)
    ap.add_argument("--z-min", type=float, default=25.0)
    ap.add_argument("--z-max", type=float, default=30.0)
    ap.add_argument("--forest", action="store_true", help="also the 1,700-tree robust planning time")
    ap.add_argument("--forest-only", action="store_true", help="only the 1,700-tree robust planning time")
    ap.add_argument("--rules", default="seed,robust", help="the rules to plan each map to (seed, robust)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rules = [{"seed": SEED, "robust": ROBUST}[name] for name in args.rules.split(",")]
    c = Constraints(args.alpha, args.z_min, args.z_max)
    if args.forest_only:
        rows = forest_timing(c, args.algorithms.split(",") if args.algorithms != ",".join(ALGORITHMS) else
                             ("vwsga+", "optimal"))
        if args.json:
            args.json.write_text(json.dumps({"forest": rows}, indent=1, default=float))
        return 0
    out = {"constraints": vars(args) | {"json": str(args.json)}, "maps": []}
    print(f"{'family':<11} {'algorithm':<13} {'rule':<7} {'vp':>4} {'+rep':>4} {'route m':>8} {'plan s':>7} "
          f"{'Eq41 seed':>9} {'Eq41 rule':>9} {'side':>6} {'ground':>6} {'worst side':>10} {'worst gnd':>9} "
          f"{'vp/bound':>8}", flush=True)
    for family in args.families.split(","):
        proxy = family_map(family, args.seed)
        if proxy is None:
            continue
        yard = band(proxy, c)
        print(f"{family:<11} band: a 1 m lattice of {yard['candidates']} sees side {yard['side']:.1f} %, ground "
              f"{yard['ground']:.1f} % (robustly {yard['robust_side']:.1f} %, {yard['robust_ground']:.1f} %)",
              flush=True)
        rows = []
        for algorithm in args.algorithms.split(","):
            for rule in rules:
                try:
                    row = measure(proxy, c, algorithm, rule, args.draws, args.seed)
                except Exception as exc:   # a refused plan is a figure too
                    print(f"{family:<11} {algorithm:<13} {rule.name:<7} refused: {exc}", flush=True)
                    rows.append({"algorithm": algorithm, "rule": rule.name, "error": str(exc)})
                    continue
                row["algorithm"] = algorithm
                rows.append(row)
                print(f"{family:<11} {algorithm:<13} {rule.name:<7} {row['viewpoints']:>4} {row['repair_added']:>4} "
                      f"{row['route_m']:>8.0f} {row['plan_s']:>7.1f} {row['eq41_seed']:>9.2f} {row['eq41_rule']:>9.2f} "
                      f"{row['side']:>6.1f} {row['ground']:>6.1f} {row['worst_side']:>10.1f} "
                      f"{row['worst_ground']:>9.1f} {_of_bound(row)}", flush=True)
        out["maps"].append({"family": family, "map": proxy.name, "polyhedra": len(proxy.polyhedra), "band": yard,
                            "plans": rows})
    if args.forest:
        out["forest"] = forest_timing(c)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
