"""Validation of geometric proxies and planning constraints (Sec. 3.1.1, 3.2).

Every planner assumes the terrain model of Sec. 3.1.1: a simple boundary polygon,
pairwise disjoint polyhedra strictly inside it, each a bottom polygon on the flat
ground and a planar top polygon of the same vertex count whose xy projection lies
inside the bottom. A map that breaks any of this would make the triangulation or the
coverage guarantee silently wrong, so it is rejected here with a message that names
the polyhedron (index and name) or the parameter at fault.

Clockwise input is not an error: polygons are returned counter-clockwise.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely
from shapely.geometry import LinearRing, Polygon

from ..constraints import Constraints
from .proxy import Polyhedron, ProxyError, ProxyMap
from .rings import counter_clockwise, signed_area2

# A flat-ground tolerance (Eq. 3.1) beyond this is no flat ground at all.
MAX_EPSILON_M = 1000.0
# Lengths below this (m) count as zero: vertices closer than a millimetre are duplicates.
_TOL = 1e-3


def polyhedron_label(index: int, poly: Polyhedron) -> str:
    """How error messages name a polyhedron: `polyhedron 3 ('oak')`."""
    return f"polyhedron {index} ({poly.name!r})" if poly.name else f"polyhedron {index}"


def validate_map(proxy: ProxyMap) -> ProxyMap:
    """Return `proxy` if it satisfies the terrain model of Sec. 3.1.1 (the very object
    when nothing needed normalising, else a copy with counter-clockwise polygons);
    raise ProxyError naming the polyhedron or field at fault otherwise."""
    _check_origin(proxy)
    if not (isinstance(proxy.epsilon, (int, float)) and math.isfinite(proxy.epsilon)
            and 0 <= proxy.epsilon <= MAX_EPSILON_M):
        raise ProxyError(f"epsilon must be a number of metres within 0..{MAX_EPSILON_M:g}, got {proxy.epsilon!r}")
    boundary = counter_clockwise(_simple_ring(proxy.boundary, "boundary", dims=2))
    area = Polygon(boundary)
    polyhedra = tuple(_checked_polyhedron(i, p, proxy.epsilon) for i, p in enumerate(proxy.polyhedra))
    bottoms = [Polygon(p.bottom[:, :2]) for p in polyhedra]
    for i, (poly, bottom) in enumerate(zip(polyhedra, bottoms)):
        if not area.contains(bottom):
            raise ProxyError(f"{polyhedron_label(i, poly)} is not inside the boundary")
        if bottom.intersects(area.exterior):
            raise ProxyError(f"{polyhedron_label(i, poly)} touches the boundary; "
                             "polyhedra must lie strictly inside it")
    _check_disjoint(polyhedra, bottoms)
    zones = tuple(_checked_zone(i, z) for i, z in enumerate(proxy.no_fly))
    unchanged = np.array_equal(boundary, proxy.boundary) and all(
        a is b for a, b in zip(polyhedra, proxy.polyhedra)) and all(a is b for a, b in zip(zones, proxy.no_fly))
    if unchanged:
        return proxy
    return dataclasses.replace(proxy, boundary=boundary, polyhedra=polyhedra, no_fly=zones)


def _checked_zone(i: int, zone):
    """A no-fly zone whose outline is a simple polygon, counter-clockwise."""
    ring = counter_clockwise(_simple_ring(zone.ring, f"no_fly[{i}] ({zone.name!r})", dims=2))
    return zone if np.array_equal(ring, zone.ring) else dataclasses.replace(zone, ring=ring)


def validate_constraints(constraints: Constraints, proxy: ProxyMap | None = None, *,
                         algorithm: str | None = None) -> Constraints:
    """Return `constraints` if usable, else raise ProxyError naming the parameter.

    With a `proxy` and algorithm "vwsga+", also require d_hat > 0 (Eq. 3.3): the
    altitude window must leave room above the tallest polyhedron plus z_sm."""
    c = constraints
    for name in ("alpha_deg", "z_min", "z_max", "z_sm", "ceiling_agl", "clearance"):
        value = getattr(c, name)
        finite = name != "ceiling_agl"   # an infinite ceiling means "no ceiling"
        if (isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value)
                or (finite and math.isinf(value))):
            raise ProxyError(f"{name} must be a {'finite ' if finite else ''}number, got {value!r}")
    if not 0.0 < c.alpha_deg < 180.0:
        raise ProxyError(f"alpha_deg (field of view) must lie in (0, 180) degrees, got {c.alpha_deg}")
    if c.z_min < 0:
        raise ProxyError(f"z_min must not be negative, got {c.z_min}")
    if c.z_max <= c.z_min:
        raise ProxyError(f"z_max ({c.z_max} m) must be greater than z_min ({c.z_min} m)")
    if c.z_sm < 0:
        raise ProxyError(f"z_sm (vertical safety margin) must not be negative, got {c.z_sm}")
    if c.clearance < 0:
        raise ProxyError(f"clearance (distance kept from every polyhedron) must not be negative, got {c.clearance}")
    if c.ceiling_agl <= 0:
        raise ProxyError(f"ceiling_agl must be positive, got {c.ceiling_agl}")
    if proxy is not None and algorithm == "vwsga+":
        d_hat = c.d_hat(proxy.z_top)
        if d_hat <= 0:
            raise ProxyError(
                f"z_max ({c.z_max} m) leaves no room above the tallest polyhedron "
                f"(z_P = {proxy.z_top:g} m) plus z_sm ({c.z_sm} m): d_hat = {d_hat:.3g} m <= 0 (Eq. 3.3); "
                f"raise z_max above {proxy.z_top + c.z_sm:g} m")
    return c


def _check_origin(proxy: ProxyMap) -> None:
    o = proxy.origin
    fields = {"origin.lat_deg": (o.lat_deg, 90.0), "origin.lon_deg": (o.lon_deg, 180.0),
              "origin.ground_amsl_m": (o.ground_amsl_m, math.inf)}
    for name, (value, limit) in fields.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and abs(value) <= limit):
            raise ProxyError(f"{name} must be a finite number within +-{limit:g}, got {value!r}")


def _as_points(points, what: str, dims: int) -> np.ndarray:
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProxyError(f"{what}: not an array of numbers ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != dims:
        raise ProxyError(f"{what}: expected an (n, {dims}) array of vertices, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ProxyError(f"{what}: vertex {bad} is not finite ({arr[bad].tolist()})")
    return arr


def _simple_ring(points, what: str, dims: int) -> np.ndarray:
    """A simple, non-degenerate polygon's vertices (no repeated closing vertex)."""
    arr = _as_points(points, what, dims)
    if len(arr) > 3 and (np.abs(arr[0, :2] - arr[-1, :2]) <= _TOL + 1e-5 * np.abs(arr[-1, :2])).all():
        raise ProxyError(f"{what}: the last vertex repeats the first; list each vertex once")   # np.allclose's rule
    if len(arr) < 3:
        raise ProxyError(f"{what}: a polygon needs at least 3 vertices, got {len(arr)}")
    xy = arr[:, :2]
    step = xy[(np.arange(len(xy)) + 1) % len(xy)] - xy
    gaps = np.sqrt(step[:, 0] ** 2 + step[:, 1] ** 2)
    if (gaps < _TOL).any():
        i = int(np.argmax(gaps < _TOL))
        raise ProxyError(f"{what}: vertices {i} and {(i + 1) % len(xy)} coincide (degenerate edge)")
    if _least_spread(xy) <= _TOL:
        raise ProxyError(f"{what}: the polygon has no area (its vertices are collinear)")
    ring = LinearRing(xy)
    if not ring.is_simple:
        raise ProxyError(f"{what}: the polygon intersects itself")
    return arr


def _least_spread(xy: np.ndarray) -> float:
    """The smaller singular value of the centred (n, 2) points (matrix rank < 2 when it is
    within the tolerance), from the 2 x 2 scatter matrix's smaller eigenvalue."""
    c = xy - xy.mean(axis=0)
    a, b, d = float(c[:, 0] @ c[:, 0]), float(c[:, 0] @ c[:, 1]), float(c[:, 1] @ c[:, 1])
    return math.sqrt(max(0.0, (a + d) / 2 - math.hypot((a - d) / 2, b)))


def _checked_polyhedron(index: int, poly: Polyhedron, epsilon: float) -> Polyhedron:
    label = polyhedron_label(index, poly)
    bottom = _simple_ring(poly.bottom, f"{label} bottom", dims=3)
    top = _simple_ring(poly.top, f"{label} top", dims=3)
    if len(bottom) != len(top):
        raise ProxyError(f"{label}: bottom has {len(bottom)} vertices but top has {len(top)}; "
                         "they must be equal (quadrilateral side faces)")
    if (signed_area2(bottom) > 0) != (signed_area2(top) > 0):
        raise ProxyError(f"{label}: top vertices run the other way round from the bottom's; "
                         "top vertex i must stand above bottom vertex i")
    off_ground = np.abs(bottom[:, 2]) > max(epsilon, _TOL)
    if off_ground.any():
        i = int(np.argmax(off_ground))
        raise ProxyError(f"{label}: bottom vertex {i} is at z = {bottom[i, 2]:g} m, off the flat ground "
                         f"(|z| must not exceed epsilon = {epsilon:g} m)")
    low = top[:, 2] <= bottom[:, 2] + _TOL
    if low.any():
        i = int(np.argmax(low))
        raise ProxyError(f"{label}: top vertex {i} (z = {top[i, 2]:g} m) is not above bottom vertex {i}")
    _check_planar(top, f"{label} top")
    if not Polygon(bottom[:, :2]).buffer(_TOL).contains(Polygon(top[:, :2])):
        raise ProxyError(f"{label}: the top face's xy projection leaves the bottom face")
    if signed_area2(bottom) > 0:
        return poly
    return dataclasses.replace(poly, bottom=bottom[::-1].copy(), top=top[::-1].copy())


def _check_planar(points: np.ndarray, what: str) -> None:
    """Sec. 3.1.1: top vertices must lie on one plane (any tilt is allowed)."""
    centred = points - points.mean(axis=0)
    normal = np.linalg.svd(centred)[2][-1]
    distance = np.abs(centred @ normal)
    if distance.max() > _TOL:
        i = int(np.argmax(distance))
        raise ProxyError(f"{what}: the face is not planar (vertex {i} is {distance[i]:.3g} m off its plane)")


def _check_disjoint(polyhedra: tuple[Polyhedron, ...], bottoms: list[Polygon]) -> None:
    if not bottoms:
        return
    tree = shapely.STRtree(bottoms)
    pairs = tree.query(bottoms, predicate="intersects")
    for i, j in sorted(zip(*pairs)):
        if i < j:
            raise ProxyError(f"{polyhedron_label(i, polyhedra[i])} and {polyhedron_label(j, polyhedra[j])} "
                             "overlap or touch; polyhedra must be disjoint")
