"""Tree crowns from a canopy height model: the image pipeline of Sec. 4.1.1 / Fig. 4.2."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from shapely import make_valid
from shapely.geometry import Polygon

from .errors import NoCanopyError
from .raster import Raster
from .segment_params import SegmentParams




@dataclass(frozen=True, eq=False)
class Crown:
    """One detected tree (or clump): `outline` (n, 2) in pixel-edge coordinates (col,
    row; pixel (c, r) spans [c, c+1) x [r, r+1)), the raw contour (k, 2) it came from,
    its `height` (m, the CHM maximum inside the outline) and the `peak` pixel (col, row)
    where that maximum lies."""

    outline: np.ndarray
    contour: np.ndarray
    height: float
    peak: tuple[int, int]


@dataclass(frozen=True, eq=False)
class Segmentation:
    """The crowns plus the intermediate images of Fig. 4.2 (c): the filtered CHM (m,
    after blur and the morphological step) and the binary occlusion map (0 / 255)."""

    crowns: tuple[Crown, ...]
    filtered: np.ndarray
    binary: np.ndarray
    params: SegmentParams


def segment(chm: Raster, params: SegmentParams = SegmentParams()) -> Segmentation:
    """Sec. 4.1.1: Gaussian blur, morphological filtering, adaptive Gaussian threshold,
    external contours; per contour its bounding box or its RDP-simplified outline, the
    top from the maximum height inside, then the height and area filters.

    The seed calls the morphological step "closing (erosion followed by dilation) to
    remove noise and create separation between nearby trees": erosion then dilation is
    an opening in OpenCV's terms, and it is that operation, the one that separates
    crowns, that is applied here with a `close` x `close` elliptic kernel."""
    params.check()
    heights = chm.values
    top = float(heights.max())
    if top < params.min_height:
        raise NoCanopyError(f"no canopy reaches --min-height {params.min_height:g} m (the "
                            f"CHM's highest cell is {top:.2f} m): the area is all ground")
    image = heights.astype(np.float32)
    blurred = cv2.GaussianBlur(image, (params.blur, params.blur), 0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.close, params.close))
    filtered = cv2.morphologyEx(blurred, cv2.MORPH_OPEN, kernel)
    # cv2.adaptiveThreshold's Gaussian mode, on heights in metres instead of 8-bit grey
    # levels so that `c` means the same on every CHM
    local_mean = cv2.GaussianBlur(filtered, (params.block, params.block), 0,
                                  borderType=cv2.BORDER_REPLICATE)
    binary = ((filtered > local_mean - params.c) & (filtered >= params.min_height)).astype(np.uint8) * 255
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    px_w, px_h = chm.pixel_m
    crowns = []
    for contour in contours:
        if _pixel_area(contour) * px_w * px_h < params.min_area:
            continue
        crown = _crown(contour[:, 0, :], heights, params, px_w)
        if crown is not None and crown.height >= params.min_height:
            crowns.append(crown)
    return Segmentation(tuple(crowns), filtered, binary, params)


def _crown(contour: np.ndarray, heights: np.ndarray, params: SegmentParams,
           pixel_m: float) -> Crown | None:
    points = contour.reshape(-1, 1, 2)
    col, row, w, h = cv2.boundingRect(points)
    window = heights[row:row + h, col:col + w]
    if params.shape == "box":
        outline = np.array([[col, row + h], [col + w, row + h], [col + w, row], [col, row]], float)
    else:
        mask = np.zeros((h, w), np.uint8)
        cv2.drawContours(mask, [points], -1, 1, thickness=cv2.FILLED, offset=(-col, -row))
        window = np.where(mask > 0, window, 0.0)
        simplified = cv2.approxPolyDP(points.astype(np.float32), params.rdp / pixel_m, True)[:, 0, :]
        if len(simplified) < 3:
            return None
        # the contour runs through boundary pixel centres: grow it half a pixel so the
        # outline covers those pixels, as the box does (RDP may cross itself: repair)
        grown = make_valid(Polygon(simplified + 0.5)).buffer(0.5, join_style="mitre", mitre_limit=2.0)
        parts = [g for g in getattr(grown, "geoms", [grown]) if isinstance(g, Polygon) and not g.is_empty]
        if not parts:
            return None
        outline = np.asarray(max(parts, key=lambda g: g.area).exterior.coords)[:-1]
    r, c = np.unravel_index(int(np.argmax(window)), window.shape)
    return Crown(outline, contour, float(window[r, c]), (col + int(c), row + int(r)))


def _pixel_area(contour: np.ndarray) -> float:
    """Pixels inside a contour traced through boundary pixel centres: its polygon area
    plus the half-pixel band along its length plus the corners' quarter pixels."""
    points = contour.reshape(-1, 1, 2)
    return cv2.contourArea(points) + cv2.arcLength(points, True) / 2.0 + 1.0
