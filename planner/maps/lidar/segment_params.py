"""The knobs of the crown segmentation (planner/maps/lidar/segmentation.py), on their own so
that `flighttest proxy`'s parser shows their defaults without importing OpenCV."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import LidarError


@dataclass(frozen=True)
class SegmentParams:
    """Every knob of the pipeline, defaults tuned on the public samples at 0.5 m.
    blur: Gaussian kernel (pixels, odd); close: morphological kernel (pixels, >= 1);
    block: adaptive-threshold neighbourhood (pixels, odd, >= 3); c: constant subtracted
    from the Gaussian-weighted neighbourhood mean (m; negative keeps only pixels that
    stand higher than their surroundings); min_height (m) and
    min_area (m^2): smallest tree kept; shape: "box" (the seed's flight-test choice) or
    "contour" (simplified by Ramer-Douglas-Peucker with tolerance `rdp` metres)."""

    blur: int = 5
    close: int = 3
    block: int = 31
    c: float = -2.0
    min_height: float = 2.0
    min_area: float = 4.0
    shape: str = "box"
    rdp: float = 0.5

    def check(self) -> "SegmentParams":
        """Self, or a LidarError naming the bad parameter."""
        problems = []
        if self.blur < 1 or self.blur % 2 == 0:
            problems.append(f"--blur must be an odd number of pixels >= 1, got {self.blur}")
        if self.close < 1:
            problems.append(f"--close must be >= 1 pixel, got {self.close}")
        if self.block < 3 or self.block % 2 == 0:
            problems.append(f"--block must be an odd number of pixels >= 3, got {self.block}")
        if not math.isfinite(self.c):
            problems.append(f"--c must be finite, got {self.c}")
        if not (self.min_height > 0 and math.isfinite(self.min_height)):
            problems.append(f"--min-height must be > 0 m, got {self.min_height}")
        if not (self.min_area >= 0 and math.isfinite(self.min_area)):
            problems.append(f"--min-area must be >= 0 m^2, got {self.min_area}")
        if self.shape not in ("box", "contour"):
            problems.append(f"--shape must be box or contour, got {self.shape!r}")
        if not (self.rdp >= 0 and math.isfinite(self.rdp)):
            problems.append(f"--rdp must be >= 0 m, got {self.rdp}")
        if problems:
            raise LidarError("; ".join(problems))
        return self
