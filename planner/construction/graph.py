"""Bottom-polygon and boundary graph, and hole removal by cut and merge (Sec. 3.1.2,
Algorithm 1, Fig. 3.3 B-C).

The graph is a polygon with holes: the boundary ring and one ring per bottom polygon.
Cut and merge links every hole to the rest with a bridge between the closest vertex
pair (KD-tree queries, Sec. 3.2.1). The seed duplicates each bridge with a small
spatial offset; here the bridges are kept as *cut edges* instead: the triangulation
contains them as constraints and the colouring treats them as two-sided perimeter
edges, which is the same simple polygon without the offset's sliver triangles.
Bridges are added Prim-style (the closest hole to the part already linked to the
boundary first), so they form a tree and every hole ends up merged.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import shapely.prepared
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Polygon

from ..geometry.proxy import ProxyError, ProxyMap

BOUNDARY, BOTTOM, TOP, STEINER = 0, 1, 2, 3  # vertex kinds
KIND_NAMES = ("boundary", "bottom", "top", "steiner")
_RECENT_MAX = 128  # linked vertices searched by brute force before the KD-tree is rebuilt


@dataclass(frozen=True, eq=False)
class ProxyGraph:
    """Flat graph of a proxy (Fig. 3.3 B-C). xy (n, 2); kind (n,) one of BOUNDARY,
    BOTTOM, STEINER; poly (n,) polyhedron index or -1; corner (n,) index in that
    polyhedron's ring or -1; segments (s, 2) ring edges; bridges (b, 2) cut edges;
    holes (h, 2) a point inside each bottom polygon."""

    xy: np.ndarray
    kind: np.ndarray
    poly: np.ndarray
    corner: np.ndarray
    segments: np.ndarray
    bridges: np.ndarray
    holes: np.ndarray

    def ring(self, p: int) -> np.ndarray:
        """Vertex indices of polyhedron p's bottom ring, in corner order."""
        idx = np.flatnonzero(self.poly == p)
        return idx[np.argsort(self.corner[idx])]


def _rings(proxy: ProxyMap) -> list[np.ndarray]:
    return [np.asarray(proxy.boundary, float)[:, :2]] + [np.asarray(p.bottom, float)[:, :2] for p in proxy.polyhedra]


def _ring_edges(start: int, n: int) -> np.ndarray:
    i = np.arange(n)
    return np.column_stack([start + i, start + (i + 1) % n])


class _Bridges:
    """The accepted bridges with their bounding boxes, so that a candidate is tested
    (with shapely's own predicate) only against the bridges whose boxes it overlaps."""

    def __init__(self):
        self.lines: list[LineString] = []
        self.boxes = np.zeros((0, 4))

    def add(self, line: LineString) -> None:
        self.lines.append(line)
        self.boxes = np.vstack([self.boxes, line.bounds])

    def crossed_by(self, seg: LineString) -> bool:
        x0, y0, x1, y1 = seg.bounds
        b = self.boxes
        near = np.flatnonzero((b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= y1) & (b[:, 3] >= y0))
        return any(seg.intersects(self.lines[i]) for i in near)


def _shrunk(a: np.ndarray, b: np.ndarray) -> LineString:
    shrink = 1e-7 * (b - a)
    return LineString([a + shrink, b - shrink])


def _bridge_is_clear(seg: LineString, obstacles, bridges: _Bridges, inside) -> bool:
    """A bridge (`seg`, shrunk by _shrunk) may touch rings and other bridges only at its
    own end points."""
    return inside.contains(seg) and not obstacles.intersects(seg) and not bridges.crossed_by(seg)


class _Pool:
    """The vertices of the rings linked so far, for k-nearest queries: a KD-tree over
    most of them plus a short list of the latest, merged, so the tree is rebuilt only
    when that list grows long (not once per linked hole)."""

    def __init__(self, xy: np.ndarray, first: np.ndarray):
        self.xy = xy
        self.tree_idx, self.recent = first, np.zeros(0, np.int64)
        self.tree = cKDTree(xy[first])

    def __len__(self) -> int:
        return len(self.tree_idx) + len(self.recent)

    def add(self, idx: np.ndarray) -> None:
        self.recent = np.concatenate([self.recent, idx])
        if len(self.recent) > _RECENT_MAX:
            self.tree_idx, self.recent = np.concatenate([self.tree_idx, self.recent]), np.zeros(0, np.int64)
            self.tree = cKDTree(self.xy[self.tree_idx])

    def query(self, pts: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(m, k) distances (ascending per row) and global indices of the k nearest."""
        kt = min(k, len(self.tree_idx))
        dist, j = self.tree.query(pts, k=kt)
        dist, idx = dist.reshape(len(pts), kt), self.tree_idx[j.reshape(len(pts), kt)]
        if len(self.recent):
            d_new = np.linalg.norm(pts[:, None, :] - self.xy[self.recent][None, :, :], axis=2)
            dist = np.concatenate([dist, d_new], axis=1)
            idx = np.concatenate([idx, np.broadcast_to(self.recent, d_new.shape)], axis=1)
            keep = np.argsort(dist, axis=1, kind="stable")[:, :k]
            dist, idx = np.take_along_axis(dist, keep, 1), np.take_along_axis(idx, keep, 1)
        return dist, idx


def cut_and_merge(rings: list[np.ndarray], *, names: list[str] | None = None, candidates: int = 8) -> np.ndarray:
    """Algorithm 1: (h, 2) bridges between global vertex indices (rings numbered in
    order, ring 0 the boundary) that link every hole to the boundary as a tree; each
    bridge is the closest clear vertex pair between an unlinked hole and the linked set,
    among each hole vertex's `candidates` nearest linked vertices (ties: the lower hole).
    Raises ProxyError naming the holes (`names`, one per hole) that cannot be linked
    without crossing geometry.

    Each hole keeps its best clear pair from one round to the next: it is searched again
    only when a newly linked ring enters some vertex's candidate set or the new bridge
    crosses that pair, and holes are searched in the order of a lower bound on their
    distance (Prim's rule with lazy keys), so a round costs the holes near the new
    bridge, not every hole."""
    starts = np.cumsum([0] + [len(r) for r in rings])
    xy = np.concatenate(rings)
    n_holes = len(rings) - 1
    inside = shapely.prepared.prep(Polygon(rings[0]))
    holes = [Polygon(r) for r in rings[1:]]
    obstacles = shapely.prepared.prep(shapely.union_all(holes)) if holes else None
    pool = _Pool(xy, np.arange(starts[0], starts[1]))
    lines = _Bridges()
    # Per ring h (index 0 unused): key[h] the best clear distance if exact[h], else a lower
    # bound on it; pair[h] / seg[h] that pair; kth[v] the candidate radius of hole vertex v.
    key = np.full(n_holes + 1, np.inf)
    ring_of = np.repeat(np.arange(len(rings)), np.diff(starts))
    if n_holes:  # the first bound: each hole's distance to the boundary's vertices
        np.minimum.at(key, ring_of[starts[1]:], pool.query(xy[starts[1]:], 1)[0][:, 0])
    exact = np.zeros(n_holes + 1, bool)
    pair: list[tuple[int, int] | None] = [None] * (n_holes + 1)
    seg = np.full(n_holes + 1, None, dtype=object)
    seg_box = np.full((n_holes + 1, 4), np.nan)
    kth = np.full(len(xy), np.inf)
    searched_k = np.zeros(n_holes + 1, np.int64)
    reach = np.zeros(n_holes + 1)   # the largest kth radius of each hole's vertices
    centre = np.array([r.mean(0) for r in rings])
    spread = np.array([np.linalg.norm(r - r.mean(0), axis=1).max() for r in rings])
    unlinked = np.ones(n_holes + 1, bool)
    unlinked[0] = False

    def search(h: int) -> None:
        mine = np.arange(starts[h], starts[h + 1])
        k = min(candidates, len(pool))
        dist, idx = pool.query(xy[mine], k)
        kth[mine], searched_k[h], reach[h] = dist[:, -1], k, dist[:, -1].max()
        exact[h], key[h], pair[h], seg[h], seg_box[h] = True, np.inf, None, None, np.nan
        for flat in np.argsort(dist, axis=None):
            r, c = np.unravel_index(flat, dist.shape)
            a, b = mine[r], idx[r, c]
            s = _shrunk(xy[a], xy[b])
            if _bridge_is_clear(s, obstacles, lines, inside):
                key[h], pair[h], seg[h], seg_box[h] = dist[r, c], (int(a), int(b)), s, s.bounds
                return

    bridges: list[tuple[int, int]] = []
    for _ in range(n_holes):
        while True:
            live = np.flatnonzero(unlinked)
            h = int(live[np.argmin(key[live])])   # argmin takes the first, i.e. the lower hole, on ties
            if exact[h]:
                break
            search(h)
        if not np.isfinite(key[h]):
            stuck = ", ".join(names[i - 1] if names else f"polygon {i - 1}" for i in live)
            raise ProxyError(f"cut and merge: cannot link {stuck} to the boundary without crossing other "
                             "polygons (overlapping or touching polyhedra?)")
        a, b = pair[h]
        bridges.append((a, b))
        line = LineString([xy[a], xy[b]])
        lines.add(line)
        unlinked[h] = False
        new = np.arange(starts[h], starts[h + 1])
        pool.add(new)
        # The new ring can only lower a hole's distance to what it is from that ring, and
        # changes a hole's candidates only if it comes within some vertex's kth radius.
        # Ring centres and radii bound that distance from below, cheaply for every hole.
        gap = np.maximum(np.linalg.norm(centre - centre[h], axis=1) - spread - spread[h] - 1e-6, 0.0)  # 1e-6: rounding
        entered = unlinked & (searched_k < min(candidates, len(pool)))
        check = np.flatnonzero(unlinked & exact & ~entered & (gap <= reach))
        if len(check):
            verts = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in check])
            d = np.linalg.norm(xy[verts][:, None, :] - xy[new][None, :, :], axis=2).min(axis=1)
            entered[ring_of[verts[d <= kth[verts]]]] = True
        exact[entered] = False
        loose = unlinked & ~exact
        key[loose] = np.minimum(key[loose], gap[loose])
        # A crossed pair: every closer candidate was already blocked, so its key stays a bound.
        x0, y0, x1, y1 = line.bounds
        near = np.flatnonzero(unlinked & exact & (seg_box[:, 0] <= x1) & (seg_box[:, 2] >= x0)
                              & (seg_box[:, 1] <= y1) & (seg_box[:, 3] >= y0))
        exact[near[shapely.intersects(line, seg[near])]] = False
    return np.array(bridges, dtype=np.int64).reshape(-1, 2)


def proxy_graph(proxy: ProxyMap) -> ProxyGraph:
    """Fig. 3.3 B-C: boundary and bottom-polygon rings, merged by cut and merge."""
    rings = _rings(proxy)
    starts = np.cumsum([0] + [len(r) for r in rings])
    kind = np.concatenate([np.full(len(r), BOUNDARY if i == 0 else BOTTOM) for i, r in enumerate(rings)])
    poly = np.concatenate([np.full(len(r), i - 1) for i, r in enumerate(rings)])
    corner = np.concatenate([np.arange(len(r)) if i else np.full(len(r), -1) for i, r in enumerate(rings)])
    segments = np.concatenate([_ring_edges(starts[i], len(r)) for i, r in enumerate(rings)])
    holes = np.array([Polygon(r).representative_point().coords[0] for r in rings[1:]]).reshape(-1, 2)
    names = [p.name or f"polyhedron {i}" for i, p in enumerate(proxy.polyhedra)]
    return ProxyGraph(np.concatenate(rings), kind, poly, corner, segments, cut_and_merge(rings, names=names), holes)
