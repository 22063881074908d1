"""Coverage metric of Eq. 4.1 by ray casting.

A vertex is seen from a viewpoint when it lies in the viewpoint's FOV cone (horizontal
distance <= (z_view - z_vertex) tan(alpha/2)) and the segment between them crosses no
polyhedron (planner.occlusion). A side face counts as seen when one viewpoint sees all
its vertices; boundary and extra (Steiner) vertices count one each:
coverage = (faces seen + vertices seen) / (faces + vertices) x 100.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from .occlusion import _scene, scene_cache, scene_order  # line_of_sight's scene, built once per proxy
from .plan import ViewpointPlan
from .proxy import ProxyMap
from .ray_grid import cone_pairs, own_faces

CONE_TOLERANCE_M = 1e-6  # Eq. 3.1 puts some vertices exactly on the cone's rim
_EPS = 1e-6             # line_of_sight's default contact tolerance
_BOX_MARGIN_M = 1e-3     # wider than _EPS, so no polyhedron the kernel would test is left out


@dataclass(frozen=True, eq=False)
class CoverageReport:
    """percent: Eq. 4.1. Faces: face_polyhedron / face_side (F,) (side -1 is the top
    face) and face_seen (F,). Counted vertices (boundary, then extra): vertex_xyz (V, 3)
    and vertex_seen (V,)."""

    percent: float
    faces_seen: int
    faces_total: int
    vertices_seen: int
    vertices_total: int
    face_polyhedron: np.ndarray
    face_side: np.ndarray
    face_seen: np.ndarray
    vertex_xyz: np.ndarray
    vertex_seen: np.ndarray

    def missed_faces(self, proxy: ProxyMap) -> list[str]:
        """Readable names of the faces nobody saw, e.g. "P3 side 2"."""
        return [f"{proxy.polyhedra[p].name or f'polyhedron {p}'} {'top' if s < 0 else f'side {s}'}"
                for p, s, ok in zip(self.face_polyhedron, self.face_side, self.face_seen) if not ok]


def _flat(points: np.ndarray | None) -> np.ndarray:
    if points is None or len(points) == 0:
        return np.zeros((0, 3))
    points = np.atleast_2d(np.asarray(points, float))
    return points if points.shape[1] == 3 else np.column_stack([points, np.zeros(len(points))])


def _seen_pairs(proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float, *,
                n_flat: int | None = None) -> sparse.csr_matrix:
    """(k, m) sparse: viewpoint i sees target j (in its FOV cone and in line of sight).
    One compiled pass over an xy grid of the targets and the polyhedra
    (planner.ray_grid): a viewpoint tries the targets in the cells its cone reaches, a
    ray the polyhedra in the cells it crosses, so the answer is the same as casting
    every pair against every polyhedron. n_flat: the targets are laid out as Eq. 4.1's
    (eq41_targets: n_flat flat ones, then each polyhedron's bottom and top vertices),
    which lets a ray leaving its own polyhedron's vertex outward skip that polyhedron."""
    k, m = len(views), len(targets)
    if k == 0 or m == 0:
        return sparse.csr_matrix((k, m), dtype=bool)
    own = None
    if n_flat is not None:
        owner, normals = _own_faces(proxy)
        own = (np.concatenate([np.full(n_flat, -1, np.int64), owner]),
               np.concatenate([np.zeros((n_flat, 3, 3)), normals]))
    rows, cols = cone_pairs(views, targets, tan_half, _scene(proxy, _EPS),
                            tolerance=CONE_TOLERANCE_M, eps=_EPS, margin=_BOX_MARGIN_M, own=own)
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(k, m))


def _own_faces(proxy: ProxyMap) -> tuple[np.ndarray, np.ndarray]:
    """ray_grid.own_faces of every polyhedron vertex, built once per proxy (as its scene)."""
    cache = scene_cache(proxy)
    if "own_faces" not in cache:
        cache["own_faces"] = own_faces(proxy.polyhedra, _scene(proxy, _EPS), scene_order(proxy, _EPS))
    return cache["own_faces"]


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


def coverage(
    proxy: ProxyMap,
    viewpoints: np.ndarray,
    alpha_deg: float,
    *,
    extra_vertices: np.ndarray | None = None,
    include_top_faces: bool = False,
) -> CoverageReport:
    """Eq. 4.1 for viewpoints (k, 3) over the side faces (and, optionally, top faces)
    of `proxy`, its boundary vertices and `extra_vertices` ((s, 2) on the ground or (s, 3))."""
    counted, targets, faces, face_poly, face_side = eq41_targets(proxy, extra_vertices=extra_vertices,
                                                                 include_top_faces=include_top_faces)
    views = np.atleast_2d(np.asarray(viewpoints, float)).reshape(-1, 3)
    seen = _seen_pairs(proxy, views, targets, np.tan(np.radians(alpha_deg) / 2), n_flat=len(counted))
    vertex_seen = np.asarray(seen[:, : len(counted)].sum(axis=0)).ravel() > 0
    # A face is seen when some viewpoint sees all its vertices: count them per viewpoint.
    sizes = np.array([len(f) for f in faces], dtype=np.int64)
    corners = np.concatenate(faces + [[]]).astype(np.int64)
    incidence = sparse.csr_matrix((np.ones(len(corners)), (corners, np.repeat(np.arange(len(faces)), sizes))),
                                  shape=(len(targets), len(faces)))
    counts = (seen @ incidence).tocsc()
    face_seen = np.zeros(len(faces), bool)
    if len(views) and faces:
        face_seen = np.asarray(counts.max(axis=0).todense()).ravel() >= sizes
    f_seen, v_seen = int(face_seen.sum()), int(vertex_seen.sum())
    total = len(faces) + len(counted)
    return CoverageReport(
        percent=100.0 * (f_seen + v_seen) / total if total else 100.0,
        faces_seen=f_seen, faces_total=len(faces), vertices_seen=v_seen, vertices_total=len(counted),
        face_polyhedron=np.array(face_poly, dtype=np.int64), face_side=np.array(face_side, dtype=np.int64),
        face_seen=face_seen, vertex_xyz=counted, vertex_seen=vertex_seen,
    )


def plan_coverage(proxy: ProxyMap, plan: ViewpointPlan, alpha_deg: float, *, include_top_faces: bool = False) -> CoverageReport:
    """Eq. 4.1 of a plan as the seed counts it: over the plan's own coverage proxy
    (VWSGA+'s subdivided faces) when it has one, with its Steiner vertices, seen from
    the plan's camera positions (its viewpoints unless it photographs along a path)."""
    views = plan.points if plan.camera_points is None else plan.camera_points
    return coverage(plan.coverage_proxy or proxy, views, alpha_deg,
                    extra_vertices=plan.extra_vertices, include_top_faces=include_top_faces)
