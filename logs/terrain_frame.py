"""The frame flights are recorded in (local ENU about the map's origin, z above the
origin's ground: true altitudes) against the map's own (z above the ground under each
point). Over a flat map they agree; over a terrain the map is raised onto it."""
from __future__ import annotations

import numpy as np

from planner.geometry.proxy import ProxyMap
from planner.geometry.terrain import height_at

TERRAIN_MAX_NODES = 250   # a side of the terrain mesh drawn: every k-th grid node beyond it


def on_terrain(proxy: ProxyMap, xyz: np.ndarray) -> np.ndarray:
    """Map-frame points (z above the ground under them) in the flights' frame (z above
    the origin's ground): raised by the terrain's height there, where the map has one."""
    xyz = np.array(xyz, dtype=float).reshape(-1, 3)
    xyz[:, 2] += ground_z(proxy, xyz[:, :2])
    return xyz


def ground_z(proxy: ProxyMap, xy: np.ndarray) -> np.ndarray:
    """(n,) the ground's height at local `xy` in the flights' frame: 0 over a flat map."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if proxy.terrain is None or not len(xy):
        return np.zeros(len(xy))
    return height_at(proxy.terrain, xy) - proxy.origin.ground_amsl_m


def draped(proxy: ProxyMap, closed: np.ndarray) -> np.ndarray:
    """A closed ground line (k, 3) at z = 0 in the flights' frame: over a terrain,
    sampled every cell along each edge and laid on the ground there."""
    closed = np.asarray(closed, dtype=float)
    if proxy.terrain is None:
        return closed
    cell = proxy.terrain.cell_m
    dense = np.concatenate([np.linspace(p, q, max(2, int(np.hypot(*(q - p)[:2]) / cell) + 1))
                            for p, q in zip(closed[:-1], closed[1:])])
    return on_terrain(proxy, dense)


def terrain_mesh(proxy: ProxyMap, max_nodes: int = TERRAIN_MAX_NODES) -> tuple[np.ndarray, np.ndarray]:
    """The map's terrain as (vertices (n, 3) in the flights' frame, triangles (m, 3)):
    its grid, every k-th node so that neither side exceeds `max_nodes`."""
    t = proxy.terrain
    rows, cols = t.shape
    k = max(1, -(-max(rows, cols) // max_nodes))
    r, c = np.arange(0, rows, k), np.arange(0, cols, k)
    gx, gy = np.meshgrid(t.x0 + c * t.cell_m, t.y0 + r * t.cell_m)
    z = t.heights_amsl[np.ix_(r, c)] - proxy.origin.ground_amsl_m
    vertices = np.column_stack([gx.ravel(), gy.ravel(), z.ravel()])
    node = np.arange(len(r) * len(c)).reshape(len(r), len(c))
    a, b, d, e = node[:-1, :-1].ravel(), node[:-1, 1:].ravel(), node[1:, :-1].ravel(), node[1:, 1:].ravel()
    return vertices, np.concatenate([np.column_stack([a, b, e]), np.column_stack([a, e, d])])
