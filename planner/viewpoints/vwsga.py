"""VWSGA, VWSGA-capped and VWSGA+ viewpoint planning (Sec. 3.1-3.2, Algorithm 3).

proxy -> [Steiner subdivision] -> graph + cut and merge -> [Steiner points] -> CDT
-> extension with top vertices -> three-colouring -> vantage vertices -> Eq. 3.1.
The vantage vertices are the minimum colour class when it gives every triangle one
(always on plain VWSGA), else a hitting set of the triangles (VWSGA+, whose interior
Steiner vertices usually break the colouring); the plan records which, and how many
viewpoints each method gave. Every stage output is kept in `VwsgaStages` so each can
be tested and plotted (planner.viewpoints.figures).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constraints import Constraints
from ..construction.colouring import Colouring, three_colouring
from ..construction.graph import BOUNDARY, BOTTOM, STEINER, TOP, ProxyGraph, proxy_graph
from ..construction.triangulation import Triangulation, constrained_delaunay, extend_with_tops
from ..geometry.proxy import PlanError, ProxyError, ProxyMap
from ..plan import ViewpointPlan
from .altitude import altitudes, uncovered_duties
from .steiner import add_steiner_points, checked_d_hat, refine_long_edges, subdivide_proxy
from .vantage import VantageSelection, select_vantage

NAMES = {"vwsga": "VWSGA", "vwsga-capped": "VWSGA-capped", "vwsga+": "VWSGA+"}
VARIANTS = tuple(NAMES)


@dataclass(frozen=True, eq=False)
class VwsgaStages:
    """Intermediate results of one run. `proxy` is the proxy the plan covers (VWSGA+
    subdivides its boundary and side faces); z (k,) the altitudes of
    `selection.vertices` (before capping for VWSGA-capped: see the plan's points)."""

    variant: str
    proxy: ProxyMap
    d_hat: float | None
    graph: ProxyGraph
    triangulation: Triangulation
    colouring: Colouring
    selection: VantageSelection
    z: np.ndarray


def vwsga_stages(proxy: ProxyMap, constraints: Constraints, *, variant: str = "vwsga",
                 top_faces: bool = False, vantage: str = "colouring") -> VwsgaStages:
    """Run the stages of `variant` (see VARIANTS); `vantage` is the rule of
    planner.viewpoints.vantage.select_vantage ("colouring", the seed's, or "fewest")."""
    if variant not in VARIANTS:
        raise ProxyError(f"variant: {variant!r} is not one of {', '.join(VARIANTS)}")
    d_hat = None
    if variant == "vwsga+":
        d_hat = checked_d_hat(proxy, constraints)
        proxy = subdivide_proxy(proxy, d_hat)
        graph, flat = refine_long_edges(add_steiner_points(proxy_graph(proxy), d_hat), proxy, d_hat)
    else:
        graph = proxy_graph(proxy)
        flat = constrained_delaunay(graph, proxy)
    tri = extend_with_tops(flat, proxy)
    col = three_colouring(tri)
    try:
        sel = select_vantage(tri.triangles, col, rule=vantage)
    except ValueError as exc:
        raise ProxyError(f"vantage: {exc}") from None
    z = altitudes(proxy, tri, sel.vertices, constraints, top_faces=top_faces)
    if variant == "vwsga+":
        if z.max(initial=0) > constraints.z_max + 1e-9:
            # every distance is <= d_hat, so only these two terms can exceed the window
            cause = ("top_faces: a top face is wider than d_hat (VWSGA+ bounds side faces only)" if top_faces
                     else f"epsilon {proxy.epsilon:g} m (flat-ground tolerance) exceeds z_sm + z_P")
            raise ProxyError(f"VWSGA+: a viewpoint needs {z.max():.2f} m > z_max {constraints.z_max:g} m; {cause}")
        z = np.minimum(z, constraints.z_max)  # rounding only
    return VwsgaStages(variant, proxy, d_hat, graph, tri, col, sel, z)


def plan_vwsga(proxy: ProxyMap, constraints: Constraints, *, variant: str = "vwsga",
               top_faces: bool = False, vantage: str = "colouring") -> ViewpointPlan:
    """Viewpoints of VWSGA (Sec. 3.1), VWSGA-capped (altitudes clipped to z_max) or
    VWSGA+ (Sec. 3.2); vantage vertices by `vantage` ("colouring": the seed's minimum
    colour class, a hitting set where it fails; "fewest": the smallest valid set).
    Raises PlanError if a VWSGA / VWSGA+ plan fails its own coverage invariant
    (every triangle and side quad seen by a vantage vertex)."""
    st = vwsga_stages(proxy, constraints, variant=variant, top_faces=top_faces, vantage=vantage)
    tri, sel = st.triangulation, st.selection
    z = np.minimum(st.z, constraints.z_max) if variant == "vwsga-capped" else st.z
    missed = uncovered_duties(st.proxy, tri, sel.vertices, z, constraints.tan_half)
    if missed and variant != "vwsga-capped":
        raise PlanError(f"{variant}: {missed} triangles / side faces lack a covering vantage vertex")
    points = np.column_stack([tri.xyz[sel.vertices, :2], z])
    flat_steiner = tri.kind == STEINER
    stats = {
        "viewpoints_by_method": dict(sel.counts),
        "d_hat": st.d_hat,
        "n_vertices": int(tri.n),
        "n_triangles": int(len(tri.triangles)),
        "n_bridges": int(len(tri.bridges)),
        "n_steiner": int(flat_steiner.sum()),
        "n_boundary": int((tri.kind == BOUNDARY).sum()),
        "n_polyhedron_vertices": int(np.isin(tri.kind, (BOTTOM, TOP)).sum()),
        "colouring": st.colouring.algorithm,
        "colouring_conflicts": int(st.colouring.conflicts),
        "colour_class_misses": int(sel.colour_class_misses),
        "uncovered_duties": int(missed),
        "z_uncapped_max": float(st.z.max()),
        "z_max": float(z.max()),
        "z_min": float(z.min()),
        "top_faces": top_faces,
        "vantage_rule": vantage,
    }
    return ViewpointPlan(
        algorithm=NAMES[variant],
        points=points,
        extra_vertices=np.column_stack([tri.xyz[flat_steiner, :2], np.zeros(int(flat_steiner.sum()))]),
        method=sel.method,
        stats=stats,
        coverage_proxy=st.proxy if variant == "vwsga+" else None,
    )
