"""Coverage metric of Eq. 4.1 by ray casting.

A vertex is seen from a viewpoint when it lies in the viewpoint's FOV cone (horizontal
distance <= (z_view - z_vertex) tan(alpha/2)) and the segment between them crosses no
polyhedron (planner.geometry.occlusion). A side face counts as seen when one viewpoint sees all
its vertices; boundary and extra (Steiner) vertices count one each:
coverage = (faces seen + vertices seen) / (faces + vertices) x 100.
Which viewpoint sees which element is the visibility model's (planner.coverage.visibility):
the seed's rule by default, or the robust one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from ..geometry.proxy import ProxyMap
from ..plan import ViewpointPlan
from .eq41_elements import eq41_targets  # noqa: F401 (re-exported: where callers have always taken it)
from .visibility import (CONE_TOLERANCE_M, SEED, VisibilityRule, element_pairs, elements_seen, layout_own,  # noqa: F401
                         seed_pairs)


@dataclass(frozen=True, eq=False)
class CoverageReport:
    """percent: Eq. 4.1. Faces: face_polyhedron / face_side (F,) (side -1 is the top
    face) and face_seen (F,). Counted vertices (boundary, then extra): vertex_xyz (V, 3)
    and vertex_seen (V,). rule: the visibility rule's name (planner.coverage.visibility);
    names: each element's name (flat vertices, then faces)."""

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
    rule: str = "seed"
    names: tuple[str, ...] = ()

    @property
    def missed(self) -> list[str]:
        """Names of every element nobody saw (flat vertices, then faces)."""
        seen = np.concatenate([self.vertex_seen, self.face_seen])
        return [n for n, ok in zip(self.names, seen) if not ok]

    def missed_faces(self, proxy: ProxyMap) -> list[str]:
        """Readable names of the faces nobody saw, e.g. "P3 side 2"."""
        return [f"{proxy.polyhedra[p].name or f'polyhedron {p}'} {'top' if s < 0 else f'side {s}'}"
                for p, s, ok in zip(self.face_polyhedron, self.face_side, self.face_seen) if not ok]


def _seen_pairs(proxy: ProxyMap, views: np.ndarray, targets: np.ndarray, tan_half: float, *,
                n_flat: int | None = None) -> sparse.csr_matrix:
    """(k, m) sparse: viewpoint i sees target point j by Eq. 4.1 (planner.coverage.visibility.seed_pairs)."""
    views = np.atleast_2d(np.asarray(views, float)).reshape(-1, 3)
    rows, cols = seed_pairs(proxy, views, targets, tan_half, layout_own(proxy, n_flat))
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(views), len(targets)))


def coverage(
    proxy: ProxyMap,
    viewpoints: np.ndarray,
    alpha_deg: float,
    *,
    extra_vertices: np.ndarray | None = None,
    include_top_faces: bool = False,
    rule: VisibilityRule = SEED,
) -> CoverageReport:
    """Eq. 4.1 for viewpoints (k, 3) over the side faces (and, optionally, top faces)
    of `proxy`, its boundary vertices and `extra_vertices` ((s, 2) on the ground or (s, 3)),
    under the visibility `rule` (planner.coverage.visibility; the seed's by default)."""
    tan_half = np.tan(np.radians(alpha_deg) / 2)
    kw = dict(extra_vertices=extra_vertices, include_top_faces=include_top_faces)
    _, names, n_flat, (counted, _, faces, face_poly, face_side) = element_pairs(
        proxy, np.zeros((0, 3)), tan_half, rule, **kw)   # the layout and names only
    seen = elements_seen(proxy, viewpoints, tan_half, rule, **kw)
    vertex_seen, face_seen = seen[:n_flat], seen[n_flat:]
    f_seen, v_seen = int(face_seen.sum()), int(vertex_seen.sum())
    total = len(faces) + len(counted)
    return CoverageReport(
        percent=100.0 * (f_seen + v_seen) / total if total else 100.0,
        faces_seen=f_seen, faces_total=len(faces), vertices_seen=v_seen, vertices_total=len(counted),
        face_polyhedron=np.array(face_poly, dtype=np.int64), face_side=np.array(face_side, dtype=np.int64),
        face_seen=face_seen, vertex_xyz=counted, vertex_seen=vertex_seen, rule=rule.name, names=tuple(names),
    )


def plan_coverage(proxy: ProxyMap, plan: ViewpointPlan, alpha_deg: float, *, include_top_faces: bool = False,
                  rule: VisibilityRule = SEED, points: np.ndarray | None = None) -> CoverageReport:
    """Eq. 4.1 of a plan as the seed counts it: over the plan's own coverage proxy
    (VWSGA+'s subdivided faces) when it has one, with its Steiner vertices, seen from
    the plan's camera positions (its viewpoints unless it photographs along a path;
    `points` instead where given, e.g. the coordinates as written to a file), under `rule`."""
    views = points if points is not None else plan.points if plan.camera_points is None else plan.camera_points
    return coverage(plan.coverage_proxy or proxy, views, alpha_deg,
                    extra_vertices=plan.extra_vertices, include_top_faces=include_top_faces, rule=rule)
