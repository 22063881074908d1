"""The terrain under a map: ground altitude AMSL on a regular grid in the local frame.

Without one a map has the seed's flat ground (Sec. 3.1.1) at origin.ground_amsl_m.
With one, every local z is a height above the terrain directly below (x, y): mission
altitudes AMSL are terrain(x, y) + z, and the ceiling is checked against the terrain
under every leg. Heights between grid nodes are bilinear; outside the grid the edge
nodes' values are held (a launch point beyond the area stands on the nearest edge).
Pure functions over one frozen dataclass.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProxyError

# Ranges of the numbers a terrain holds (docs/map-format.md): the ground between the
# Dead Sea shore and Everest's summit, as origin.ground_amsl_m; nodes a map file of
# 1 GiB can hold with room to spare.
AMSL_RANGE_M = (-500.0, 9_000.0)
CELL_RANGE_M = (0.01, 1_000.0)
MAX_NODES = 4_000_000
# Where the terrain at the origin may differ from origin.ground_amsl_m: the two say
# the same thing, and a map whose two grounds disagree by more is inconsistent.
ORIGIN_TOLERANCE_M = 1.0


@dataclass(frozen=True, eq=False)
class Terrain:
    """Ground altitude (m AMSL) at the grid nodes: `heights_amsl[r, c]` stands at local
    x = x0 + c * cell_m (east), y = y0 + r * cell_m (north); row 0 is the southern one."""

    x0: float
    y0: float
    cell_m: float
    heights_amsl: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights_amsl.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the nodes, local metres."""
        rows, cols = self.shape
        return self.x0, self.y0, self.x0 + (cols - 1) * self.cell_m, self.y0 + (rows - 1) * self.cell_m

    @property
    def relief_m(self) -> float:
        return float(np.ptp(self.heights_amsl))


def check_terrain(terrain: Terrain, where: str = "terrain") -> Terrain:
    """`terrain` if its numbers are finite, in range and sized consistently; ProxyError
    naming the field (`terrain.cell_m`, `terrain.heights_amsl_m[3][4]`) otherwise."""
    for name, value in (("x0_m", terrain.x0), ("y0_m", terrain.y0), ("cell_m", terrain.cell_m)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ProxyError(f"{where}.{name}: expected a finite number, got {value!r}")
    low, high = CELL_RANGE_M
    if not low <= terrain.cell_m <= high:
        raise ProxyError(f"{where}.cell_m: {terrain.cell_m:g} is outside {low:g}..{high:g}")
    heights = np.asarray(terrain.heights_amsl)
    if heights.ndim != 2 or min(heights.shape) < 2:
        raise ProxyError(f"{where}.heights_amsl_m: need at least 2 rows of at least 2 nodes, got shape "
                         f"{heights.shape}")
    if heights.size > MAX_NODES:
        raise ProxyError(f"{where}.heights_amsl_m: {heights.size:,} nodes, more than {MAX_NODES:,}")
    low, high = AMSL_RANGE_M
    bad = ~(np.isfinite(heights) & (heights >= low) & (heights <= high))
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise ProxyError(f"{where}.heights_amsl_m[{r}][{c}]: {heights[r, c]:g} m is outside {low:g}..{high:g} m AMSL")
    return terrain


def height_at(terrain: Terrain, xy) -> np.ndarray:
    """(n,) bilinear ground altitude AMSL at the local points `xy` (n, 2)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    rows, cols = terrain.shape
    u = np.clip((xy[:, 0] - terrain.x0) / terrain.cell_m, 0.0, cols - 1)
    v = np.clip((xy[:, 1] - terrain.y0) / terrain.cell_m, 0.0, rows - 1)
    c0 = np.minimum(u.astype(np.int64), cols - 2)
    r0 = np.minimum(v.astype(np.int64), rows - 2)
    fu, fv = u - c0, v - r0
    h = terrain.heights_amsl
    south = h[r0, c0] * (1 - fu) + h[r0, c0 + 1] * fu
    north = h[r0 + 1, c0] * (1 - fu) + h[r0 + 1, c0 + 1] * fu
    return south * (1 - fv) + north * fv


def ground_amsl(terrain: Terrain | None, flat_amsl: float, xy) -> np.ndarray:
    """(n,) ground altitude AMSL at local `xy`: the terrain's, or `flat_amsl` everywhere."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    return np.full(len(xy), float(flat_amsl)) if terrain is None else height_at(terrain, xy)


def leg_samples(terrain: Terrain, a, b) -> np.ndarray:
    """(k,) fractions 0..1 along the straight leg from `a` to `b` (xy first), spaced at
    most half a cell apart in xy, both ends included: dense enough that no node's
    rise between two samples goes unseen."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.hypot(*(b[:2] - a[:2])))
    return np.linspace(0.0, 1.0, max(2, math.ceil(2 * length / terrain.cell_m) + 1))


def highest_ground_along(terrain: Terrain, a, b) -> tuple[float, np.ndarray]:
    """(highest ground altitude AMSL, its local xy) under the straight leg a -> b."""
    a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    t = leg_samples(terrain, a, b)
    xy = a + t[:, None] * (b - a)
    h = height_at(terrain, xy)
    k = int(np.argmax(h))
    return float(h[k]), xy[k]


def agl_along(terrain: Terrain, a_amsl, b_amsl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The leg from `a_amsl` to `b_amsl` (local x, y and altitude AMSL), flown straight:
    (fractions along it, local xy (k, 2), height above the terrain there (k,))."""
    a, b = np.asarray(a_amsl, float), np.asarray(b_amsl, float)
    t = leg_samples(terrain, a, b)
    points = a + t[:, None] * (b - a)
    return t, points[:, :2], points[:, 2] - height_at(terrain, points[:, :2])


def check_terrain_fits(terrain: Terrain, boundary, ground_at_origin_amsl: float, where: str = "terrain") -> Terrain:
    """`terrain` if its grid covers the map's `boundary` ((m, 2) local) and its height at
    the origin (0, 0) agrees with the origin's ground altitude within
    ORIGIN_TOLERANCE_M; ProxyError naming the field otherwise."""
    check_terrain(terrain, where)
    xmin, ymin, xmax, ymax = terrain.extent
    bxy = np.asarray(boundary, float)[:, :2]
    slack = 1e-6 * max(1.0, float(np.abs(bxy).max(initial=0.0)))
    (bx0, by0), (bx1, by1) = bxy.min(axis=0), bxy.max(axis=0)
    if bx0 < xmin - slack or by0 < ymin - slack or bx1 > xmax + slack or by1 > ymax + slack:
        raise ProxyError(f"{where}: the grid (x {xmin:g}..{xmax:g}, y {ymin:g}..{ymax:g} m) does not cover the "
                         f"boundary (x {bx0:g}..{bx1:g}, y {by0:g}..{by1:g} m)")
    at_origin = float(height_at(terrain, [[0.0, 0.0]])[0])
    if abs(at_origin - ground_at_origin_amsl) > ORIGIN_TOLERANCE_M:
        raise ProxyError(f"{where}: the terrain at the origin (0, 0) is {at_origin:.2f} m AMSL but "
                         f"origin.ground_amsl_m is {ground_at_origin_amsl:g} m (they must agree within "
                         f"{ORIGIN_TOLERANCE_M:g} m)")
    return terrain


def follow_terrain(terrain: Terrain, points, tolerance_m: float = 0.5,
                   ceiling_agl: float = math.inf, home_xy=None) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints that keep a straight flight within `tolerance_m` of the heights the
    planner meant. `points` (k, 3) are local x, y and heights above the terrain, flown
    in order; an autopilot flies each leg straight in altitude AMSL, so over a ridge
    the aircraft sinks towards the ground and over a valley rises away from it. Where
    a leg's height above the terrain strays more than `tolerance_m` from the straight
    line between its ends' heights, or rises above `ceiling_agl` between them, a
    waypoint is put at the worst place, on that line, and both halves are looked at
    again. With `home_xy`, an RTL's return (straight from the last point to above
    home_xy, at the last point's altitude AMSL) is checked too: where it would sink more
    than `tolerance_m` below the last point's height above the terrain or rise above
    `ceiling_agl`, it is flown as waypoints instead (split as above, ending above
    home_xy at the last point's height), so that the autopilot's own return is a
    descent there. Returns (the (m, 3) waypoints, (m,) True where a waypoint was added)."""
    points = np.asarray(points, float).reshape(-1, 3)
    out, added = list(points[:1]), [False] * min(1, len(points))
    for a, b in zip(points[:-1], points[1:]):
        extra = _split(terrain, a, b, tolerance_m, ceiling_agl)
        out += [*extra, b]
        added += [True] * len(extra) + [False]
    if home_xy is not None and len(points):
        last = points[-1]
        home = np.array([*np.asarray(home_xy, float)[:2], last[2]])
        amsl = float(height_at(terrain, [last[:2]])[0]) + last[2]   # the autopilot's return holds it
        _, _, agl = agl_along(terrain, [*last[:2], amsl], [*home[:2], amsl])
        # Higher than planned is safe (a path raised vertically is never nearer a polyhedron,
        # planner/mission/saferoute.py); lower, or above the ceiling, is not.
        if agl.min() < last[2] - tolerance_m or agl.max() > ceiling_agl + 1e-6:
            extra = _split(terrain, last, home, tolerance_m, ceiling_agl)
            out += [*extra, home]
            added += [True] * (len(extra) + 1)
    return np.array(out, float).reshape(-1, 3), np.array(added, bool)


def carried(values, added: np.ndarray, fill) -> np.ndarray:
    """Per-point `values` of the points given to follow_terrain, spread over its output:
    `fill` at the waypoints it added (e.g. each waypoint's viewpoint index, -1 at the
    added ones)."""
    out = np.full(len(added), fill, dtype=np.asarray(values).dtype)
    out[~np.asarray(added, bool)] = values
    return out


def _split(terrain: Terrain, a: np.ndarray, b: np.ndarray, tolerance_m: float, ceiling_agl: float,
           depth: int = 0) -> list[np.ndarray]:
    """The points to add strictly between a and b (heights above the terrain), in order."""
    ga, gb = height_at(terrain, [a[:2], b[:2]])
    t, xy, agl = agl_along(terrain, [*a[:2], ga + a[2]], [*b[:2], gb + b[2]])
    planned = a[2] + t * (b[2] - a[2])
    over = agl[1:-1] - ceiling_agl
    if len(over) and over.max() > 1e-6:   # above the ceiling between the ends: there first
        k = 1 + int(np.argmax(over))
    else:
        k = int(np.argmax(np.abs(agl - planned)))
        if abs(agl[k] - planned[k]) <= tolerance_m:
            return []
    if depth > 30 or len(t) <= 2:
        return []
    middle = np.array([*xy[k], planned[k]])
    return [*_split(terrain, a, middle, tolerance_m, ceiling_agl, depth + 1), middle,
            *_split(terrain, middle, b, tolerance_m, ceiling_agl, depth + 1)]
