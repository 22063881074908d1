"""A repeatable open-path TSP heuristic: iterated local search with 2-opt and Or-opt.

The route of Sec. 4.1.3 is an open path from a fixed first node. fast-tsp searches for
a wall-clock budget, so the same plan got a different route on every run (and on a
busier machine a worse one). This search counts iterations instead, from a fixed seed:
the same distances give the same path, byte for byte, on any machine.

- Start: nearest neighbour from node 0.
- Local search: first-improvement moves from a queue of nodes whose edges changed
  (don't-look bits), each node trying its `near` candidates:
  2-opt (reverse a stretch so that the node and a candidate become neighbours) and
  Or-opt (move a stretch of 1-3 nodes starting at the node, either way round, next to
  a candidate).
- Perturbation: a local double bridge (three cuts at most WINDOW positions apart,
  the middle stretches swapped); kept when the local search then ends shorter.

On random 100-3,000 points it finds paths within about 1 % of fast-tsp's at its
default budget (bench/route_repeatable.py prints the figures).
"""
from __future__ import annotations

import numba
import numpy as np

OR_OPT_MAX = 3   # longest stretch an Or-opt move carries
WINDOW = 50      # the double bridge's stretches are at most this long: a local kick
_EPS = 1e-9


def open_path(dist: np.ndarray, near: np.ndarray, iterations: int, seed: int = 0) -> np.ndarray:
    """Node order of a short open path over `dist` ((n, n), symmetric) from node 0.

    near: (n, K) candidate neighbours of each node (nearest first, self excluded);
    iterations: double-bridge kicks; seed: the kicks' random stream."""
    dist = np.ascontiguousarray(dist, dtype=np.float64)
    n = len(dist)
    if n <= 3:
        return _best_tiny(dist)
    near = np.ascontiguousarray(near, dtype=np.int64)
    return _ils(dist, near, _nearest_neighbour(dist), int(iterations), int(seed))


def _best_tiny(dist: np.ndarray) -> np.ndarray:
    if len(dist) < 3:
        return np.arange(len(dist))
    a, b = [0, 1, 2], [0, 2, 1]
    return np.array(a if dist[0, 1] + dist[1, 2] <= dist[0, 2] + dist[2, 1] else b)


@numba.njit(cache=True)
def _nearest_neighbour(dist):
    n = len(dist)
    path = np.empty(n, np.int64)
    seen = np.zeros(n, np.bool_)
    path[0], seen[0] = 0, True
    for i in range(1, n):
        last, best, best_d = path[i - 1], -1, np.inf
        for j in range(n):
            if not seen[j] and dist[last, j] < best_d:
                best, best_d = j, dist[last, j]
        path[i], seen[best] = best, True
    return path


@numba.njit(cache=True)
def _length(dist, path):
    total = 0.0
    for i in range(len(path) - 1):
        total += dist[path[i], path[i + 1]]
    return total


@numba.njit(cache=True)
def _edge(dist, path, i):
    """Length of the edge leaving position i (0 past the end of the open path)."""
    return dist[path[i], path[i + 1]] if i + 1 < len(path) else 0.0


@numba.njit(cache=True)
def _reindex(path, pos, lo, hi):
    for i in range(lo, hi + 1):
        pos[path[i]] = i


@numba.njit(cache=True)
def _try_two_opt(dist, path, pos, a, near, queue, queued, qtail):
    """Reverse path[x+1..y] so that a and a candidate end up adjacent; (moved, qtail)."""
    n = len(path)
    i = pos[a]
    for c in near[a]:
        j = pos[c]
        lo, hi = min(i, j), max(i, j)
        # Two ways to make (a, c) an edge: x = lo, y = hi (new edges (p[lo], p[hi]) and
        # (p[lo+1], p[hi+1])) or x = lo - 1, y = hi - 1 (new (p[lo-1], p[hi-1]), (p[lo], p[hi])).
        for shift in range(2):
            x, y = lo - shift, hi - shift
            if x < 0 or y <= x + 1:
                continue
            before = dist[path[x], path[x + 1]] + _edge(dist, path, y)
            after = dist[path[x], path[y]] + (dist[path[x + 1], path[y + 1]] if y + 1 < n else 0.0)
            if before - after > _EPS * max(1.0, before):
                ends = (path[x], path[x + 1], path[y], path[y + 1] if y + 1 < n else path[y])
                path[x + 1:y + 1] = path[x + 1:y + 1][::-1].copy()
                _reindex(path, pos, x + 1, y)
                for e in ends:
                    qtail = _push(queue, queued, qtail, e)
                return True, qtail
    return False, qtail


@numba.njit(cache=True)
def _try_or_opt(dist, path, pos, a, near, queue, queued, qtail):
    """Move the stretch path[i..i+L-1] (i = a's position, L = 1..OR_OPT_MAX) between
    a candidate c of either of its ends and c's neighbour, either way round; (moved, qtail)."""
    n = len(path)
    i = pos[a]
    if i == 0:
        return False, qtail
    for length in range(1, OR_OPT_MAX + 1):
        e = i + length - 1
        if e >= n:
            break
        p, s0, s1 = path[i - 1], path[i], path[e]
        nx = path[e + 1] if e + 1 < n else -1
        removed = dist[p, s0] + (dist[s1, nx] if nx >= 0 else 0.0)
        closed = dist[p, nx] if nx >= 0 else 0.0
        for end in range(2):
            for c in near[s0 if end == 0 else s1]:
                jc = pos[c]
                if i <= jc <= e:
                    continue
                # c's neighbours once the stretch is out of the path (-1: none).
                cs = nx if c == p else (path[jc + 1] if jc + 1 < n else -1)
                cp = p if c == nx else (path[jc - 1] if jc > 0 else -1)
                for side in range(2):
                    u, v = (c, cs) if side == 0 else (cp, c)
                    if u < 0:
                        continue
                    old = dist[u, v] if v >= 0 else 0.0
                    for reverse in range(2):
                        if u == p and not reverse:
                            continue  # the stretch's own place, same way round
                        first, last = (s1, s0) if reverse else (s0, s1)
                        added = dist[u, first] + (dist[last, v] if v >= 0 else 0.0) - old
                        if removed - closed - added > _EPS * max(1.0, removed):
                            _move(path, pos, i, e, u, reverse == 1)
                            for q in (p, nx, u, v, s0, s1):
                                if q >= 0:
                                    qtail = _push(queue, queued, qtail, q)
                            return True, qtail
    return False, qtail


@numba.njit(cache=True)
def _move(path, pos, i, e, u, reverse):
    """Take path[i..e] out and put it right after node u (reversed if asked)."""
    stretch = path[i:e + 1].copy()
    if reverse:
        stretch = stretch[::-1].copy()
    rest = np.concatenate((path[:i], path[e + 1:]))
    k = 0
    while rest[k] != u:
        k += 1
    path[:] = np.concatenate((rest[:k + 1], stretch, rest[k + 1:]))
    _reindex(path, pos, 0, len(path) - 1)


@numba.njit(cache=True)
def _push(queue, queued, qtail, node):
    if not queued[node]:
        queued[node] = True
        queue[qtail % len(queue)] = node
        qtail += 1
    return qtail


@numba.njit(cache=True)
def _local_search(dist, path, pos, near, queue, queued, qhead, qtail):
    while qhead < qtail:
        a = queue[qhead % len(queue)]
        qhead += 1
        queued[a] = False
        moved, qtail = _try_two_opt(dist, path, pos, a, near, queue, queued, qtail)
        if not moved:
            moved, qtail = _try_or_opt(dist, path, pos, a, near, queue, queued, qtail)
        if moved:
            qtail = _push(queue, queued, qtail, a)


@numba.njit(cache=True)
def _ils(dist, near, path, iterations, seed):
    n = len(path)
    np.random.seed(seed)
    pos = np.empty(n, np.int64)
    _reindex(path, pos, 0, n - 1)
    queue = np.empty(n, np.int64)
    queued = np.zeros(n, np.bool_)
    qtail = 0
    for a in path:
        qtail = _push(queue, queued, qtail, a)
    _local_search(dist, path, pos, near, queue, queued, 0, qtail)
    best, best_len = path.copy(), _length(dist, path)
    if n < 8:
        return best
    cur, cur_pos = path.copy(), pos.copy()
    for _ in range(iterations):
        cur[:] = best
        _reindex(cur, cur_pos, 0, n - 1)
        # A local double bridge: A B C D -> A C B D, cuts 1 <= c1 < c2 < c3 <= n.
        c1 = 1 + np.random.randint(0, n - 3)
        c2 = min(c1 + 1 + np.random.randint(0, WINDOW), n - 1)
        c3 = min(c2 + 1 + np.random.randint(0, WINDOW), n)
        if c2 >= c3:
            continue
        seg = np.concatenate((cur[c2:c3], cur[c1:c2]))
        cur[c1:c3] = seg
        _reindex(cur, cur_pos, c1, c3 - 1)
        qtail = 0
        for q in (c1 - 1, c1, c2 - 1, c2, c3 - 1, min(c3, n - 1)):
            qtail = _push(queue, queued, qtail, cur[q])
        _local_search(dist, cur, cur_pos, near, queue, queued, 0, qtail)
        length = _length(dist, cur)
        if length <= best_len + _EPS * max(1.0, best_len):
            best[:], best_len = cur, length
    return best
