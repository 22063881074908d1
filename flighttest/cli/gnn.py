"""`flighttest gnn dataset|train|evaluate`: the seed's Appendix A graph neural network.

`dataset` writes the G1 / G2 training graphs (planner.learning.dataset) as resumable
shards, instances in parallel over a process pool (`--jobs`) or a Dask scheduler
(`--scheduler`); `train` fits G1 or G2 (planner.learning.g1, the optional `gnn` extra:
PyTorch and PyTorch Geometric) and logs loss and accuracy per step; `evaluate` runs the
exported weights with the numpy forward pass (planner.learning.inference), no extra.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import os
import sys
import time
from pathlib import Path

GNN_EXTRA = "pip install -e '.[gnn]'"


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default unless it has none (or it is a flag's False)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        return action.help if action.default in (None, False) else super()._get_help_string(action)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gnn", help="the Appendix A graph neural network: training graphs, G1 and G2 training",
                       description="`gnn dataset` makes the G1/G2 training graphs (Voronoi frustum maps through "
                       "the VWSGA stages); `gnn train` fits G1 (GraphSAGE, Eqs. A.3-A.6) or G2 on them. Training "
                       f"needs the optional extra: {GNN_EXTRA}.",
                       epilog="Example: flighttest gnn dataset --count 2000 --out data/gnn --jobs 2; "
                       "flighttest gnn train data/gnn --model g1 --lambda 0.5 --steps 2000 --out models/g1")
    gsub = p.add_subparsers(dest="gnn_command", required=True, metavar="SUBCOMMAND")

    d = gsub.add_parser("dataset", help="write Appendix A's training graphs as resumable .npz shards",
                        description="Voronoi pyramidal-frustum maps (3-15 polyhedra of 3-5 sides), each through "
                        "cut and merge, constrained Delaunay and three-colouring; per graph node features "
                        "(normalised x, y, z; standardised degree), COO edges with distances, the canonical "
                        "G1 colour class and the G2 altitude case. Shards already complete are skipped, so an "
                        "interrupted run resumes where it stopped.", formatter_class=_DefaultsHelp)
    d.add_argument("--count", type=int, required=True, metavar="N", help="graphs in the dataset (the seed: 40000)")
    d.add_argument("--out", required=True, metavar="DIR", help="dataset folder (created; a rerun resumes it)")
    d.add_argument("--jobs", type=int, default=1, metavar="J", help="worker processes (1: this process)")
    d.add_argument("--seed", type=int, default=0, metavar="S", help="base seed; instance i's map seed follows "
                   "from (S, i) alone")
    d.add_argument("--shard-size", type=int, default=1000, metavar="K", help="graphs per shard")
    d.add_argument("--no-top-faces", action="store_true",
                   help="label altitudes as the SAR planner does, no vertex taking a top face (G2 case 3 unused)")
    d.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://HOST:PORT) to run the instances "
                   "on instead of local processes; needs the `distributed` package")
    d.set_defaults(func=run_dataset)

    t = gsub.add_parser("train", help="train G1 (GraphSAGE, Eq. A.3) with the cosine penalty of Eq. A.5, or G2",
                        description="GraphSAGE G1: SAGEConv layers from h hidden channels halving per layer, ReLU "
                        "and dropout, a linear 3-class output; loss Eq. A.6 (cross entropy plus lambda times the "
                        "mean cosine similarity of neighbouring softmax predictions). A held-out share of the "
                        "graphs is never trained on; loss and accuracy per step go to MODEL_DIR/log.csv, the "
                        "model to MODEL_DIR/g1.pt. `--model g2` trains the same stack on G2's four altitude cases, "
                        "the waypoint flag (the label-0 class) a fifth input, to MODEL_DIR/g2.pt. Needs the "
                        "optional extra: "
                        f"{GNN_EXTRA}.", formatter_class=_DefaultsHelp)
    t.add_argument("data", metavar="DIR", help="a dataset folder made by `flighttest gnn dataset`")
    t.add_argument("--model", choices=("g1", "g2"), default="g1",
                   help="g1: the colour class; g2: the altitude case, given the waypoint flag (cross entropy only)")
    t.add_argument("--lambda", dest="lam", type=float, default=0.5, metavar="L",
                   help="weight of the cosine penalty, Eq. A.6 (0: cross entropy only)")
    t.add_argument("--steps", type=int, default=1000, metavar="K", help="optimiser steps")
    t.add_argument("--out", required=True, metavar="MODEL_DIR",
                   help="folder for g1.pt (g2.pt), log.csv and summary.json")
    t.add_argument("--hidden", type=int, default=128, metavar="H", help="hidden channels of the first layer "
                   "(the seed's h)")
    t.add_argument("--layers", type=int, default=3, metavar="N", help="SAGEConv layers")
    t.add_argument("--dropout", type=float, default=0.2, metavar="P", help="dropout probability")
    t.add_argument("--batch", type=int, default=32, metavar="G", help="graphs per step")
    t.add_argument("--lr", type=float, default=0.005, metavar="RATE", help="Adam learning rate")
    t.add_argument("--held-out", type=float, default=0.1, metavar="SHARE",
                   help="share of the graphs kept out of training")
    t.add_argument("--eval-every", type=int, default=50, metavar="K",
                   help="held-out loss and accuracy every K steps")
    t.add_argument("--loss", choices=("canonical", "permutation"), default="canonical",
                   help="canonical: Eq. A.4 on the canonical labels (the seed's); permutation: the least cross "
                   "entropy over the six relabellings of each graph")
    t.add_argument("--seed", type=int, default=0, metavar="S", help="weights, split and batch order")
    t.add_argument("--threads", type=int, default=1, metavar="T", help="torch CPU threads")
    t.set_defaults(func=run_train)

    e = gsub.add_parser("evaluate", help="held-out accuracy of trained G1 / G2 weights, without torch",
                        description="Runs the weights `gnn train` exported (MODEL_DIR/g1.npz, g2.npz) with the "
                        "numpy forward pass on the graphs that training held out (the same dataset spec: its last "
                        "instances), or on every graph of DIR when it is another dataset; prints the accuracy on "
                        "the canonical labels and up to a colour permutation (G1), and over all and over the "
                        "waypoint nodes (G2). Needs no optional extra.")
    e.add_argument("data", metavar="DIR", help="a dataset folder made by `flighttest gnn dataset`")
    e.add_argument("--model", required=True, action="append", metavar="MODEL_DIR",
                   help="a folder `gnn train` wrote (give it twice for G1 and G2)")
    e.add_argument("--json", action="store_true", help="print the figures as JSON")
    e.set_defaults(func=run_evaluate)


def user_errors() -> tuple[type[BaseException], ...]:
    from planner.learning.extra import MissingExtra

    return (MissingExtra,)


class _Progress:
    """A rich progress bar on a terminal, a line every 5 % (and at the end) elsewhere."""

    def __init__(self, total: int, what: str):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.total, self.what, self.last_pct, self.first = total, what, -1, None
        self.console = Console(stderr=True)
        self.bar = Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                            console=self.console, transient=False) if self.console.is_terminal else None
        self.task = self.bar.add_task(what, total=total) if self.bar else None
        self.t0 = time.monotonic()

    def __enter__(self):
        if self.bar:
            self.bar.start()
        return self

    def __exit__(self, *exc):
        if self.bar:
            self.bar.stop()

    def __call__(self, done: int, total: int) -> None:
        if self.bar:
            self.bar.update(self.task, completed=done)
            return
        if self.first is None:   # the graphs of shards skipped as complete: not made by this run
            self.first = done
        pct = 100 * done // max(total, 1)
        if pct // 5 != self.last_pct // 5 or done == total:
            self.last_pct = pct
            rate = (done - self.first) / max(time.monotonic() - self.t0, 1e-9)
            print(f"{self.what}: {done}/{total} ({pct} %, {rate:.0f}/s)", file=sys.stderr, flush=True)


def _worker_init() -> None:
    """A pool worker: one thread for numpy's BLAS, and the runner decides on Ctrl-C."""
    import signal

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_dataset(args: argparse.Namespace) -> int:
    from planner.learning.dataset import DatasetSpec, generate_dataset
    from planner.outfile import OutputError

    if args.count < 1 or args.shard_size < 1 or args.jobs < 1:
        raise OutputError("dataset: --count, --shard-size and --jobs must be >= 1")
    if args.seed < 0:
        raise OutputError(f"dataset: --seed must be >= 0, got {args.seed}")
    spec = DatasetSpec(count=args.count, seed=args.seed, shard_size=args.shard_size, top_faces=not args.no_top_faces)
    pool = None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise OutputError("dataset --scheduler: needs the 'distributed' package (pip install distributed)") \
                from None
        pool = Client(args.scheduler).get_executor()
    elif args.jobs > 1:
        pool = concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs, initializer=_worker_init,
                                                      mp_context=multiprocessing.get_context("spawn"))
    try:
        with _Progress(spec.count, "gnn dataset") as progress:
            run = generate_dataset(args.out, spec, map_fn=pool.map if pool else map, progress=progress)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    print(f"{args.out}: {spec.count} graphs in {spec.n_shards} shards; wrote {len(run.written)} shards "
          f"({run.graphs} graphs, {run.seconds:.1f} s, {run.rate:.1f} graphs/s), skipped {len(run.skipped)} "
          "complete")
    return 0


def run_train(args: argparse.Namespace) -> int:
    from planner.learning.extra import require_extra

    from planner.outfile import OutputError

    positive = {"--steps": args.steps, "--hidden": args.hidden, "--layers": args.layers, "--batch": args.batch,
                "--eval-every": args.eval_every, "--threads": args.threads}
    bad = [f"{k} {v} (a count >= 1)" for k, v in positive.items() if v < 1]
    if not 0 < args.held_out < 1:
        bad.append(f"--held-out {args.held_out:g} (a share in (0, 1))")
    if not 0 <= args.dropout < 1 or not args.lr > 0 or args.lam < 0:
        bad.append(f"--dropout {args.dropout:g} / --lr {args.lr:g} / --lambda {args.lam:g} "
                   "(dropout in [0, 1), lr > 0, lambda >= 0)")
    if bad:
        raise OutputError(f"train: {'; '.join(bad)}")
    require_extra()
    from planner.learning.train import TrainConfig, train_g1

    cfg = TrainConfig(model=args.model, lam=args.lam, steps=args.steps, hidden=args.hidden, layers=args.layers,
                      dropout=args.dropout, batch=args.batch, lr=args.lr, held_out=args.held_out,
                      eval_every=args.eval_every, loss=args.loss, seed=args.seed, threads=args.threads)
    result = train_g1(args.data, args.out, cfg, echo=lambda line: print(line, file=sys.stderr, flush=True))
    lam = f" (lambda {cfg.lam:g})" if args.model == "g1" else ""
    print(f"{args.out}: {args.model.upper()} trained {cfg.steps} steps on {result['train_graphs']} graphs{lam}; "
          f"held-out ({result['held_out_graphs']} graphs): accuracy {result['held_out_accuracy']:.4f}, "
          f"loss {result['held_out_loss']:.4f}; {result['seconds']:.0f} s")
    if "held_out_waypoint_accuracy" in result:
        print(f"G2 on the held-out waypoint nodes (cases 1-3): accuracy {result['held_out_waypoint_accuracy']:.4f}; "
              f"confusion (rows: label 0-3, columns: prediction) {result['held_out_confusion']}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    import json

    from planner.learning.dataset import load_dataset
    from planner.learning.inference import forward, load_weights, node_accuracies, stacked
    from planner.outfile import OutputError

    samples, spec = load_dataset(args.data)
    rows = []
    for folder in args.model:
        try:
            summary = json.loads((Path(folder) / "summary.json").read_text())
        except (OSError, ValueError):
            raise OutputError(f"--model {folder}: no readable summary.json; give a folder `gnn train` wrote") from None
        name = summary.get("model", "g1")
        weights_path = Path(folder) / f"{name}.npz"
        if not weights_path.exists():
            raise OutputError(f"--model {folder}: no {name}.npz (made by `gnn train` since the numpy export)")
        same = summary.get("dataset") == spec.as_dict()
        graphs = samples[summary["held_out_first_instance"]:] if same else samples
        x, ei, y, node_ptr = stacked(graphs, name)
        logits = forward(load_weights(weights_path), x, ei)
        acc, perm = node_accuracies(logits, y, node_ptr)
        row = {"model": name, "folder": str(folder), "graphs": len(graphs),
               "which": "held out in training" if same else "all (another dataset)", "accuracy": acc}
        if name == "g1":
            row["accuracy_up_to_permutation"] = perm
        else:
            on = y > 0
            row["waypoint_accuracy"] = float((logits.argmax(1)[on] == y[on]).mean()) if on.any() else float("nan")
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    for r in rows:
        extra_text = (f", up to a colour permutation {r['accuracy_up_to_permutation']:.4f}" if r["model"] == "g1"
                      else f", on the waypoint nodes {r['waypoint_accuracy']:.4f}")
        print(f"{r['model'].upper()} ({r['folder']}) on {r['graphs']} graphs, {r['which']}: "
              f"accuracy {r['accuracy']:.4f}{extra_text}")
    return 0
