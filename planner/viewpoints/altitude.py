"""Vantage-point altitudes (Eq. 3.1) and the check that each altitude covers what its
vertex is responsible for. All distances are between xy projections (Sec. 3.1.4)."""
from __future__ import annotations

import numpy as np

from ..constraints import Constraints
from ..construction.graph import BOTTOM, TOP
from ..construction.triangulation import Triangulation
from ..geometry.proxy import ProxyMap


def _quad_and_top(proxy: ProxyMap, p: int, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Q_i (vertices of the two side quads at corner i) and F_i (top face) of polyhedron p."""
    ph = proxy.polyhedra[p]
    n = ph.n
    idx = [(i - 1) % n, i, (i + 1) % n]
    q = np.concatenate([np.asarray(ph.bottom, float)[idx], np.asarray(ph.top, float)[idx]])
    return q, np.asarray(ph.top, float)


def top_face_vertices(tri: Triangulation, vertices: np.ndarray) -> np.ndarray:
    """P* of Eq. 3.1: of the chosen `vertices`, the highest polyhedron vertex of each
    polyhedron (the seed's heuristic, Sec. 3.1.4), which takes that top face; sorted."""
    vertices = np.asarray(vertices, dtype=np.int64)
    mine = vertices[np.isin(tri.kind[vertices], (BOTTOM, TOP))]
    star = [int(on[np.argmax(tri.xyz[on, 2])]) for p in np.unique(tri.poly[mine])
            for on in [mine[tri.poly[mine] == p]]]
    return np.array(sorted(star), dtype=np.int64)


def altitudes(
    proxy: ProxyMap,
    tri: Triangulation,
    vertices: np.ndarray,
    constraints: Constraints,
    *,
    top_faces: bool = False,
) -> np.ndarray:
    """(k,) Eq. 3.1 altitude of each chosen vertex: boundary and flat Steiner vertices
    see their triangles from eps + d_T / tan(a/2); polyhedron vertices add z_sm and the
    highest quad vertex; with `top_faces`, the highest chosen vertex of each polyhedron
    (P*) also takes its top face. d_T is the longest triangulation edge at the vertex:
    the cone over a vertex that reaches both other corners of a triangle covers it."""
    tan = constraints.tan_half
    d_t = tri.longest_edge_xy()
    vertices = np.asarray(vertices, dtype=np.int64)
    star = set(top_face_vertices(tri, vertices).tolist()) if top_faces else set()
    z = np.empty(len(vertices))
    for k, v in enumerate(vertices.tolist()):
        if tri.kind[v] not in (BOTTOM, TOP):
            z[k] = proxy.epsilon + d_t[v] / tan
            continue
        q, f = _quad_and_top(proxy, int(tri.poly[v]), int(tri.corner[v]))
        xy = tri.xyz[v, :2]
        d_q = np.linalg.norm(q[:, :2] - xy, axis=1).max()
        if v in star:
            d_f = np.linalg.norm(f[:, :2] - xy, axis=1).max()
            z[k] = constraints.z_sm + max(q[:, 2].max(), f[:, 2].max()) + max(d_t[v], d_q, d_f) / tan
        else:
            z[k] = constraints.z_sm + q[:, 2].max() + max(d_t[v], d_q) / tan
    return np.maximum(z, constraints.z_min)


def side_quads(proxy: ProxyMap, tri: Triangulation) -> np.ndarray:
    """(q, 4) vertex indices into tri of every side quad (b_i, b_i+1, t_i+1, t_i)."""
    # One sort by (polyhedron, kind, corner) instead of a scan of every vertex per polyhedron.
    mine = np.flatnonzero((tri.kind == BOTTOM) | (tri.kind == TOP))
    mine = mine[np.lexsort((tri.corner[mine], tri.kind[mine], tri.poly[mine]))]
    key = tri.poly[mine] * 4 + tri.kind[mine]
    quads = []
    for p in range(len(proxy.polyhedra)):
        lo, mid, hi = np.searchsorted(key, [4 * p + BOTTOM, 4 * p + TOP, 4 * p + TOP + 1])
        b, t = mine[lo:mid], mine[mid:hi]
        quads.append(np.column_stack([b, np.roll(b, -1), np.roll(t, -1), t]))
    return np.concatenate(quads) if quads else np.zeros((0, 4), dtype=np.int64)


def _unseen(tri: Triangulation, duties: np.ndarray, zv: np.ndarray, tan_half: float, tol: float) -> int:
    """Duties (d, k) with no corner whose cone at zv (-inf: not chosen) holds all k corners."""
    pts = tri.xyz[duties]  # (d, k, 3)
    reach = np.linalg.norm(pts[:, :, None, :2] - pts[:, None, :, :2], axis=3)  # viewer corner x seen corner
    ok = reach <= (zv[duties][:, :, None] - pts[:, None, :, 2]) * tan_half + tol
    return int((~ok.all(axis=2).any(axis=1)).sum())


def uncovered_duties(proxy: ProxyMap, tri: Triangulation, vertices: np.ndarray, z: np.ndarray,
                     tan_half: float, *, tol: float = 1e-6) -> int:
    """How many triangles and side quads have no chosen vertex among their corners whose
    FOV cone (at its altitude) holds all their corners; 0 for a covering plan."""
    zv = np.full(tri.n, -np.inf)
    zv[vertices] = z
    return (_unseen(tri, tri.triangles, zv, tan_half, tol)
            + _unseen(tri, side_quads(proxy, tri), zv, tan_half, tol))
