"""What Eq. 4.1 (Sec. 4.2) counts on a map: its flat-ground vertices (the boundary's and
any extra ones, e.g. VWSGA+'s Steiner vertices), each polyhedron's bottom and top
vertices, and its faces as lists of those points — the elements every visibility rule
(planner/coverage/visibility.py) and coverage figure (planner/coverage/coverage.py) judge."""
from __future__ import annotations

import numpy as np

from ..geometry.proxy import ProxyMap


def _flat(points: np.ndarray | None) -> np.ndarray:
    if points is None or len(points) == 0:
        return np.zeros((0, 3))
    points = np.atleast_2d(np.asarray(points, float))
    return points if points.shape[1] == 3 else np.column_stack([points, np.zeros(len(points))])


def eq41_targets(proxy: ProxyMap, *, extra_vertices: np.ndarray | None = None, include_top_faces: bool = False):
    """What Eq. 4.1 counts: (counted flat-ground vertices (c, 3), every target point
    (counted first, then each polyhedron's bottom and top vertices), the faces as lists of
    target indices, each face's polyhedron and side (-1: its top))."""
    counted = np.concatenate([_flat(proxy.boundary[:, :2]), _flat(extra_vertices)])
    poly_pts, faces, face_poly, face_side = [], [], [], []
    offset = len(counted)
    for p, ph in enumerate(proxy.polyhedra):
        n = ph.n
        b, t = offset + np.arange(n), offset + n + np.arange(n)
        poly_pts += [np.asarray(ph.bottom, float), np.asarray(ph.top, float)]
        for i in range(n):
            j = (i + 1) % n
            faces.append([b[i], b[j], t[j], t[i]])
            face_poly.append(p)
            face_side.append(i)
        if include_top_faces:
            faces.append(list(t))
            face_poly.append(p)
            face_side.append(-1)
        offset += 2 * n
    targets = np.concatenate([counted] + poly_pts) if poly_pts else counted
    return counted, targets, faces, face_poly, face_side
