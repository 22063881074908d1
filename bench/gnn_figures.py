"""Figs. A.4 and A.5 of the seed (Appendix A): G1 training loss and accuracy over steps,
three runs each at lambda = 0 (dotted) and lambda = 0.5 (solid), one colour per run.

A dataset of --count Voronoi graphs (planner.learning.dataset, base seed --seed; made,
or resumed, in --data) is split once: its last --held-out share is never trained on.
Each run trains G1 (planner.learning.train) with its own weight and batch-order seed
(0, 1, 2). The figures go to docs/images/gnn-fig-a4-loss.png and gnn-fig-a5-accuracy.png,
and the held-out accuracy of every run, computed at its last step, to
docs/images/gnn-figures.json and to stdout.

Needs the optional `gnn` extra (pip install -e '.[gnn]'); without it the script says
so and exits 0 (it is one of `make bench`'s scripts). --quick: a tiny run, figures to
runs/gnn-figures/ instead of docs/.

Usage: OMP_NUM_THREADS=1 .venv/bin/python bench/gnn_figures.py [--quick] [--count N] [--steps K]
"""
from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

from planner.learning import extra  # noqa: E402
from planner.learning.dataset import DatasetSpec, generate_dataset  # noqa: E402

LAMBDAS = (0.0, 0.5)
RUN_COLOURS = ("tab:red", "tab:green", "tab:blue")
SMOOTH = 25   # steps in the moving average of the training curves


def moving_average(v: np.ndarray, k: int) -> np.ndarray:
    """Trailing mean over up to k steps (the first steps average what there is)."""
    c = np.cumsum(np.insert(np.asarray(v, float), 0, 0.0))
    n = np.arange(1, len(v) + 1)
    lo = np.maximum(n - k, 0)
    return (c[n] - c[lo]) / (n - lo)


def read_log(path: Path) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(path.open()))
    out = {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}
    return out


def plot(logs: dict[tuple[float, int], dict], out_dir: Path, loss: str) -> tuple[Path, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.outfile import save_figure

    paths = []
    tail = "" if loss == "canonical" else f"-{loss}"
    how = "canonical labels" if loss == "canonical" else "permutation-invariant cross entropy"
    for what, title, name in (("loss", f"G1 training loss ({how}): cross entropy, Eq. A.4 (thin: Eq. A.6's total)",
                               f"gnn-fig-a4-loss{tail}.png"),
                              ("accuracy", f"G1 prediction accuracy ({how}), with and without the cosine penalty",
                               f"gnn-fig-a5-accuracy{tail}.png")):
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        for (lam, run), log in sorted(logs.items()):
            style = "-" if lam > 0 else ":"
            colour = RUN_COLOURS[run % len(RUN_COLOURS)]
            # the loss figure draws the cross-entropy term, which both lambdas share (at
            # lambda 0.5 the total adds 0.5 x the cosine term: drawn thin beside it)
            train = {"loss": "ce", "accuracy": "accuracy" if loss == "canonical" else "perm_accuracy"}[what]
            if train in log:   # (logs written before perm_accuracy was logged have held-out values only)
                ax.plot(log["step"], moving_average(log[train], SMOOTH), style, color=colour, lw=1.4,
                        label=f"run {run + 1}, λ = {lam:g} (train, {SMOOTH}-step mean)")
            if what == "loss" and lam > 0:
                ax.plot(log["step"], moving_average(log["loss"], SMOOTH), style, color=colour, lw=0.7, alpha=0.45)
            if what == "accuracy":
                held = log["held_out_accuracy" if loss == "canonical" else "held_out_perm_accuracy"]
                at = ~np.isnan(held)
                ax.plot(log["step"][at], held[at], style, color=colour, lw=0.9, marker="o",
                        ms=3, alpha=0.7, label=f"run {run + 1}, λ = {lam:g} (held out)")
        ax.set_xlabel("training step")
        ax.set_ylabel("loss" if what == "loss" else "share of nodes with the right class")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, ncol=2)
        fig.tight_layout()
        paths.append(save_figure(fig, out_dir / name))
        plt.close(fig)
    return paths[0], paths[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--count", type=int, default=5000)
    ap.add_argument("--loss", choices=("canonical", "permutation"), default="canonical",
                    help="G1's cross entropy: on the canonical labels (the seed's), or the least over relabellings")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--data", type=Path, default=ROOT / "runs" / "gnn-figures" / "data")
    ap.add_argument("--out-dir", type=Path)
    ap.add_argument("--plot-only", action="store_true", help="draw the figures again from the runs' logs")
    args = ap.parse_args()
    if not extra.available():
        print(f"gnn_figures: skipped: the optional gnn extra is not installed ({extra.INSTALL})")
        return 0
    if args.quick:
        args.count, args.steps, args.runs = 120, 60, 1
        args.data = ROOT / "runs" / "gnn-figures" / "quick-data"
    out_dir = args.out_dir or (ROOT / "runs" / "gnn-figures" if args.quick else ROOT / "docs" / "images")

    if args.plot_only:
        logs = {(lam, run): read_log(ROOT / "runs" / "gnn-figures" / f"g1-{args.loss}-lambda{lam:g}-run{run + 1}"
                                     / "log.csv") for lam in LAMBDAS for run in range(args.runs)}
        print("figures:", *plot(logs, out_dir, args.loss))
        return 0
    from planner.learning.train import TrainConfig, train_g1

    spec = DatasetSpec(count=args.count, seed=args.seed)
    t0 = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        made = generate_dataset(args.data, spec, map_fn=pool.map)
    print(f"dataset: {spec.count} graphs ({made.graphs} made now, {time.perf_counter() - t0:.0f} s)")
    logs, results = {}, []
    for lam in LAMBDAS:
        for run in range(args.runs):
            cfg = TrainConfig(lam=lam, steps=args.steps, seed=run, eval_every=max(args.steps // 15, 1),
                              loss=args.loss)
            model_dir = ROOT / "runs" / "gnn-figures" / f"g1-{args.loss}-lambda{lam:g}-run{run + 1}"
            s = train_g1(args.data, model_dir, cfg)
            logs[(lam, run)] = read_log(model_dir / "log.csv")
            results.append({"lambda": lam, "run": run + 1, "held_out_accuracy": s["held_out_accuracy"],
                            "held_out_perm_accuracy": s["held_out_perm_accuracy"],
                            "held_out_loss": s["held_out_loss"], "seconds": round(s["seconds"], 1)})
            print(f"lambda {lam:g} run {run + 1}: held-out accuracy {s['held_out_accuracy']:.4f} "
                  f"(up to a colour permutation {s['held_out_perm_accuracy']:.4f}), loss {s['held_out_loss']:.4f}, "
                  f"{s['seconds']:.0f} s")
    a4, a5 = plot(logs, out_dir, args.loss)
    key = "held_out_accuracy" if args.loss == "canonical" else "held_out_perm_accuracy"
    by_lam = {f"{lam:g}": float(np.mean([r[key] for r in results if r["lambda"] == lam])) for lam in LAMBDAS}
    summary = {"dataset": spec.as_dict(), "loss": args.loss, "steps": args.steps,
               "held_out_graphs": int(np.ceil(0.1 * spec.count)), "runs": results, "accuracy": key,
               "mean_held_out_accuracy": by_lam, "figures": [a4.name, a5.name]}
    from planner.outfile import write_text

    tail = "" if args.loss == "canonical" else f"-{args.loss}"
    write_text(out_dir / f"gnn-figures{tail}.json", json.dumps(summary, indent=1) + "\n")
    for lam, acc in by_lam.items():
        print(f"lambda {lam}: mean {key.replace('_', ' ')} over {args.runs} runs {acc:.4f}")
    print(f"figures: {a4}, {a5}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
