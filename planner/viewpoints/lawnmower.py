"""Lawnmower baselines LAWN30 / LAWN70 (Sec. 4.2): parallel transects at one altitude.

The pattern follows QGroundControl's survey: straight transects at a grid angle,
spaced by the camera footprint times (1 - side overlap), clipped to the area's
polygon, every other transect flown in reverse (boustrophedon) so each turnaround is
the short hop to the neighbouring transect's near end, and each transect optionally
extended past both ends by a turnaround distance.

The footprint is that of the conic FOV model of Sec. 3.1.1 on flat ground: a disc of
diameter 2 z tan(alpha / 2) below a viewpoint at height z.
"""
from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Polygon

from ..constraints import Constraints
from ..geometry.proxy import ProxyError, ProxyMap
from ..plan import ViewpointPlan

LAWN_OVERLAPS = {"lawn30": 0.3, "lawn70": 0.7}


# Two waypoints a transect: PX4 holds 2,000 mission items on a flight controller.
MAX_TRANSECTS = 1_000


def footprint_width(altitude: float, alpha_deg: float) -> float:
    """Ground footprint diameter (m) of the conic FOV at `altitude` (m above ground)."""
    return 2.0 * altitude * math.tan(math.radians(alpha_deg) / 2.0)


def plan_lawnmower(proxy: ProxyMap, constraints: Constraints, *, overlap: float,
                   angle_deg: float = 0.0, altitude: float | None = None,
                   turnaround_m: float = 0.0) -> ViewpointPlan:
    """Transect waypoints over `proxy.boundary`, already in flying order.

    altitude: constant flight height above ground, default `constraints.z_min` (the
    seed's lawnmowers fly one fixed altitude per FOV whatever the altitude window,
    Table 4.1). overlap: side overlap fraction in [0, 1). angle_deg: transect heading
    clockwise from north (0 = north-south transects stepping west to east, as in
    QGroundControl's grid angle). turnaround_m: extension of each transect past the
    boundary at both ends (QGroundControl's turnaround distance). stats record the
    altitude, footprint, spacing and the number of transect segments flown.
    """
    if not 0.0 <= overlap < 1.0:
        raise ProxyError(f"overlap must lie in [0, 1), got {overlap}")
    z = constraints.z_min if altitude is None else float(altitude)
    if not (math.isfinite(z) and z > 0):
        raise ProxyError(f"lawnmower altitude must be a positive number of metres, got {z}")
    if not (math.isfinite(angle_deg) and math.isfinite(turnaround_m) and turnaround_m >= 0):
        raise ProxyError("transect angle must be finite and turnaround distance non-negative")
    footprint = footprint_width(z, constraints.alpha_deg)
    spacing = footprint * (1.0 - overlap)
    transects = _transects(Polygon(proxy.boundary), spacing, angle_deg, turnaround_m)
    xy = np.array([p for t in transects for p in t], dtype=float).reshape(-1, 2)
    points = np.column_stack([xy, np.full(len(xy), z)])
    # QGroundControl triggers the camera by distance on every transect; front overlap
    # equal to the side overlap (its default) gives one trigger per `spacing`.
    shots = np.vstack([_triggers(np.asarray(t, dtype=float), spacing) for t in transects]) if transects \
        else np.zeros((0, 2))
    camera_points = np.column_stack([shots, np.full(len(shots), z)])
    # Table 4.1's names: LAWN30, LAWN70 (LAWN<percent> for other overlaps).
    name = next((k.upper() for k, v in LAWN_OVERLAPS.items() if math.isclose(v, overlap)),
                f"LAWN{overlap * 100:g}")
    return ViewpointPlan(
        algorithm=name, points=points, ordered=True, method="transects", camera_points=camera_points,
        stats={"altitude_m": z, "footprint_m": footprint, "spacing_m": spacing, "overlap": overlap,
               "angle_deg": angle_deg, "transects": len(transects), "turnaround_m": turnaround_m,
               "camera_triggers": len(camera_points)})


def _triggers(segment: np.ndarray, spacing: float) -> np.ndarray:
    """Camera trigger positions every `spacing` metres along a transect, both ends included."""
    length = float(np.linalg.norm(segment[1] - segment[0]))
    count = max(1, math.ceil(length / spacing))
    return segment[0] + np.linspace(0.0, 1.0, count + 1)[:, None] * (segment[1] - segment[0])


def _transects(area: Polygon, spacing: float, angle_deg: float, turnaround_m: float) -> list[list]:
    """Clipped transect segments as [entry, exit] point lists, in boustrophedon order."""
    theta = math.radians(angle_deg)
    along = np.array([math.sin(theta), math.cos(theta)])   # flying direction of transect 0
    across = np.array([along[1], -along[0]])               # steps to the next transect
    corners = np.asarray(area.exterior.coords)
    a, c = corners @ along, corners @ across
    # Lines centred on the area's extent across the transects: every point lies within
    # half a spacing of a transect and both margins are equal.
    count = max(1, math.ceil((c.max() - c.min()) / spacing))
    if count > MAX_TRANSECTS:
        raise ProxyError(f"transect spacing {spacing:.3g} m gives {count:,} transects across the area: more "
                         f"waypoints than an autopilot holds ({MAX_TRANSECTS:,} transects, 2 waypoints each); "
                         "widen the field of view, fly higher or lower the overlap")
    first = (c.min() + c.max()) / 2.0 - (count - 1) * spacing / 2.0
    reach = (a.min() - 1.0, a.max() + 1.0)
    result = []
    for k in range(count):
        offset = first + k * spacing
        line = LineString([offset * across + reach[0] * along, offset * across + reach[1] * along])
        pieces = [s if (s[1] - s[0]) @ along >= 0 else s[::-1] for s in _segments(line.intersection(area))]
        pieces.sort(key=lambda s: s[0] @ along)
        if k % 2:   # fly every other transect backwards
            pieces = [s[::-1] for s in reversed(pieces)]
        for start, end in pieces:
            direction = (end - start) / max(np.linalg.norm(end - start), 1e-12)
            result.append([start - turnaround_m * direction, end + turnaround_m * direction])
    return result


def _segments(geometry) -> list[np.ndarray]:
    """The line pieces of a clip result, each as a (2, 2) array ordered along the line."""
    parts = getattr(geometry, "geoms", [geometry])
    pieces = []
    for part in parts:
        if isinstance(part, LineString) and part.length > 1e-9:
            coords = np.asarray(part.coords)
            pieces.append(np.array([coords[0], coords[-1]]))
    return pieces
