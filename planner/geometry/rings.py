"""Plane ring predicates: orientation and convexity of a polygon's vertex ring (n, 2+),
its first two columns read as x, y and no closing vertex repeated."""
from __future__ import annotations

import numpy as np


def signed_area2(ring: np.ndarray) -> float:
    """Twice the ring's signed area (shoelace): positive counter-clockwise."""
    x, y = ring[:, 0], ring[:, 1]
    return float(x[:-1] @ y[1:] - y[:-1] @ x[1:]) + float(x[-1] * y[0] - y[-1] * x[0])


def counter_clockwise(ring: np.ndarray) -> np.ndarray:
    """The ring itself if it runs counter-clockwise, else a reversed copy."""
    return ring if signed_area2(ring) > 0 else ring[::-1].copy()


def strictly_convex(ring: np.ndarray) -> bool:
    """Whether the ring turns the same way, and never straight on, at every vertex."""
    xy = np.asarray(ring, float)[:, :2]
    edge = xy[(np.arange(len(xy)) + 1) % len(xy)] - xy
    nxt = edge[(np.arange(len(edge)) + 1) % len(edge)]
    turn = edge[:, 0] * nxt[:, 1] - edge[:, 1] * nxt[:, 0]
    return bool((turn > 0).all() or (turn < 0).all())
