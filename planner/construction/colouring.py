"""Three-colouring of the triangulated merged polygon (Sec. 3.1.3).

The polygon is cut along the bridges of cut and merge, so a vertex on a bridge splits
into copies, one per wedge of triangles between cut edges (the seed's duplicated
vertices). When every copy lies on the perimeter of the cut polygon (plain VWSGA),
Kooshesh and Moret's walk (Algorithm 2) colours it from the perimeter order and the
degrees. With interior Steiner vertices (VWSGA+) there is no such walk, and colours are
propagated across shared edges from a first triangle instead; that finds the unique
colouring when one exists and counts the conflicts when none does (an interior vertex
of odd degree).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .triangulation import Triangulation


@dataclass(frozen=True, eq=False)
class Colouring:
    """copies (t, 3): the copy id of each triangle corner; vertex (c,): the physical
    vertex of each copy; colour (c,): 0, 1 or 2 (-1 uncoloured); conflicts: triangles
    propagation could not colour consistently; algorithm: "kooshesh-moret" or
    "propagation"."""

    copies: np.ndarray
    vertex: np.ndarray
    colour: np.ndarray
    conflicts: int
    algorithm: str = "propagation"

    @property
    def proper(self) -> bool:
        return self.conflicts == 0 and is_proper(self.copies, self.colour)


def is_proper(copies: np.ndarray, colour: np.ndarray) -> bool:
    """Every triangle shows three different colours (so no edge joins equal colours)."""
    c = colour[copies]
    return bool(np.all((c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2]) & (c >= 0).all(1)))


def _find(parent: np.ndarray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _edge_pairs(tri: Triangulation) -> dict[tuple[int, int], list[tuple[int, int, int]]]:
    """Undirected edge -> [(triangle, corner of a, corner of b)] over non-cut edges."""
    cut = {tuple(sorted(map(int, b))) for b in tri.bridges}
    pairs: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for t, (a, b, c) in enumerate(tri.triangles.tolist()):
        for (u, ku), (v, kv) in (((a, 0), (b, 1)), ((b, 1), (c, 2)), ((c, 2), (a, 0))):
            key = (u, v) if u < v else (v, u)
            if key not in cut:
                pairs.setdefault(key, []).append((t, ku, kv) if u < v else (t, kv, ku))
    return pairs


def _copies(tri: Triangulation) -> tuple[np.ndarray, np.ndarray, list[list[int]]]:
    """Copy id of every triangle corner, physical vertex of every copy, and the
    triangles adjacent across non-cut edges."""
    nt = len(tri.triangles)
    pairs = _edge_pairs(tri)
    # corners joined across a shared non-cut edge are the same copy of their vertex
    parent = np.arange(3 * nt)
    adjacent: list[list[int]] = [[] for _ in range(nt)]
    for sides in pairs.values():
        if len(sides) != 2:
            continue
        (t1, a1, b1), (t2, a2, b2) = sides
        adjacent[t1].append(t2)
        adjacent[t2].append(t1)
        for x, y in ((3 * t1 + a1, 3 * t2 + a2), (3 * t1 + b1, 3 * t2 + b2)):
            rx, ry = _find(parent, x), _find(parent, y)
            if rx != ry:
                parent[rx] = ry
    roots = np.array([_find(parent, i) for i in range(3 * nt)])
    _, copy_of_corner = np.unique(roots, return_inverse=True)
    copies = copy_of_corner.reshape(nt, 3)
    vertex = np.zeros(copies.max() + 1 if nt else 0, dtype=np.int64)
    vertex[copies.ravel()] = tri.triangles.ravel()
    return copies, vertex, adjacent


def perimeter(copies: np.ndarray) -> np.ndarray | None:
    """Copies in perimeter order of the cut polygon (Fig. 3.3 D-E, red), from the
    triangles' consistently oriented half-edges whose reverse is absent; None when the
    perimeter is not one closed walk through every copy (interior vertices)."""
    half = set(zip(copies.ravel().tolist(), np.roll(copies, -1, axis=1).ravel().tolist()))
    nxt: dict[int, int] = {}
    for u, v in half:
        if (v, u) not in half:
            if u in nxt:
                return None
            nxt[u] = v
    n_copies = int(copies.max()) + 1 if len(copies) else 0
    if len(nxt) != n_copies:
        return None
    walk = [0]
    while len(walk) <= n_copies:
        walk.append(nxt[walk[-1]])
        if walk[-1] == walk[0]:
            break
    return np.array(walk[:-1]) if len(walk) == n_copies + 1 and walk[-1] == walk[0] else None


def kooshesh_moret(order: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """Algorithm 2 (colours 0, 1, 2 here): colour(p_i+1) = colour(p_i-1) when p_i has odd
    degree, else the third colour; `order` the perimeter, `degree` per copy."""
    colour = np.full(len(degree), -1, dtype=np.int64)
    colour[order[0]], colour[order[1]] = 0, 1
    for i in range(1, len(order) - 1):
        prev, cur = colour[order[i - 1]], colour[order[i]]
        colour[order[i + 1]] = prev if degree[order[i]] % 2 else 3 - prev - cur
    return colour


def copy_degrees(copies: np.ndarray) -> np.ndarray:
    """Number of distinct neighbouring copies of each copy."""
    e = np.concatenate([copies[:, [0, 1]], copies[:, [1, 2]], copies[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return np.bincount(e.ravel(), minlength=int(copies.max()) + 1)


def three_colouring(tri: Triangulation) -> Colouring:
    """Algorithm 2 when the cut polygon has every copy on its perimeter, else
    propagation across shared edges."""
    copies, vertex, adjacent = _copies(tri)
    order = perimeter(copies) if len(copies) else None
    if order is not None:
        colour = kooshesh_moret(order, copy_degrees(copies))
        return Colouring(copies, vertex, colour, 0 if is_proper(copies, colour) else 1, "kooshesh-moret")
    return propagate_colours(copies, vertex, adjacent)


def propagate_colours(copies: np.ndarray, vertex: np.ndarray, adjacent: list[list[int]]) -> Colouring:
    """Colour the first triangle 0, 1, 2 and each neighbour's third corner from its two
    shared ones, breadth first; count the triangles that contradict."""
    nt = len(copies)
    colour = np.full(len(vertex), -1, dtype=np.int64)
    conflicts = 0
    seen = np.zeros(nt, bool)
    for start in range(nt):
        if seen[start]:
            continue
        colour[copies[start]] = np.where(colour[copies[start]] < 0, [0, 1, 2], colour[copies[start]])
        seen[start] = True
        queue = deque([start])
        while queue:
            t = queue.popleft()
            for u in adjacent[t]:
                if seen[u]:
                    continue
                seen[u] = True
                cs = copies[u]
                known = colour[cs] >= 0
                if known.sum() == 2:
                    missing = 3 - colour[cs[known]].sum()
                    if missing in colour[cs[known]] or not 0 <= missing <= 2:
                        conflicts += 1
                    else:
                        colour[cs[~known][0]] = missing
                elif known.all() and len(set(colour[cs].tolist())) != 3:
                    conflicts += 1
                queue.append(u)
    return Colouring(copies, vertex, colour, conflicts)
