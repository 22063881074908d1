"""Constrained Delaunay triangulation of the merged polygon and its extension with the
top vertices (Sec. 3.1.2, Fig. 3.3 D-E).

The extension attaches each top vertex t_i as an ear on the bottom edge (b_i, b_i+1)
of its side quadrilateral: the triangle (b_i, b_i+1, t_i) lies on the perimeter of
the merged polygon, so the result is still a triangulated simple polygon (the colouring
stays possible) and every side quad contains a whole triangle of the graph.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import triangle

from ..geometry.proxy import ProxyError, ProxyMap
from .graph import BOTTOM, TOP, ProxyGraph


@dataclass(frozen=True, eq=False)
class Triangulation:
    """xyz (n, 3) vertex positions; kind / poly / corner (n,) as in ProxyGraph (TOP
    vertices added by the extension); triangles (t, 3) vertex indices; ear (t,) True
    for the extension triangles; bridges (b, 2) the cut edges of cut and merge."""

    xyz: np.ndarray
    kind: np.ndarray
    poly: np.ndarray
    corner: np.ndarray
    triangles: np.ndarray
    ear: np.ndarray
    bridges: np.ndarray

    @property
    def n(self) -> int:
        return len(self.xyz)

    def edges(self) -> np.ndarray:
        """(e, 2) unique undirected edges, lower index first."""
        t = self.triangles
        e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
        return np.unique(e, axis=0)

    def longest_edge_xy(self) -> np.ndarray:
        """(n,) the longest xy edge incident to each vertex (d_T of Eq. 3.1)."""
        e = self.edges()
        length = np.linalg.norm(self.xyz[e[:, 0], :2] - self.xyz[e[:, 1], :2], axis=1)
        out = np.zeros(self.n)
        np.maximum.at(out, e[:, 0], length)
        np.maximum.at(out, e[:, 1], length)
        return out


def constrained_delaunay(graph: ProxyGraph, proxy: ProxyMap) -> Triangulation:
    """Fig. 3.3 D: CDT of the merged polygon (rings and bridges as constraints, bottom
    polygons as holes). `triangle` must not add vertices: an added one means crossing
    constraints, which validation should have rejected."""
    data = {"vertices": graph.xy, "segments": np.concatenate([graph.segments, graph.bridges])}
    if len(graph.holes):
        data["holes"] = graph.holes
    out = triangle.triangulate(data, "pQ")
    if len(out["vertices"]) != len(graph.xy):
        raise ProxyError(f"{proxy.name or 'proxy'}: polygon edges or bridges cross each other (triangle "
                         f"added {len(out['vertices']) - len(graph.xy)} vertices); validate the map first")
    z = np.zeros(len(graph.xy))
    for p, poly in enumerate(proxy.polyhedra):
        z[graph.ring(p)] = np.asarray(poly.bottom, float)[:, 2]
    tris = np.asarray(out["triangles"], dtype=np.int64)
    a, b, c = (graph.xy[tris[:, k]] for k in range(3))
    cw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    tris[cw] = tris[cw][:, [0, 2, 1]]  # counter-clockwise, so shared edges run opposite ways
    return Triangulation(np.column_stack([graph.xy, z]), graph.kind, graph.poly, graph.corner, tris,
                         np.zeros(len(tris), bool), graph.bridges)


def extend_with_tops(tri: Triangulation, proxy: ProxyMap) -> Triangulation:
    """Fig. 3.3 E: append every top vertex t_i and the ear (b_i, b_i+1, t_i), oriented
    against its neighbour across the bottom edge, as if folded out of the hole (the
    ear of a vertical wall has no area, so its geometry cannot orient it)."""
    t = tri.triangles
    directed = set(zip(t.ravel().tolist(), np.roll(t, -1, axis=1).ravel().tolist()))
    xyz, kind, poly, corner, ears = [tri.xyz], [tri.kind], [tri.poly], [tri.corner], []
    start = tri.n
    for p, ph in enumerate(proxy.polyhedra):
        ring = np.flatnonzero((tri.poly == p) & (tri.kind == BOTTOM))
        ring = ring[np.argsort(tri.corner[ring])]
        n = len(ring)
        tops = start + np.arange(n)
        nxt = np.roll(ring, -1)
        flip = np.array([(int(u), int(v)) in directed for u, v in zip(ring, nxt)])
        ears.append(np.column_stack([np.where(flip, nxt, ring), np.where(flip, ring, nxt), tops]))
        xyz.append(np.asarray(ph.top, float))
        kind.append(np.full(n, TOP))
        poly.append(np.full(n, p))
        corner.append(np.arange(n))
        start += n
    if not ears:
        return tri
    ears = np.concatenate(ears)
    return replace(tri, xyz=np.concatenate(xyz), kind=np.concatenate(kind), poly=np.concatenate(poly),
                   corner=np.concatenate(corner), triangles=np.concatenate([tri.triangles, ears]),
                   ear=np.concatenate([tri.ear, np.ones(len(ears), bool)]))
