"""Training G1 (Appendix A, Fig. A.3) on a dataset folder of planner.learning.dataset:
a fixed held-out split, Adam on mini-batches of graphs, loss Eq. A.6, and per step the
loss, its two terms and the accuracy, written to a CSV (what Figs. A.4 / A.5 plot).
G2 (Fig. A.6) trains the same way on the altitude cases, its input the node features
plus the waypoint flag (the label-0 class: G1's target), cross entropy only.
Needs the optional `gnn` extra (planner.learning.extra).
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from ..outfile import OutputError, claimed, written
from .dataset import GraphSample, load_dataset
from .g1 import G1, N_CASES, N_CLASSES, accuracies, g1_loss
from .inference import SageWeights, save_weights, stacked

LOG_COLUMNS = ("step", "loss", "ce", "cs", "accuracy", "perm_accuracy", "held_out_loss", "held_out_accuracy",
               "held_out_perm_accuracy", "seconds")


@dataclass(frozen=True)
class TrainConfig:
    """lam: lambda of Eq. A.6; hidden / layers / dropout: G1's shape (h = 128 in the
    seed); batch: graphs per step; held_out: share of the dataset's graphs (its last
    instances) never trained on; loss: "canonical" (Eq. A.4 on the canonical labels) or
    "permutation" (least cross entropy over the colour relabellings of each graph)."""

    lam: float = 0.5
    steps: int = 1000
    hidden: int = 128
    layers: int = 3
    dropout: float = 0.2
    batch: int = 32
    lr: float = 0.005
    held_out: float = 0.1
    eval_every: int = 50
    loss: str = "canonical"
    seed: int = 0
    threads: int = 1
    model: str = "g1"


@dataclass(frozen=True, eq=False)
class Batch:
    """Graphs stacked into one disjoint graph: x (n, f), edge_index (2, e) with offsets,
    y (n,) G1 labels, graph (n,) which graph each node is of, n_graphs."""

    x: torch.Tensor
    edge_index: torch.Tensor
    y: torch.Tensor
    graph: torch.Tensor
    n_graphs: int


def collate(samples: Sequence[GraphSample], model: str = "g1") -> Batch:
    """One Batch of `samples` (planner.learning.inference.stacked: "g1" the node
    features and colour labels, "g2" the features with the waypoint flag appended and
    the altitude cases)."""
    x, ei, y, node_ptr = stacked(samples, model)
    graph = np.repeat(np.arange(len(samples)), np.diff(node_ptr))
    return Batch(torch.from_numpy(x), torch.from_numpy(ei), torch.from_numpy(y), torch.from_numpy(graph),
                 len(samples))


def split(n: int, held_out: float) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) instance indices: the last ceil(held_out * n) instances are
    held out, whatever the training seed, so every run is judged on the same graphs."""
    k = min(max(int(math.ceil(held_out * n)), 1), n - 1) if n > 1 else 0
    return np.arange(n - k), np.arange(n - k, n)


def evaluate(model: G1, batches: Sequence[Batch], lam: float, permutation: bool) -> tuple[float, float, float]:
    """(loss, accuracy, permutation accuracy) over `batches`, node-weighted, no dropout."""
    model.eval()
    loss = acc = perm = 0.0
    n = 0
    with torch.no_grad():
        for b in batches:
            logits = model(b.x, b.edge_index)
            total, _, _ = g1_loss(logits, b.y, b.edge_index, lam, graph=b.graph, n_graphs=b.n_graphs,
                                  permutation=permutation)
            a, p = accuracies(logits, b.y, b.graph, b.n_graphs)
            m = len(b.y)
            loss, acc, perm, n = loss + float(total) * m, acc + a * m, perm + p * m, n + m
    model.train()
    return loss / n, acc / n, perm / n


def exported(model: G1, name: str) -> SageWeights:
    """The model's weights for planner.learning.inference (numpy, no torch needed there)."""
    def a(t: torch.Tensor) -> np.ndarray:
        return t.detach().cpu().numpy().astype(np.float32)

    layers = tuple((a(c.lin_r.weight), a(c.lin_l.weight), a(c.lin_l.bias)) for c in model.convs)
    return SageWeights(layers, a(model.out.weight), a(model.out.bias), name)


def confusion(model: G1, batches: Sequence[Batch]) -> np.ndarray:
    """(k, k) held-out node counts, row the label, column the prediction (no dropout)."""
    model.eval()
    k = model.out.out_features
    m = np.zeros((k, k), dtype=np.int64)
    with torch.no_grad():
        for b in batches:
            np.add.at(m, (b.y.numpy(), model(b.x, b.edge_index).argmax(1).numpy()), 1)
    model.train()
    return m


def train_g1(data: str | Path, out: str | Path, cfg: TrainConfig,
             echo: Callable[[str], None] | None = None) -> dict:
    """Train G1 (G2 with cfg.model "g2") on the dataset folder `data`. Writes out/g1.pt
    (g2.pt: weights and shape), the same weights as out/g1.npz (g2.npz, for
    planner.learning.inference), out/log.csv (LOG_COLUMNS per step; the held-out
    columns every cfg.eval_every steps and at the last) and out/summary.json; returns
    the summary. OutputError for a dataset too small to hold graphs out."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    samples, spec = load_dataset(data)
    if len(samples) < 2:
        raise OutputError(f"{data}: {len(samples)} graph(s); training holds some out, so it needs at least 2")
    train_idx, held_idx = split(len(samples), cfg.held_out)
    if cfg.model not in ("g1", "g2"):
        raise ValueError(f"model {cfg.model!r}: g1 or g2")
    g2 = cfg.model == "g2"
    lam = 0.0 if g2 else cfg.lam   # the cosine penalty is G1's: neighbours share altitude cases freely
    held = [collate([samples[i] for i in held_idx[k:k + 256]], cfg.model) for k in range(0, len(held_idx), 256)]
    model = G1(in_channels=samples[0].x.shape[1] + g2, hidden=cfg.hidden, layers=cfg.layers, dropout=cfg.dropout,
               n_classes=N_CASES if g2 else N_CLASSES)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    permutation = cfg.loss == "permutation"
    out = Path(out)
    t0 = time.perf_counter()
    order = rng.permutation(train_idx)
    cursor = 0
    rows = []
    with claimed(out, "--out"):
        out.mkdir(parents=True, exist_ok=True)
        model.train()
        for step in range(1, cfg.steps + 1):
            if cursor + cfg.batch > len(order):
                order, cursor = rng.permutation(train_idx), 0
            b = collate([samples[i] for i in order[cursor:cursor + cfg.batch]], cfg.model)
            cursor += cfg.batch
            logits = model(b.x, b.edge_index)
            loss, ce, cs = g1_loss(logits, b.y, b.edge_index, lam, graph=b.graph, n_graphs=b.n_graphs,
                                   permutation=permutation and not g2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            acc, perm_acc = accuracies(logits.detach(), b.y, b.graph, b.n_graphs)
            loss, ce, cs = float(loss.detach()), float(ce.detach()), float(cs.detach())
            row = {"step": step, "loss": loss, "ce": ce, "cs": cs, "accuracy": acc, "perm_accuracy": perm_acc,
                   "held_out_loss": "", "held_out_accuracy": "", "held_out_perm_accuracy": ""}
            if step % cfg.eval_every == 0 or step == cfg.steps:
                hl, ha, hp = evaluate(model, held, lam, permutation and not g2)
                row.update(held_out_loss=hl, held_out_accuracy=ha, held_out_perm_accuracy=hp)
                if echo:
                    echo(f"step {step}/{cfg.steps}: loss {loss:.4f} (ce {ce:.4f}, cs {cs:.4f}), "
                         f"accuracy {acc:.3f}; held-out loss {hl:.4f}, accuracy {ha:.4f} "
                         f"(up to permutation {hp:.4f})")
            row["seconds"] = round(time.perf_counter() - t0, 3)
            rows.append(row)
        with written(out / "log.csv", text=True) as f:
            w = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
            w.writeheader()
            w.writerows(rows)
        with written(out / f"{cfg.model}.pt") as f:
            torch.save({"model": cfg.model, "config": model.config, "state_dict": model.state_dict()}, f)
        with written(out / f"{cfg.model}.npz") as f:   # the same weights for the numpy forward pass
            save_weights(f, exported(model, cfg.model))
        last = rows[-1]
        summary = {"model": cfg.model, "train": asdict(cfg), "dataset": spec.as_dict(), "train_graphs": len(train_idx),
                   "held_out_graphs": len(held_idx), "held_out_first_instance": int(held_idx[0]),
                   "held_out_loss": last["held_out_loss"], "held_out_accuracy": last["held_out_accuracy"],
                   "held_out_perm_accuracy": last["held_out_perm_accuracy"],
                   "seconds": time.perf_counter() - t0,
                   "parameters": int(sum(p.numel() for p in model.parameters()))}
        if g2:   # the waypoint nodes' cases are what G2 is for: case 0 is its input flag
            m = confusion(model, held)
            summary["held_out_confusion"] = m.tolist()
            summary["held_out_waypoint_accuracy"] = float(np.trace(m[1:, 1:]) / max(m[1:].sum(), 1))
        with written(out / "summary.json", text=True) as f:
            json.dump(summary, f, indent=1)
    return summary


def load_g1(path: str | Path) -> G1:
    """The model that train_g1 saved to `path` (g1.pt or g2.pt), in eval mode."""
    saved = torch.load(path, map_location="cpu", weights_only=True)
    model = G1(**saved["config"])
    model.load_state_dict(saved["state_dict"])
    model.eval()
    return model
