"""PNG of the proxy pipeline like the seed's Fig. 4.2 (d) and (f): the CHM with the
detected contours (blue) and bounding boxes (red), and the polyhedra seen from overhead
in the local frame."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the headless backend is chosen)
import numpy as np  # noqa: E402

from ...outfile import save_figure as write_figure  # noqa: E402
from .build import LidarProxy  # noqa: E402
from .errors import LidarError  # noqa: E402


def save_figure(result: LidarProxy, path: str | Path) -> None:
    """Two panels: the canopy height model in metres east and north of its south-west
    corner (colour bar in m) with each crown's contour, bounding box and peak; and the
    map's polyhedra in the local frame, shaded by height (colour bar in m)."""
    chm = result.canopy.chm
    px_w, px_h = chm.pixel_m
    rows, cols = chm.shape
    width, height = cols * px_w, rows * px_h

    def metres(col_row: np.ndarray) -> np.ndarray:   # pixel corner coordinates -> m from the SW corner
        col_row = np.asarray(col_row, float)
        return np.column_stack([col_row[..., 0] * px_w, height - col_row[..., 1] * px_h])

    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 6.5))
    image = left.imshow(chm.values, cmap="gray", interpolation="nearest", extent=(0.0, width, 0.0, height))
    fig.colorbar(image, ax=left, shrink=0.8, label="canopy height (m)")
    for crown in result.segmentation.crowns:
        contour = metres(np.vstack([crown.contour, crown.contour[:1]]) + 0.5)  # contour: pixel centres
        left.plot(contour[:, 0], contour[:, 1], color="tab:blue", lw=0.6)
        (x0, y1), (x1, y0) = metres(np.vstack([crown.outline.min(axis=0), crown.outline.max(axis=0)]))
        left.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="tab:red", lw=0.6)
        peak = metres(np.asarray(crown.peak, float) + 0.5)[0]
        left.plot(*peak, marker=".", color="white", ms=2)  # the top face's height
    left.set_title(f"Canopy height model ({px_w:g} m cells): {len(result.segmentation.crowns)} crowns — "
                   "contours blue, boxes red")
    left.set_xlabel("east of the south-west corner (m)")
    left.set_ylabel("north of the south-west corner (m)")
    proxy = result.proxy
    ring = np.vstack([proxy.boundary, proxy.boundary[:1]])
    right.plot(ring[:, 0], ring[:, 1], color="black", lw=1)
    top = max(proxy.z_top, 1e-9)
    cmap = plt.get_cmap("viridis")
    for poly in proxy.polyhedra:
        right.fill(poly.bottom[:, 0], poly.bottom[:, 1], color=cmap(poly.z_max / top), alpha=0.8,
                   edgecolor="tab:red", lw=0.5)
    heights = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0.0, top))
    fig.colorbar(heights, ax=right, shrink=0.8, label="polyhedron height (m)")
    right.set_aspect("equal")
    right.set_title(f"Map: {len(proxy.polyhedra)} polyhedra over {result.cover:.0%} of the area, "
                    f"heights to {proxy.z_top:.1f} m")
    right.set_xlabel("east (m)")
    right.set_ylabel("north (m)")
    fig.tight_layout()
    try:
        write_figure(fig, path, dpi=110)
    except OSError as exc:
        raise LidarError(f"{path}: cannot write the figure ({exc})") from exc
    finally:
        plt.close(fig)
