"""G1 of the seed's Appendix A (Fig. A.3): GraphSAGE node classification into the three
colour classes, and its loss (Eqs. A.4-A.6); the same layer stack with four outputs is
G2 (Fig. A.6), the altitude case of each node. Needs the optional `gnn` extra (PyTorch
and PyTorch Geometric): import planner.learning.extra.require_extra first.
"""
from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from torch import nn
from torch_geometric.nn import SAGEConv

N_CLASSES = 3
N_CASES = 4   # G2's altitude cases (planner.learning.dataset.CASE_NAMES)
PERMUTATIONS = torch.tensor(list(itertools.permutations(range(N_CLASSES))))   # (6, 3)


def widths(in_channels: int, hidden: int, layers: int) -> list[int]:
    """Channel widths through the SAGEConv layers: in, h, h/2, h/4, ... (Fig. A.3: the
    output dimension halves with each layer)."""
    return [in_channels] + [max(hidden >> i, 1) for i in range(layers)]


class G1(nn.Module):
    """SAGEConv layers (Eq. A.3: x'_i = W1 x_i + W2 mean_{j in N(i)} x_j, PyG's mean
    aggregation with root weight), each followed by ReLU and dropout, then a linear
    layer to the three class logits (softmax: class probabilities; argmax: the class).
    With n_classes 4 and the waypoint flag as a fifth input feature it is G2."""

    def __init__(self, in_channels: int = 4, hidden: int = 128, layers: int = 3, dropout: float = 0.2,
                 n_classes: int = N_CLASSES):
        super().__init__()
        w = widths(in_channels, hidden, layers)
        self.convs = nn.ModuleList(SAGEConv(a, b, aggr="mean") for a, b in zip(w[:-1], w[1:]))
        self.out = nn.Linear(w[-1], n_classes)
        self.dropout = dropout
        self.config = {"in_channels": in_channels, "hidden": hidden, "layers": layers, "dropout": dropout,
                       "n_classes": n_classes}

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        for conv in self.convs:
            x = F.dropout(F.relu(conv(x, edge_index)), p=self.dropout, training=self.training)
        return self.out(x)


def neighbour_cosine(prob: torch.Tensor, edge_index: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """(n,) Eq. A.5 per node: the mean, over its neighbours j, of the cosine similarity
    between its softmax prediction and j's, x_n . x_j / max(||x_n|| ||x_j||, eps) (the
    seed's "max" is that guard against a zero norm); 0 for a node without neighbours."""
    src, dst = edge_index
    cos = (prob[src] * prob[dst]).sum(1) / torch.clamp(prob[src].norm(dim=1) * prob[dst].norm(dim=1), min=eps)
    n = prob.shape[0]
    total = torch.zeros(n, dtype=prob.dtype).index_add_(0, dst, cos)
    count = torch.zeros(n, dtype=prob.dtype).index_add_(0, dst, torch.ones_like(cos))
    return total / count.clamp(min=1)


def cross_entropy(logits: torch.Tensor, y: torch.Tensor, graph: torch.Tensor | None = None,
                  n_graphs: int = 0, permutation: bool = False) -> torch.Tensor:
    """Eq. A.4 with mean reduction over the nodes. With `permutation`, each graph's
    labels are first relabelled by whichever of the six colour permutations gives that
    graph the least cross entropy (a permutation-invariant loss)."""
    if not permutation:
        return F.cross_entropy(logits, y)
    logp = F.log_softmax(logits, dim=1)
    per = -logp.gather(1, PERMUTATIONS[:, y].T)   # (n, 6): node loss under each relabelling
    sums = torch.zeros(n_graphs, PERMUTATIONS.shape[0], dtype=per.dtype).index_add_(0, graph, per)
    return sums.min(dim=1).values.sum() / len(y)


def g1_loss(logits: torch.Tensor, y: torch.Tensor, edge_index: torch.Tensor, lam: float, *,
            graph: torch.Tensor | None = None, n_graphs: int = 0,
            permutation: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eq. A.6: l = l_CE(x, y) + lambda * mean_n l_CS(softmax(x))_n; (l, l_CE, mean l_CS)."""
    ce = cross_entropy(logits, y, graph, n_graphs, permutation)
    cs = neighbour_cosine(F.softmax(logits, dim=1), edge_index).mean()
    return ce + lam * cs, ce, cs


def accuracies(logits: torch.Tensor, y: torch.Tensor, graph: torch.Tensor, n_graphs: int) -> tuple[float, float]:
    """(accuracy on the canonical labels, accuracy up to a colour permutation per graph),
    both the share of nodes (G2's four cases have no permutation: both are its accuracy)."""
    pred = logits.argmax(1)
    if logits.shape[1] != N_CLASSES:
        acc = float((pred == y).sum()) / len(y)
        return acc, acc
    hits = (PERMUTATIONS[:, y].T == pred[:, None]).to(torch.float64)   # (n, 6)
    per_graph = torch.zeros(n_graphs, PERMUTATIONS.shape[0], dtype=torch.float64).index_add_(0, graph, hits)
    n = len(y)
    return float((pred == y).sum()) / n, float(per_graph.max(dim=1).values.sum()) / n
