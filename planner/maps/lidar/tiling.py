"""A larger map made of copies of one: a proxy whose boundary is a parallelogram (a
LiDAR sample's area, say) repeated nx x ny times by translation along its two edges,
for measuring the planner on forests bigger than any sample at hand (issue 13)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ...geometry.proxy import Polyhedron, ProxyError, ProxyMap


def tiled(proxy: ProxyMap, nx: int, ny: int) -> ProxyMap:
    """`proxy` repeated nx x ny times; its polyhedra renamed "<name>@i,j". Refuses a
    boundary that is not a parallelogram (the copies would overlap or leave gaps) and a
    map with terrain (a copy's ground would not meet its neighbour's)."""
    if not (isinstance(nx, int) and isinstance(ny, int) and nx >= 1 and ny >= 1):
        raise ProxyError(f"tiling needs positive whole counts, got {nx!r} x {ny!r}")
    if proxy.terrain is not None:
        raise ProxyError(f"{proxy.name or 'map'}: a map with terrain cannot be tiled (its copies' ground would not meet)")
    ring = np.asarray(proxy.boundary, float)[:, :2]
    if len(ring) != 4 or not np.allclose(ring[0] + ring[2], ring[1] + ring[3], atol=1e-6):
        raise ProxyError(f"{proxy.name or 'map'}: only a parallelogram boundary tiles; this one has "
                         f"{len(ring)} vertices" + ("" if len(ring) != 4 else " and opposite sides that differ"))
    e1, e2 = ring[1] - ring[0], ring[3] - ring[0]
    polys = []
    for i in range(nx):
        for j in range(ny):
            shift = np.append(i * e1 + j * e2, 0.0)
            polys += [Polyhedron(p.bottom + shift, p.top + shift, f"{p.name or 'polyhedron'}@{i},{j}")
                      for p in proxy.polyhedra]
    boundary = np.array([ring[0], ring[0] + nx * e1, ring[0] + nx * e1 + ny * e2, ring[0] + ny * e2])
    return dataclasses.replace(proxy, boundary=boundary, polyhedra=tuple(polys),
                               name=f"{proxy.name or 'map'} x{nx}x{ny}",
                               meta={**proxy.meta, "tiled": [nx, ny]})
