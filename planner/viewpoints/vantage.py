"""Vantage vertices: the minimum colour class with duplicates merged (Sec. 3.1.3), and
hitting sets of the triangles where the colouring cannot be trusted.

The invariant every plan must satisfy is that each triangle of the extended
triangulation has a vantage vertex (Sec. 3.1.5). A proper three-colouring gives it for
free; when Steiner vertices break the colouring, the vantage vertices are a hitting
set of the triangles instead: greedy always, and an exact MILP (HiGHS,
planner/viewpoints/set_cover.py) for small cases.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import highspy
import numpy as np
import scipy.sparse as sp

from ..construction.colouring import Colouring
from .set_cover import highs_cover

MILP_MAX_TRIANGLES = 250  # "small": HiGHS proves these optimal in milliseconds
# A node budget, not a clock, bounds the search: the same map gives the same plan on a
# loaded machine (a wall-clock limit that ran out there gave a different vantage set).
MILP_MAX_NODES = 20_000
MILP_TIME_LIMIT_S = 30.0   # a backstop only


@dataclass(frozen=True, eq=False)
class VantageSelection:
    """vertices: chosen physical vertex ids (sorted); method: "three-colouring",
    "hitting-set-greedy" or "hitting-set-milp"; counts: viewpoints each tried method gave;
    colour_class_misses: triangles without a vertex in the minimum colour class (why the
    seed's recipe was not used when > 0)."""

    vertices: np.ndarray
    method: str
    counts: dict = field(default_factory=dict)
    colour_class_misses: int = 0


def missed_triangles(triangles: np.ndarray, vertices: np.ndarray) -> int:
    """How many triangles have no chosen vertex."""
    chosen = np.zeros(int(max(triangles.max(initial=-1), vertices.max(initial=-1))) + 1, bool)
    chosen[vertices] = True
    return int((~chosen[triangles].any(axis=1)).sum())


def has_vantage_vertex(triangles: np.ndarray, vertices: np.ndarray) -> bool:
    """The Sec. 3.1.5 invariant: every triangle has at least one chosen vertex."""
    return missed_triangles(triangles, vertices) == 0


def minimum_colour_class(col: Colouring) -> np.ndarray:
    """Physical vertices of the smallest colour class; copies of one vertex that share
    the colour are one viewpoint (the duplicate merge)."""
    per_colour = [np.unique(col.vertex[col.colour == c]) for c in range(3)]
    return min(per_colour, key=len)


def hitting_set_greedy(triangles: np.ndarray) -> np.ndarray:
    """Repeatedly choose the vertex in most triangles not yet hit (ln-approximation),
    then drop, latest first, every chosen vertex whose triangles are all hit twice."""
    n = int(triangles.max()) + 1
    # vertex -> its triangles, as CSR
    order = np.argsort(triangles.ravel(), kind="stable")
    start = np.searchsorted(triangles.ravel()[order], np.arange(n + 1))
    incident = [order[start[v]:start[v + 1]] // 3 for v in range(n)]
    alive = np.ones(len(triangles), bool)
    count = np.bincount(triangles.ravel(), minlength=n)  # alive triangles at each vertex
    chosen = []
    while count.max() > 0:
        v = int(np.argmax(count))
        chosen.append(v)
        newly = incident[v][alive[incident[v]]]
        alive[newly] = False
        np.subtract.at(count, triangles[newly].ravel(), 1)
    picked = np.zeros(n, bool)
    picked[chosen] = True
    hits = picked[triangles].sum(axis=1)
    for v in reversed(chosen):
        mine = incident[v]
        if np.all(hits[mine] >= 2):
            picked[v] = False
            hits[mine] -= 1
    return np.flatnonzero(picked)


def hitting_set_milp(triangles: np.ndarray) -> np.ndarray | None:
    """Minimum hitting set as a 0-1 program (every triangle a chosen vertex); None when
    HiGHS does not prove one optimal within its node budget."""
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    verts, local = np.unique(triangles, return_inverse=True)
    rows = np.repeat(np.arange(len(triangles)), 3)
    cover = sp.csc_matrix((np.ones(len(rows)), (rows, local.ravel())), shape=(len(triangles), len(verts)))
    cover.data[:] = 1.0   # a vertex listed twice in a triangle still counts once
    h, x = highs_cover(cover, np.ones(len(verts)), integer=True, time_limit=MILP_TIME_LIMIT_S,
                       max_nodes=MILP_MAX_NODES)
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.sort(verts[x > 0.5]).astype(np.int64)


VANTAGE_RULES = ("colouring", "fewest")


def select_vantage(triangles: np.ndarray, col: Colouring, *, rule: str = "colouring",
                   milp_max_triangles: int = MILP_MAX_TRIANGLES) -> VantageSelection:
    """rule "colouring" (the seed's recipe): the minimum colour class when it gives
    every triangle a vantage vertex (always, for a proper colouring), otherwise the best
    hitting set (MILP if small, else greedy). rule "fewest": whichever of these valid
    sets has the fewest viewpoints (a hitting set often beats the colour class)."""
    if rule not in VANTAGE_RULES:
        raise ValueError(f"vantage rule {rule!r} is not one of {', '.join(VANTAGE_RULES)}")
    greedy = hitting_set_greedy(triangles)
    cls = minimum_colour_class(col)
    misses = missed_triangles(triangles, cls)
    counts: dict[str, int | None] = {"three-colouring": len(cls), "hitting-set-greedy": len(greedy)}
    colour_class = VantageSelection(cls, "three-colouring", counts) if misses == 0 else None
    if colour_class is not None and rule == "colouring":
        return colour_class
    best = VantageSelection(greedy, "hitting-set-greedy", counts, misses)
    if len(triangles) <= milp_max_triangles:
        exact = hitting_set_milp(triangles)
        counts["hitting-set-milp"] = None if exact is None else len(exact)
        if exact is not None and len(exact) <= len(greedy) and has_vantage_vertex(triangles, exact):
            best = VantageSelection(exact, "hitting-set-milp", counts, misses)
    if colour_class is not None and len(colour_class.vertices) <= len(best.vertices):
        return colour_class
    return best
