"""Planner speed at forest scale (issue 13): VWSGA+ and VWSGA on forest stands of
n = 200, 500, 1000, 1700 polyhedra (--quick: 200, 500).

Each map is planner.maps.generators.forest_map at 106 trees/ha on a square sized for n
trees (1,700 polyhedra: the 16 ha, 400 x 400 m stand). Per run it prints the CPU
time of each stage (graph: proxy_graph with cut and merge; triangulation: Steiner
subdivision and points, CDT, top extension; viewpoints: colouring, vantage vertices,
altitudes, the invariant check; coverage: plan_coverage; route: sequence with
fast-tsp, whose search budget is min(2 s, 2 ms per point) by design), the total in wall and CPU seconds, the
process's peak resident memory (each run is its own process), then the fitted growth
exponent of each stage in n. For n <= --reference-max it also runs the pre-change
cut and merge and coverage (kept below as reference functions) on the same input and
prints their time, the ratio, and whether they gave the same bridges and the same
report. Figures, not assertions.

Usage: .venv/bin/python bench/forest_bench.py [--quick] [--n 200,500] [--variants vwsga+,vwsga]
       [--alpha 60] [--z-min 30] [--z-max 40] [--reference-max 500]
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
import shapely
import shapely.prepared
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Polygon

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.constraints import Constraints  # noqa: E402
from planner.construction import graph  # noqa: E402
from planner.coverage import coverage as coverage_module  # noqa: E402
from planner.coverage.coverage import CONE_TOLERANCE_M, CoverageReport, plan_coverage  # noqa: E402
from planner.geometry.occlusion import line_of_sight  # noqa: E402
from planner.geometry.proxy import ProxyError, ProxyMap  # noqa: E402
from planner.maps.generators import forest_map  # noqa: E402
from planner.route.route import sequence  # noqa: E402
from planner.viewpoints import vwsga  # noqa: E402

TREES_PER_HA = 106.0
STAGES = ("graph", "triangulation", "viewpoints", "coverage", "route")
_STAGE_OF = {"proxy_graph": "graph", "subdivide_proxy": "triangulation", "add_steiner_points": "triangulation",
             "refine_long_edges": "triangulation", "constrained_delaunay": "triangulation",
             "extend_with_tops": "triangulation", "three_colouring": "viewpoints", "select_vantage": "viewpoints",
             "altitudes": "viewpoints", "uncovered_duties": "viewpoints"}


# --- the pre-change implementations, kept only to measure against -----------------

def _reference_bridge_is_clear(a, b, obstacles, bridges: list[LineString], inside) -> bool:
    shrink = 1e-7 * (b - a)
    seg = LineString([a + shrink, b - shrink])
    return inside.contains(seg) and not obstacles.intersects(seg) and not any(seg.intersects(s) for s in bridges)


def reference_cut_and_merge(rings: list[np.ndarray], *, candidates: int = 8) -> np.ndarray:
    """cut_and_merge before issue 13: every round re-queries every unlinked hole against
    a new KD-tree and tests each candidate against every earlier bridge."""
    starts = np.cumsum([0] + [len(r) for r in rings])
    xy = np.concatenate(rings)
    inside = shapely.prepared.prep(Polygon(rings[0]))
    holes = [Polygon(r) for r in rings[1:]]
    obstacles = shapely.prepared.prep(shapely.union_all(holes)) if holes else None
    linked, unlinked = [0], list(range(1, len(rings)))
    bridges, lines = [], []
    while unlinked:
        pool = np.concatenate([np.arange(starts[r], starts[r + 1]) for r in linked])
        tree = cKDTree(xy[pool])
        k = min(candidates, len(pool))
        best = None
        for h in unlinked:
            mine = np.arange(starts[h], starts[h + 1])
            dist, j = tree.query(xy[mine], k=k)
            dist, j = dist.reshape(len(mine), k), j.reshape(len(mine), k)
            for flat in np.argsort(dist, axis=None):
                r, c = np.unravel_index(flat, dist.shape)
                if best is not None and dist[r, c] >= best[0]:
                    break
                a, b = mine[r], pool[j[r, c]]
                if _reference_bridge_is_clear(xy[a], xy[b], obstacles, lines, inside):
                    best = (dist[r, c], h, a, b)
                    break
        if best is None:
            raise ProxyError("reference cut and merge: stuck")
        _, h, a, b = best
        bridges.append((int(a), int(b)))
        lines.append(LineString([xy[a], xy[b]]))
        linked.append(h)
        unlinked.remove(h)
    return np.array(bridges, dtype=np.int64).reshape(-1, 2)


def reference_coverage(proxy: ProxyMap, viewpoints: np.ndarray, alpha_deg: float, *,
                       extra_vertices: np.ndarray | None = None) -> CoverageReport:
    """coverage() before issue 13: dense (viewpoints x targets) cone and visibility
    matrices, every ray tested against every polyhedron's box (side faces only)."""
    counted, targets, faces, face_poly, face_side = coverage_module.eq41_targets(proxy, extra_vertices=extra_vertices)
    views = np.atleast_2d(np.asarray(viewpoints, float)).reshape(-1, 3)
    reach = np.linalg.norm(views[:, None, :2] - targets[None, :, :2], axis=2)
    in_cone = reach <= (views[:, None, 2] - targets[None, :, 2]) * np.tan(np.radians(alpha_deg) / 2) + CONE_TOLERANCE_M
    seen = line_of_sight(proxy, views, targets, mask=in_cone)
    vertex_seen = seen[:, : len(counted)].any(axis=0)
    face_seen = np.array([seen[:, f].all(axis=1).any() for f in faces], dtype=bool)
    f_seen, v_seen = int(face_seen.sum()), int(vertex_seen.sum())
    total = len(faces) + len(counted)
    return CoverageReport(100.0 * (f_seen + v_seen) / total if total else 100.0, f_seen, len(faces), v_seen,
                          len(counted), np.array(face_poly), np.array(face_side), face_seen, counted, vertex_seen)


def reference_two_opt_polish(dist: np.ndarray, path: np.ndarray) -> np.ndarray:
    """route._two_opt_polish before issue 13, in numpy: O(n) temporaries per i."""
    path = np.asarray(path).copy()
    n = len(path)
    improved = True
    while improved:
        improved = False
        for i in range(n - 2):
            a, b = path[i], path[i + 1]
            c = path[i + 2:]
            d = np.append(path[i + 3:], -1)
            before = dist[a, b] + np.where(d >= 0, dist[c, np.maximum(d, 0)], 0.0)
            after = dist[a, c] + np.where(d >= 0, dist[b, np.maximum(d, 0)], 0.0)
            gain = before - after
            j = int(np.argmax(gain))
            if gain[j] > 1e-9 * max(1.0, before[j]):
                path[i + 1:i + 3 + j] = path[i + 1:i + 3 + j][::-1]
                improved = True
    return path


# --- one run, in its own process ---------------------------------------------------

def stand(n: int, seed: int = 1) -> ProxyMap:
    """The forest_map square holding n trees at TREES_PER_HA."""
    side = math.sqrt(n / TREES_PER_HA * 10_000)
    return forest_map(side, side, TREES_PER_HA, seed)


def _timed(name: str, fn, spent: dict, captured: dict):
    def wrapper(*args, **kwargs):
        start = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[_STAGE_OF[name]] += time.process_time() - start
            if name == "proxy_graph":
                captured["proxy"] = args[0]
    return wrapper


def one_run(n: int, variant: str, constraints: Constraints, reference: bool) -> dict:
    proxy = stand(n)
    warm = stand(5)   # load the numba ray caster before the clock starts
    plan_coverage(warm, vwsga.plan_vwsga(warm, constraints, variant=variant), constraints.alpha_deg)
    spent = dict.fromkeys(STAGES, 0.0)
    captured: dict = {}
    for name in _STAGE_OF:
        setattr(vwsga, name, _timed(name, getattr(vwsga, name), spent, captured))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    plan = vwsga.plan_vwsga(proxy, constraints, variant=variant)
    start = time.process_time()
    report = plan_coverage(proxy, plan, constraints.alpha_deg)
    spent["coverage"] = time.process_time() - start
    start = time.process_time()
    sequence(plan.points, np.array([-2.0, -2.0, constraints.z_min]))
    spent["route"] = time.process_time() - start
    out = {"n": len(proxy.polyhedra), "variant": variant, "stages": spent, "total": time.perf_counter() - wall0,
           "cpu": time.process_time() - cpu0, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "viewpoints": len(plan.points), "coverage": report.percent}
    if reference:
        rings = graph._rings(captured["proxy"])
        start = time.process_time()
        new = graph.cut_and_merge(rings)
        new_s = time.process_time() - start
        start = time.process_time()
        old = reference_cut_and_merge(rings)
        out["ref_graph"] = {"new_s": new_s, "old_s": time.process_time() - start, "same": bool(np.array_equal(new, old))}
        cov_proxy = plan.coverage_proxy or proxy
        start = time.process_time()
        old_cov = reference_coverage(cov_proxy, plan.points, constraints.alpha_deg, extra_vertices=plan.extra_vertices)
        out["ref_coverage"] = {"new_s": spent["coverage"], "old_s": time.process_time() - start,
                               "same": bool(old_cov.percent == report.percent
                                            and np.array_equal(old_cov.face_seen, report.face_seen)
                                            and np.array_equal(old_cov.vertex_seen, report.vertex_seen))}
    return out


def _exponent(ns, ts) -> float:
    ok = [(n, t) for n, t in zip(ns, ts) if t > 0]
    if len(ok) < 2:
        return float("nan")
    x, y = np.log([n for n, _ in ok]), np.log([t for _, t in ok])
    return float(np.polyfit(x, y, 1)[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n = 200, 500 only")
    parser.add_argument("--n", help="comma-separated polyhedra counts (overrides --quick)")
    parser.add_argument("--variants", default="vwsga+,vwsga")
    parser.add_argument("--alpha", type=float, default=60.0)
    parser.add_argument("--z-min", type=float, default=30.0)
    parser.add_argument("--z-max", type=float, default=40.0)
    parser.add_argument("--reference-max", type=int, default=500,
                        help="run the pre-change cut and merge and coverage up to this n (they grow as n^2-n^3)")
    parser.add_argument("--one", help=argparse.SUPPRESS)   # n:variant:reference, run in a child process
    args = parser.parse_args(argv)
    constraints = Constraints(alpha_deg=args.alpha, z_min=args.z_min, z_max=args.z_max)
    if args.one:
        n, variant, ref = args.one.split(":")
        print(json.dumps(one_run(int(n), variant, constraints, ref == "1")))
        return 0
    ns = [int(v) for v in args.n.split(",")] if args.n else ([200, 500] if args.quick else [200, 500, 1000, 1700])
    print(f"forest_map at {TREES_PER_HA:g} trees/ha, alpha {args.alpha:g} deg, z {args.z_min:g}-{args.z_max:g} m; "
          "CPU seconds per stage (the machine may be shared), total in wall and CPU seconds")
    head = f"{'variant':8} {'n':>5} " + " ".join(f"{s:>13}" for s in STAGES) + \
        f" {'wall':>7} {'cpu':>7} {'peak MB':>8} {'views':>6} {'cov %':>7}"
    for variant in args.variants.split(","):
        print(head)
        rows = []
        for n in ns:
            cmd = [sys.executable, __file__, "--one", f"{n}:{variant}:{int(n <= args.reference_max)}",
                   "--alpha", str(args.alpha), "--z-min", str(args.z_min), "--z-max", str(args.z_max)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode:
                print(f"{variant:8} {n:>5} failed: {done.stderr.strip().splitlines()[-1:]}")
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{variant:8} {row['n']:>5} " + " ".join(f"{row['stages'][s]:>13.2f}" for s in STAGES) +
                  f" {row['total']:>7.2f} {row['cpu']:>7.2f} {row['peak_mb']:>8.0f} {row['viewpoints']:>6}"
                  f" {row['coverage']:>7.2f}")
            for what in ("ref_graph", "ref_coverage"):
                if what in row:
                    r = row[what]
                    print(f"{'':14} {what[4:]:>9} before the change: {r['old_s']:.2f} s vs {r['new_s']:.2f} s now "
                          f"({r['old_s'] / max(r['new_s'], 1e-9):.1f}x faster), same result: {r['same']}")
        if len(rows) >= 2:
            got = [r["n"] for r in rows]
            print("growth exponent in n: " + ", ".join(
                f"{s} {_exponent(got, [r['stages'][s] for r in rows]):.2f}" for s in STAGES) +
                f", total cpu {_exponent(got, [r['cpu'] for r in rows]):.2f}")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
