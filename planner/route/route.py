"""Waypoint sequencing (Sec. 4.1.3): an open route from a launch point through every
viewpoint, minimising 3D Euclidean length, and the yaw of travel along it.

Three solvers:
- "ils" (default): planner.route.tour_ils, an iterated 2-opt / Or-opt local search that counts
  iterations from a fixed seed, so the same plan always gets the same route.
- "fast-tsp": fast_tsp.find_tour, an Or-opt / Lin-Kernighan style local search on an
  integer distance matrix (exact for up to 20 nodes), followed by a 2-opt pass on the
  exact float distances to undo rounding ties. It searches for a wall-clock budget, so
  its route can differ from run to run (and machine to machine): not repeatable.
- "2-opt": python-tsp's solve_tsp_local_search with the two_opt perturbation scheme,
  the seed's baseline, started from the given point order for reproducibility.

A route of more than DENSE_MAX_POINTS points (a forest's VWSGA+ plan: tens of thousands)
is solved by blocks instead of on one dense matrix (8 bytes x k^2: gigabytes): the
area is cut into square cells of about BLOCK_POINTS points, visited in serpentine
order; each block's open path (by the same solver) starts from where the last one ended; then
a 2-opt over the whole route on k-nearest-neighbour candidate moves (costs from the
coordinates, never a matrix) mends the seams.

fast-tsp and 2-opt solve a closed tour on an augmented problem whose optimum is the open
path: fast-tsp with a dummy node joined to the start at cost 0 and to every other node at a
cost M larger than any distance (so the dummy sits next to the start, and the tour's
other end is wherever the path ends); python-tsp, which accepts asymmetric costs,
with the cost of returning to the start set to 0.
"""
from __future__ import annotations


import fast_tsp
import numba
import numpy as np
from python_tsp.heuristics import solve_tsp_local_search
from scipy.spatial import cKDTree

from . import tour_ils

SOLVERS = ("ils", "fast-tsp", "2-opt")
DEFAULT_SOLVER = "ils"
ILS_KICKS_PER_POINT = 20   # 1,000 random points: within about 1 % of fast-tsp at 1 ms a point
ILS_MAX_KICKS = 60_000
_UINT16_MAX = 65535
_MM_PER_M = 1000
_TWO_OPT_LIMIT_S = 60.0
DENSE_MAX_POINTS = 6_000   # above this a full distance matrix (8 bytes x k^2) would not fit: blocks instead
BLOCK_POINTS = 1_000       # points per block of a large route
NEIGHBOURS = 10            # candidate neighbours per point in the large route's 2-opt


def sequence(points: np.ndarray, start: np.ndarray, *, solver: str = DEFAULT_SOLVER,
             time_limit_s: float | None = None) -> np.ndarray:
    """Visiting order (indices into `points`, (k, 3)) of the open route from `start`.

    ils counts ILS_KICKS_PER_POINT kicks a point (at most ILS_MAX_KICKS) and ignores
    time_limit_s. For the others time_limit_s is the search budget: fast-tsp uses all of it, by default 1 ms per
    point between 0.05 s and 1 s (measured on random 100-1,000 points: the same tours as
    at 2 ms per point up to 500 points, 0.016 % longer at 1,000; optimal's 777 on the
    16 ha stand: 0.01 %);
    python-tsp's 2-opt stops at a local optimum or at the limit, by default 60 s (it
    needs minutes on 500 points).
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    start = np.asarray(start, dtype=float).reshape(3)
    k = len(points)
    if solver not in SOLVERS:
        raise ValueError(f"unknown route solver {solver!r} (choose from {', '.join(SOLVERS)})")
    if k <= 1:
        return np.arange(k)
    if solver != "2-opt" and k > DENSE_MAX_POINTS:
        return _sequence_by_blocks(points, start, solver, time_limit_s)
    nodes = np.vstack([start, points])
    dist = distance_matrix(nodes)
    if solver == "ils":
        near = _candidates(nodes)
        # A full 2-opt pass after: the search's moves only join candidate neighbours.
        path = _two_opt_polish(dist, tour_ils.open_path(dist, near, min(ILS_MAX_KICKS, ILS_KICKS_PER_POINT * k)))
    elif solver == "fast-tsp":
        budget = time_limit_s if time_limit_s is not None else min(1.0, max(0.05, 0.001 * k))
        path = _two_opt_polish(dist, _fast_tsp_path(dist, budget))
    else:
        open_cost = dist.copy()
        open_cost[:, 0] = 0.0   # the route ends anywhere: returning to the start is free
        path, _ = solve_tsp_local_search(open_cost, x0=list(range(k + 1)), perturbation_scheme="two_opt",
                                         max_processing_time=_TWO_OPT_LIMIT_S if time_limit_s is None
                                         else time_limit_s)
        path = np.asarray(path)
    return path[1:] - 1


def _candidates(nodes: np.ndarray) -> np.ndarray:
    """Each node's NEIGHBOURS nearest others (3D), nearest first: the local search's moves."""
    _, near = cKDTree(nodes).query(nodes, k=min(NEIGHBOURS + 1, len(nodes)))
    return np.ascontiguousarray(near[:, 1:], dtype=np.int64)


def _sequence_by_blocks(points: np.ndarray, start: np.ndarray, solver: str,
                        time_limit_s: float | None) -> np.ndarray:
    """The large route (see the module docstring): blocks, then neighbour-list 2-opt."""
    k = len(points)
    lo, hi = points[:, :2].min(0), points[:, :2].max(0)
    side = max(float(np.sqrt(np.prod(np.maximum(hi - lo, 1e-6)) * BLOCK_POINTS / k)), 1e-3)
    cell = np.floor((points[:, :2] - lo) / side).astype(np.int64)
    # Serpentine: rows south to north, every other row walked west instead of east.
    col = np.where(cell[:, 1] % 2 == 0, cell[:, 0], cell[:, 0].max() - cell[:, 0])
    block = cell[:, 1] * (cell[:, 0].max() + 1) + col
    budget = time_limit_s if time_limit_s is not None else min(4.0, max(0.05, 0.0002 * k))
    order, here = [], np.asarray(start, float)
    for b in np.unique(block):
        members = np.flatnonzero(block == b)
        part = members[sequence(points[members], here, solver=solver, time_limit_s=budget * len(members) / k)]
        order.append(part)
        here = points[part[-1]]
    path = np.concatenate([[0], np.concatenate(order) + 1])
    nodes = np.vstack([start, points])
    return _two_opt_neighbours(nodes, path, _candidates(nodes))[1:] - 1


@numba.njit(cache=True)
def _gap(nodes, a, b):
    dx, dy, dz = nodes[a, 0] - nodes[b, 0], nodes[a, 1] - nodes[b, 1], nodes[a, 2] - nodes[b, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True)
def _two_opt_neighbours(nodes, path, near):
    # First-improvement 2-opt on an open path with fixed first node, trying only the moves
    # that join a node to one of its nearest neighbours: for the edge a -> b at position
    # i and a neighbour c of a further on (followed by d, or the path's end), reversing
    # b..c swaps edges ab + cd for ac + bd. Passes repeat until none gains.
    n = len(path)
    pos = np.empty(n, dtype=np.int64)
    for i in range(n):
        pos[path[i]] = i
    improved = True
    while improved:
        improved = False
        for i in range(n - 2):
            a, b = path[i], path[i + 1]
            for c in near[a]:
                j = pos[c]
                if j <= i + 1:
                    continue
                before = _gap(nodes, a, b)
                after = _gap(nodes, a, c)
                if j + 1 < n:
                    d = path[j + 1]
                    before += _gap(nodes, c, d)
                    after += _gap(nodes, b, d)
                if before - after > 1e-9 * max(1.0, before):
                    path[i + 1:j + 1] = path[i + 1:j + 1][::-1].copy()
                    for m in range(i + 1, j + 1):
                        pos[path[m]] = m
                    improved = True
                    b = path[i + 1]
    return path


def distance_matrix(nodes: np.ndarray) -> np.ndarray:
    """(n, n) 3D distances, in one compiled pass with no temporaries (numpy's broadcast
    takes several passes over the n^2 matrix, and its (n, n, 3) difference array three
    times the matrix's memory). The sum runs x, y, z in order, as np.linalg.norm's does,
    so the values are the same to the bit."""
    nodes = np.ascontiguousarray(nodes, dtype=float).reshape(-1, 3)
    return _distances(nodes)


@numba.njit(cache=True, parallel=True)
def _distances(nodes):
    n = len(nodes)
    dist = np.empty((n, n))
    for i in numba.prange(n):
        x, y, z = nodes[i, 0], nodes[i, 1], nodes[i, 2]
        for j in range(n):
            dx, dy, dz = x - nodes[j, 0], y - nodes[j, 1], z - nodes[j, 2]
            dist[i, j] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return dist


def route_length(points: np.ndarray, order: np.ndarray, start: np.ndarray) -> float:
    """3D length of the open route start -> points[order[0]] -> ... -> points[order[-1]]."""
    path = np.vstack([np.asarray(start, dtype=float).reshape(1, 3), np.asarray(points, dtype=float)[order]])
    return polyline_length(path)


def polyline_length(xyz: np.ndarray) -> float:
    """Sum of 3D segment lengths along an (n, 3) polyline."""
    xyz = np.asarray(xyz, dtype=float)
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())


def travel_yaw_deg(path: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Heading (deg clockwise from north, [0, 360)) of travel into each waypoint of the
    ordered (k, 3) `path` from `start`. A purely vertical leg keeps the previous heading
    (the first one falls back to the next leg's)."""
    nodes = np.vstack([np.asarray(start, dtype=float).reshape(1, 3), np.asarray(path, dtype=float)])
    legs = np.diff(nodes[:, :2], axis=0)
    yaw = np.degrees(np.arctan2(legs[:, 0], legs[:, 1])) % 360.0
    moving = np.linalg.norm(legs, axis=1) > 1e-6
    if not moving.any():
        return np.zeros(len(legs))
    # Carry the last real heading over stationary legs (forward, then backward for the head).
    index = np.where(moving, np.arange(len(legs)), -1)
    index = np.maximum.accumulate(index)
    index[index < 0] = int(np.argmax(moving))
    return yaw[index]


def _fast_tsp_path(dist: np.ndarray, budget_s: float) -> np.ndarray:
    """Open path from node 0 via fast_tsp on a dummy-augmented integer matrix."""
    n = len(dist)
    # fast_tsp wants uint16 entries: millimetres while they fit, else coarser units.
    # Half the range holds the distances; the dummy's cost M to non-start nodes is
    # the top of the range, above any distance (see the module docstring).
    scale = min(_MM_PER_M, (_UINT16_MAX // 2) / max(dist.max(), 1e-9))
    # A uint16 array, not a list of lists: 2 bytes an entry instead of a Python int's ~36.
    ints = np.full((n + 1, n + 1), _UINT16_MAX, dtype=np.uint16)
    for i in range(0, n, 256):
        block = dist[i:i + 256]
        ints[i:i + len(block), :n] = np.rint(block * scale)
    ints[n, 0] = ints[0, n] = ints[n, n] = 0
    tour = list(fast_tsp.find_tour(ints, duration_seconds=budget_s))
    tour = np.roll(tour, -tour.index(0))
    if tour[1] == n:   # walk away from the dummy so that it comes last
        tour = np.concatenate([[0], tour[1:][::-1]])
    return tour[:-1] if tour[-1] == n else tour[tour != n]


def _two_opt_polish(dist: np.ndarray, path: np.ndarray) -> np.ndarray:
    """First-improvement 2-opt on an open path with fixed first node, on float costs."""
    return _two_opt_kernel(np.ascontiguousarray(dist, dtype=np.float64), np.asarray(path, dtype=np.int64).copy())


@numba.njit(cache=True)
def _two_opt_kernel(dist, path):
    # For each i, the best reversal of path[i+1 .. i+2+j] (the first on ties), taken if it
    # gains; passes repeat until none does. Compiled: in numpy this loop was O(n) array
    # temporaries per i, seconds on thousands of points.
    n = len(path)
    improved = True
    while improved:
        improved = False
        for i in range(n - 2):
            a, b = path[i], path[i + 1]
            best_j, best_gain, best_before = -1, -np.inf, 0.0
            for j in range(n - 2 - i):
                c = path[i + 2 + j]
                before = dist[a, b]
                after = dist[a, c]
                if i + 3 + j < n:
                    d = path[i + 3 + j]
                    before = before + dist[c, d]
                    after = after + dist[b, d]
                else:
                    before = before + 0.0
                    after = after + 0.0
                gain = before - after
                if gain > best_gain:
                    best_j, best_gain, best_before = j, gain, before
            if best_j >= 0 and best_gain > 1e-9 * max(1.0, best_before):
                path[i + 1:i + 3 + best_j] = path[i + 1:i + 3 + best_j][::-1].copy()
                improved = True
    return path
