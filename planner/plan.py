"""What a viewpoint planner returns (VWSGA family and lawnmower alike)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry.proxy import ProxyMap


@dataclass(frozen=True, eq=False)
class ViewpointPlan:
    """Viewpoints of one algorithm on one map, before sequencing.

    points: (k, 3) local x, y, z (m above ground). ordered: True when the order of
    `points` is already a route (lawnmower transects), False for a set to sequence.
    extra_vertices: (s, 2|3) Steiner / grid vertices that Eq. 4.1 counts as flat-ground
    vertices besides the boundary. method: how vantage vertices were chosen
    ("three-colouring", "hitting-set-greedy", "hitting-set-milp", "transects").
    stats: anything a reviewer wants (viewpoint counts per method, d_hat, ...).
    coverage_proxy: the proxy whose faces the plan covers when it differs from the
    input (VWSGA+ subdivides boundary edges and side faces into pieces; same solids).
    camera_points: (c, 3) positions the camera observes from, when they differ from
    `points` (a lawnmower photographs all along its transects, not only at their ends).
    """

    algorithm: str
    points: np.ndarray
    ordered: bool = False
    extra_vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    method: str = ""
    stats: dict = field(default_factory=dict)
    coverage_proxy: ProxyMap | None = None
    camera_points: np.ndarray | None = None
