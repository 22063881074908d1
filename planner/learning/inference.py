"""G1 / G2 forward pass in numpy: the trained weights exported to one .npz, run without
PyTorch, so that the default install can use a model the `gnn` extra trained.

Each SAGEConv layer is Eq. A.3, x'_i = W1 x_i + W2 mean_{j in N(i)} x_j + b (PyTorch
Geometric's SAGEConv: `lin_r` the root weight W1, `lin_l` the neighbour weight W2 with
the bias), then ReLU; dropout is training only; a linear layer gives the logits.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "gnn-weights/1"


@dataclass(frozen=True, eq=False)
class SageWeights:
    """layers: per SAGEConv (w_root (out, in), w_neigh (out, in), bias (out,)); out_w
    (classes, last), out_b (classes,); model "g1" or "g2"."""

    layers: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    out_w: np.ndarray
    out_b: np.ndarray
    model: str = "g1"


def neighbour_mean(x: np.ndarray, edge_index: np.ndarray) -> np.ndarray:
    """(n, f) mean of x over each node's in-neighbours (edges source -> target, as
    PyTorch Geometric aggregates); 0 for a node without any."""
    src, dst = edge_index
    total = np.zeros_like(x)
    np.add.at(total, dst, x[src])
    count = np.bincount(dst, minlength=len(x)).astype(x.dtype)
    return total / np.maximum(count, 1)[:, None]


def sage_layer(x: np.ndarray, edge_index: np.ndarray, w_root: np.ndarray, w_neigh: np.ndarray,
               bias: np.ndarray) -> np.ndarray:
    """Eq. A.3: x W1^T + mean_j(x_j) W2^T + b."""
    return x @ w_root.T + neighbour_mean(x, edge_index) @ w_neigh.T + bias


def forward(weights: SageWeights, x: np.ndarray, edge_index: np.ndarray) -> np.ndarray:
    """(n, classes) logits of the exported model for one graph (or a disjoint batch)."""
    h = np.asarray(x, np.float32)
    for w_root, w_neigh, bias in weights.layers:
        h = np.maximum(sage_layer(h, edge_index, w_root, w_neigh, bias), 0.0)
    return h @ weights.out_w.T + weights.out_b


def save_weights(path: str | Path, weights: SageWeights) -> None:
    """The weights as one .npz (written whole by the caller's file object or path)."""
    arrays = {"format": np.array(FORMAT), "model": np.array(weights.model), "n_layers": np.array(len(weights.layers)),
              "out_w": weights.out_w, "out_b": weights.out_b}
    for k, (w_root, w_neigh, bias) in enumerate(weights.layers):
        arrays.update({f"w_root_{k}": w_root, f"w_neigh_{k}": w_neigh, f"bias_{k}": bias})
    np.savez_compressed(path, **arrays)


def load_weights(path: str | Path) -> SageWeights:
    with np.load(path, allow_pickle=False) as f:
        if str(f["format"]) != FORMAT:
            raise ValueError(f"{path}: not {FORMAT} weights")
        n = int(f["n_layers"])
        layers = tuple((f[f"w_root_{k}"], f[f"w_neigh_{k}"], f[f"bias_{k}"]) for k in range(n))
        return SageWeights(layers, f["out_w"], f["out_b"], str(f["model"]))


def node_accuracies(logits: np.ndarray, y: np.ndarray, node_ptr: np.ndarray) -> tuple[float, float]:
    """(share of nodes whose argmax is their label, the same with each graph's best
    relabelling of the three colours; for other than three classes both the first)."""
    pred = np.argmax(logits, axis=1)
    acc = float(np.mean(pred == y))
    if logits.shape[1] != 3:
        return acc, acc
    perms = np.array(list(itertools.permutations(range(3))))
    hits = perms[:, y].T == pred[:, None]                    # (n, 6)
    graph = np.repeat(np.arange(len(node_ptr) - 1), np.diff(node_ptr))
    per_graph = np.zeros((len(node_ptr) - 1, len(perms)))
    np.add.at(per_graph, graph, hits)
    return acc, float(per_graph.max(axis=1).sum() / len(y))


def stacked(samples, model: str = "g1") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Graphs (planner.learning.dataset.GraphSample) as one disjoint graph: x, edge_index
    (node indices shifted by each graph's offset), y and node_ptr. "g1": the node
    features and colour labels; "g2": the features with the waypoint flag (label 0)
    appended, and the altitude cases."""
    sizes = np.array([s.n for s in samples])
    node_ptr = np.concatenate([[0], np.cumsum(sizes)])
    x = np.concatenate([s.x for s in samples])
    ei = np.concatenate([s.edge_index + o for s, o in zip(samples, node_ptr[:-1])], axis=1).astype(np.int64)
    y = np.concatenate([s.y_colour for s in samples]).astype(np.int64)
    if model == "g2":
        x = np.column_stack([x, (y == 0).astype(np.float32)])
        y = np.concatenate([s.y_altitude for s in samples]).astype(np.int64)
    return x, ei, y, node_ptr
