"""Figure 3.3 of the seed for one run: graph and bridges, extended triangulation with the
cut polygon's perimeter, colouring, and the vantage points with their altitudes."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # no pyplot: leaves the caller's backend alone

from ..construction.colouring import perimeter
from ..construction.graph import STEINER
from .vwsga import VwsgaStages

COLOURS = np.array(["tab:red", "tab:blue", "tab:green"])


def plot_stages(st: VwsgaStages, path: str | Path, *, title: str = "") -> Path:
    """Write a four-panel PNG (Fig. 3.3 C, E, F, H) of `st` to `path`."""
    tri, col, sel = st.triangulation, st.colouring, st.selection
    xy = tri.xyz[:, :2]
    fig = Figure(figsize=(20, 5.4))
    axes = fig.subplots(1, 4)
    for ax in axes:
        ax.set_aspect("equal")
        for ph in st.proxy.polyhedra:
            ring = np.vstack([ph.bottom[:, :2], ph.bottom[:1, :2]])
            ax.fill(ring[:, 0], ring[:, 1], color="0.85", zorder=0)
    a = axes[0]
    for s in st.graph.segments:
        a.plot(*st.graph.xy[s].T, color="k", lw=1)
    for b in st.graph.bridges:
        a.plot(*st.graph.xy[b].T, color="tab:red", lw=2)
    a.set_title("C: rings and cut-and-merge bridges")
    a = axes[1]
    a.triplot(xy[:, 0], xy[:, 1], tri.triangles[~tri.ear], color="0.5", lw=0.5)
    a.triplot(xy[:, 0], xy[:, 1], tri.triangles[tri.ear], color="tab:orange", lw=0.7)
    order = perimeter(col.copies)
    if order is not None:
        loop = xy[col.vertex[np.append(order, order[0])]]
        a.plot(loop[:, 0], loop[:, 1], color="tab:red", lw=0.8)
    a.scatter(*xy[tri.kind == STEINER].T, s=3, color="k")
    a.set_title(f"E: {len(tri.triangles)} triangles ({int(tri.ear.sum())} ears)"
                + (", perimeter in red" if order is not None else ", interior Steiner vertices"))
    a = axes[2]
    a.triplot(xy[:, 0], xy[:, 1], tri.triangles, color="0.7", lw=0.4)
    ok = col.colour >= 0
    a.scatter(*xy[col.vertex[ok]].T, s=10, c=COLOURS[col.colour[ok]])
    a.set_title(f"F: {col.algorithm}, {'proper' if col.proper else f'{col.conflicts} conflicts'}")
    a = axes[3]
    a.triplot(xy[:, 0], xy[:, 1], tri.triangles, color="0.8", lw=0.4)
    pts = a.scatter(*xy[sel.vertices].T, s=18, c=st.z, cmap="viridis")
    fig.colorbar(pts, ax=a, label="altitude (m)")
    a.set_title(f"G-H: {len(sel.vertices)} viewpoints by {sel.method}")
    fig.suptitle(title or f"{st.variant} on {st.proxy.name or 'map'}")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    return path
