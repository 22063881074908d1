"""Robust planning at scale (issue 22): wall time and peak resident memory of planning
to the robust visibility rule, each map in its own process, beside the seed rule's on
the same map in the same run (the baseline the ratio is taken against).

Maps:
- forest: the 1,700-tree, 16 ha stand (planner.maps.generators.forest_map at 106 trees/ha,
  bench/forest_bench.py's), VWSGA+ at alpha 60, z 30-40 (the viewpoint planner with
  its repair, as plan_viewpoints runs it): target <= 30 s on 2 cores;
- lidar: `flighttest plan forest.json --algorithm vwsga+ --alpha 85 --z-min 40
  --z-max 70 --launch=-2,-2` of the lidR MixedConifer proxy (ground 2000 m AMSL), the
  whole pipeline (plan_mission): target peak RSS < 4 GB;
- meadowbrook: the Meadowbrook demo's flights (scenarios/meadowbrook.py: VWSGA and
  VWSGA+ at the thermal and visual windows; lawn70 has no repair), plan_mission as a
  scenario flight plans them: target peak RSS < 4 GB, and the time decides the demo's rule.

Figures, not assertions. Usage: .venv/bin/python bench/robust_scale.py
[--maps forest,lidar,meadowbrook] [--rules seed,robust] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MAPS = ("forest", "lidar", "meadowbrook")
LIDAR_SAMPLE = "lidR_MixedConifer.laz"   # in planner.maps.lidar.samples.sample_dir()


def _forest(rule):
    from planner.constraints import Constraints
    from planner.maps.generators import forest_map
    from planner.viewpoints.algorithms import plan_viewpoints

    stand = forest_map(400.0, 400.0, 106.0, 0)
    plan = plan_viewpoints("vwsga+", stand, Constraints(60.0, 30.0, 40.0), rule=rule)
    return [{"flight": "vwsga+", "trees": len(stand.polyhedra), "viewpoints": int(len(plan.points)),
             "repair_added": plan.stats.get("repair_added"), "not_coverable_samples": plan.stats.get(
                 "not_coverable_samples")}]


def _lidar(rule):
    import tempfile

    from planner.constraints import Constraints
    from planner.maps.lidar.samples import sample_dir
    from planner.maps.mapfile import load_map
    from planner.pipeline import plan_mission

    lidar = (sample_dir() or Path("../shared/data/lidar")) / LIDAR_SAMPLE
    with tempfile.TemporaryDirectory() as tmp:   # the map as `flighttest proxy` writes it
        subprocess.run([str(Path(sys.executable).parent / "flighttest"), "proxy", str(lidar), "--ground-amsl", "2000",
                        "--out", f"{tmp}/forest.json"], check=True, capture_output=True)
        proxy = load_map(f"{tmp}/forest.json")
    result = plan_mission(proxy, Constraints(85.0, 40.0, 70.0), "vwsga+", launch_xy=(-2.0, -2.0), rule=rule)
    return [_row("vwsga+", result, proxy)]


def _meadowbrook(rule):
    from planner.pipeline import plan_mission
    from scenarios.mapsource import resolve_map
    from scenarios.meadowbrook import MEADOWBROOK

    proxy = resolve_map(MEADOWBROOK.map, 0)
    rows = []
    for spec in MEADOWBROOK.flights:
        if spec.planned_algorithm.startswith("lawn"):
            continue
        t0 = time.monotonic()
        result = plan_mission(proxy, spec.constraints(proxy), spec.planned_algorithm, solver=spec.solver,
                              launch_xy=MEADOWBROOK.launch_xy, transect_angle_deg=spec.transect_angle_deg,
                              cruise_speed_ms=spec.cruise_speed_ms, options=dict(spec.options), rule=rule)
        rows.append(_row(spec.label, result, proxy) | {"plan_s": time.monotonic() - t0})
    return rows


def _row(label, result, proxy) -> dict:
    v = result.stats["visibility"]
    return {"flight": label, "polyhedra": len(proxy.polyhedra), "viewpoints": int(len(result.viewpoints.points)),
            "repair_added": v["repair_added"], "eq41_seed": result.coverage.percent, "eq41_rule": v["percent"],
            "coverable_percent": v["coverable_percent"], "side_percent": v["side_percent"]}


def child(name: str, rule_name: str) -> dict:
    from planner.coverage.visibility import rule_named

    rule = rule_named(rule_name)
    t0 = time.monotonic()
    rows = {"forest": _forest, "lidar": _lidar, "meadowbrook": _meadowbrook}[name](rule)
    return {"map": name, "rule": rule_name, "wall_s": time.monotonic() - t0, "rows": rows,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default=",".join(MAPS))
    ap.add_argument("--rules", default="seed,robust")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(*args.child), default=float))
        return 0
    out = []
    for name in args.maps.split(","):
        runs = {}
        for rule in args.rules.split(","):
            # a fresh process per run: its peak RSS is its own (numba's compiled cache is shared on disk)
            proc = subprocess.run([sys.executable, __file__, "--child", name, rule], capture_output=True, text=True)
            if proc.returncode:
                print(f"{name} {rule}: failed\n{proc.stderr[-2000:]}", flush=True)
                continue
            run = json.loads(proc.stdout.strip().splitlines()[-1])
            runs[rule] = run
            out.append(run)
            print(f"{name:<12} {rule:<7} wall {run['wall_s']:7.1f} s  peak RSS {run['peak_rss_mb']:7.0f} MB  "
                  + "; ".join(", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items())
                              for r in run["rows"]), flush=True)
        if "seed" in runs and "robust" in runs:
            print(f"{name:<12} robust / seed: time x{runs['robust']['wall_s'] / runs['seed']['wall_s']:.1f}, "
                  f"peak RSS x{runs['robust']['peak_rss_mb'] / runs['seed']['peak_rss_mb']:.1f}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
