"""Mission constraints shared by every planner (Sec. 3.1.2, 3.2, Table 5.1)."""
from __future__ import annotations

import math
from dataclasses import dataclass

FAA_CEILING_AGL_M = 122.0
DEFAULT_CLEARANCE_M = 3.0


@dataclass(frozen=True)
class Constraints:
    """alpha_deg: conic field of view (full angle); z_min / z_max: altitude window (m
    above ground); z_sm: vertical safety margin above the terrain; ceiling_agl: the
    regulatory ceiling missions are checked against (FAA 122 m AGL); clearance: the
    least 3D distance every leg of the flown path keeps from every polyhedron
    (planner/mission/saferoute.py; z_sm only lifts viewpoints, Eq. 3.1)."""

    alpha_deg: float
    z_min: float
    z_max: float
    z_sm: float = 0.5
    ceiling_agl: float = FAA_CEILING_AGL_M
    clearance: float = DEFAULT_CLEARANCE_M

    @property
    def tan_half(self) -> float:
        return math.tan(math.radians(self.alpha_deg) / 2.0)

    def d_hat(self, z_top: float) -> float:
        """Triangulation side-length bound of Eq. 3.3: (z_max - z_sm - z_P) tan(alpha/2)."""
        return (self.z_max - self.z_sm - z_top) * self.tan_half
