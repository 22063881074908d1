"""The flown path of a mission and its repair until every leg keeps the clearance
margin from every polyhedron (or a refusal that names the leg).

The path a multirotor flies from a Mission (planner/mission/missionbuild.py, Sec. 4.1.3): a
vertical climb at the launch point to the takeoff altitude, a straight 3D leg to each
waypoint in turn, then either RTL — straight back to above the launch point at the last
altitude and a vertical descent there — or a vertical landing at the last waypoint.
An autopilot whose RTL first climbs to its own return altitude (PX4 RTL_RETURN_ALT,
ArduPilot RTL_ALT) flies the same return higher up; for polyhedra whose horizontal
sections shrink upwards (every frustum whose top lies over its bottom, Sec. 3.1.1) a
path raised vertically is never nearer to them, so the check below holds for it too.

Repairs, in order, each re-checked:
- the launch point: a climb or descent there closer than the margin is refused — it
  is where the operator stands, not something to move behind their back;
- a waypoint closer than the margin is raised to the lowest altitude that clears
  (raising a viewpoint only widens its FOV cone, Eq. 3.1);
- a leg closer than the margin is flown over the polyhedra it passes: a transit
  waypoint above its start and one above its end at the highest such polyhedron's top
  plus the margin (the takeoff altitude rises instead when the leg starts at the
  takeoff point; the RTL return gets one above the last waypoint);
- a leg whose climb-over would need more than `cap` flies round the polyhedra instead:
  transit waypoints on the shortest way inside the geofence that keeps the margin
  horizontally from every polyhedron it is too low to pass over (planner/route/detour.py).
  The climb-over stays the first choice where it fits: it keeps the leg's track over
  the ground (its view and its place in the fence unchanged) and adds two waypoints
  at most, while a detour lengthens the leg and runs along the margin's edge;
- a landing descent closer than the margin ("land") moves to the nearest spot inside
  the boundary that is clear, one transit waypoint there at the last altitude.
Every altitude stays at or below `cap` (the ceiling, and z_max for VWSGA+ and
VWSGA-capped); a repair that would need more (and, for a leg, has no detour) is
refused with the altitude it needs.

Before all of these, every leg is kept inside the geofence (the polygon the mission
carries, planner/mission/missionbuild.py fence_polygon): a waypoint leg or RTL return that
leaves it — across a concave notch, or from a launch point out in its corridor — is
replaced by the shortest way round inside the area where there is one (the fence's
buffer is then left for the autopilot's errors), else inside the fence shrunk by
FENCE_INSET_M: transit waypoints at altitudes along the leg; for the return, at its
altitude, so that the autopilot's straight return from the last of them is inside.
Climbing never helps there. Where no way through exists the leg is refused, naming
it and what closes it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..geometry.clearance import ClearanceReport, nearest_clear_xy, path_clearance, point_clearance, solids_of
from ..route.detour import (FENCE_INSET_M, farthest_outside, free_space, inner_fence, lift, obstacles, shortest_path,
                            without_spikes)
from ..geometry.proxy import ProxyMap
from ..geometry.validation import polyhedron_label
from ..route.nofly import ZONE_MARGIN_M, zone_crossed, zone_union
from .missionbuild import fence_polygon
from .missionfile import MissionError

MAX_ROUNDS = 8
_TOL = 1e-6
_FENCE_TOL = 1e-3   # a leg this close outside the fence is on it (check_mission's tolerance)


@dataclass(frozen=True, eq=False)
class FlightPath:
    """launch_xy (2,), takeoff_alt (m AGL), waypoints (k, 3) local, source (k,) index
    of each waypoint's viewpoint in the plan (-1 for a transit waypoint added for
    clearance), end "rtl" or "land"; repairs: what was changed, in words; detour_m: the
    length each lateral detour added."""

    launch_xy: np.ndarray
    takeoff_alt: float
    waypoints: np.ndarray
    source: np.ndarray
    end: str = "rtl"
    repairs: tuple[str, ...] = field(default_factory=tuple)
    detour_m: tuple[float, ...] = field(default_factory=tuple)
    # The mission's cruise speed: each leg's clearance is measured as PX4 flies it at that
    # speed (planner.geometry.clearance.as_flown: a descent reaches its lower end's height early).
    cruise_ms: float = 5.0

    @property
    def k(self) -> int:
        return len(self.waypoints)

    def vertices(self) -> np.ndarray:
        """The flown polyline: launch, takeoff point, waypoints, then RTL's point above
        the launch and the launch, or the landing point below the last waypoint."""
        lx, ly = map(float, self.launch_xy)
        ground = np.array([lx, ly, 0.0])
        path = [ground, np.array([lx, ly, self.takeoff_alt]), *self.waypoints]
        last = path[-1]
        if self.end == "rtl":
            path += [np.array([lx, ly, last[2]]), ground]
        else:
            path.append(np.array([last[0], last[1], 0.0]))
        return np.array(path, dtype=float)

    def clearance(self, proxy: ProxyMap, horizon: float) -> ClearanceReport:
        """The clearance of every leg of the path as flown (as_flown), per planned leg."""
        return path_clearance(self.vertices(), proxy, horizon=horizon, flown_at_ms=self.cruise_ms)

    def leg_kind(self, leg: int) -> str:
        """"climb", "waypoint" (ends at waypoint leg - 1), "return", "descent" (RTL at
        the launch point) or "landing"."""
        if leg == 0:
            return "climb"
        if leg <= self.k:
            return "waypoint"
        if self.end == "rtl":
            return "return" if leg == self.k + 1 else "descent"
        return "landing"

    def leg_name(self, leg: int) -> str:
        kind, (lx, ly) = self.leg_kind(leg), self.launch_xy
        last = f"waypoint {self.k}" if self.k else "the takeoff point"
        if kind == "climb":
            return f"the takeoff climb at the launch point ({lx:.2f}, {ly:.2f})"
        if kind == "waypoint":
            return ("the leg from the takeoff point to " + self._waypoint(0) if leg == 1
                    else f"the leg from {self._waypoint(leg - 2)} to {self._waypoint(leg - 1)}")
        if kind == "return":
            return f"the RTL return from {self._waypoint(self.k - 1) if self.k else last} to above the launch point"
        if kind == "descent":
            return f"the RTL descent at the launch point ({lx:.2f}, {ly:.2f})"
        return f"the landing descent at {self._waypoint(self.k - 1) if self.k else last}"

    def _waypoint(self, i: int) -> str:
        x, y, z = self.waypoints[i]
        return f"waypoint {i + 1} ({x:.2f}, {y:.2f}, {z:.2f} m AGL)"


def clearance_summary(path: FlightPath, report: ClearanceReport, proxy: ProxyMap, margin: float,
                      fence: np.ndarray | None = None) -> dict:
    """What the plan's metadata and summaries say about clearance and the fence (JSON
    values): outside_fence_m / outside_area_m are the farthest any leg gets outside the
    geofence (`fence`, default the mission's) and outside the area's boundary (where a
    launch point outside the area counts)."""
    finite = math.isfinite(report.min_m)
    fence = fence_polygon(proxy, tuple(path.launch_xy)) if fence is None else fence
    xy = path.vertices()[:, :2]
    return {
        "margin_m": float(margin),
        "min_m": float(report.min_m) if finite else None,
        "leg": None if report.leg is None else path.leg_name(report.leg),
        "polyhedron": None if report.polyhedron is None
        else polyhedron_label(report.polyhedron, proxy.polyhedra[report.polyhedron]),
        "repairs": list(path.repairs),
        "transit_waypoints": [int(i) for i in np.flatnonzero(path.source < 0)],
        "outside_fence_m": farthest_outside(Polygon(np.asarray(fence, float)[:, :2]), xy),
        "outside_area_m": farthest_outside(Polygon(np.asarray(proxy.boundary, float)[:, :2]), xy),
        "detours": len(path.detour_m),
        "detour_added_m": float(sum(path.detour_m)),
    }


def make_clear(path: FlightPath, proxy: ProxyMap, margin: float, *, cap: float, cap_name: str,
               what: str = "mission", fence: np.ndarray | None = None) -> tuple[FlightPath, ClearanceReport]:
    """Repair `path` until every leg stays inside `fence` ((m, 2) local polygon; default
    the one the mission carries, fence_polygon) and keeps `margin` from every
    polyhedron (see the module docstring); MissionError names the leg, the polyhedron
    and the distance when it cannot be done within `cap` (m AGL, described by
    `cap_name`) or the fence."""
    fence = fence_polygon(proxy, tuple(path.launch_xy)) if fence is None else np.asarray(fence, float)
    fenced = _Fence(Polygon(without_spikes(fence)), inner_fence(fence), Polygon(np.asarray(proxy.boundary, float)[:, :2]))
    zones = zone_union(proxy)
    if zones is not None:   # the no-fly zones are holes in the region legs keep to (planner/route/nofly.py)
        kept_off = zones.buffer(ZONE_MARGIN_M, join_style="mitre")
        fenced = _Fence(fenced.polygon.difference(zones), fenced.inner.difference(kept_off),
                        fenced.area.difference(kept_off))
    landing_moved = False
    for _ in range(MAX_ROUNDS):
        outside = _legs_outside(path, fenced.polygon)
        if outside:
            for leg in sorted(outside, reverse=True):
                ends = path.vertices()[leg:leg + 2, :2]
                zone = zone_crossed(proxy, ends)
                why = (f"{path.leg_name(leg)} crosses no-fly zone {zone!r}" if zone is not None else
                       f"{path.leg_name(leg)} leaves the geofence by {farthest_outside(fenced.polygon, ends):.2f} m")
                path = _detour(path, leg, proxy, margin, cap, fenced, why, what, around=None)
            continue
        report = path.clearance(proxy, max(margin, _TOL))
        bad = report.violations(margin)
        if not len(bad):
            return path, report
        kinds = {path.leg_kind(int(i)) for i in bad}
        if kinds & {"climb", "descent"}:
            leg = next(int(i) for i in bad if path.leg_kind(int(i)) in ("climb", "descent"))
            raise MissionError(f"{what} refused: {_launch_refusal(path, report, leg, proxy, margin)}")
        raised = _raise_waypoints(path, proxy, margin, cap, cap_name, what)
        if raised is not None:
            path = raised
            continue
        legs = [int(i) for i in bad if path.leg_kind(int(i)) in ("waypoint", "return")]
        if legs:
            for leg in sorted(legs, reverse=True):
                path = _climb_over(path, report, leg, proxy, margin, cap, cap_name, fenced, what)
            continue
        # Only the landing descent is left.
        leg = int(bad[0])
        if landing_moved:
            raise MissionError(f"{what} refused: {_violation(path, report, leg, proxy, margin)}")
        spot = nearest_clear_xy(proxy, path.waypoints[-1, :2], margin)
        if spot is None:
            raise MissionError(f"{what} refused: {_violation(path, report, leg, proxy, margin)}, and no spot "
                               f"inside the boundary is {margin:g} m clear of every polyhedron to land on")
        last = path.waypoints[-1]
        landing = np.array([[spot[0], spot[1], last[2]]])
        path = replace(path, waypoints=np.vstack([path.waypoints, landing]),
                       source=np.append(path.source, -1),
                       repairs=path.repairs + (f"landing moved from above waypoint {path.k} "
                                               f"({last[0]:.2f}, {last[1]:.2f}) to the clear spot "
                                               f"({spot[0]:.2f}, {spot[1]:.2f})",))
        landing_moved = True
    report = path.clearance(proxy, max(margin, _TOL))
    bad = report.violations(margin)
    if len(bad):
        raise MissionError(f"{what} refused: {_violation(path, report, int(bad[0]), proxy, margin)} "
                           f"after {MAX_ROUNDS} rounds of repair")
    outside = _legs_outside(path, fenced.polygon)
    if outside:
        leg = outside[0]
        d = farthest_outside(fenced.polygon, path.vertices()[leg:leg + 2, :2])
        raise MissionError(f"{what} refused: {path.leg_name(leg)} leaves the geofence by {d:.2f} m "
                           f"after {MAX_ROUNDS} rounds of repair")
    return path, report


@dataclass(frozen=True, eq=False)
class _Fence:
    """The geofence, the region detours keep to (it, FENCE_INSET_M inside) and the
    area's boundary polygon."""

    polygon: Polygon
    inner: object
    area: Polygon


def _legs_outside(path: FlightPath, fence: Polygon) -> list[int]:
    """Legs (waypoint legs and the RTL return; the others are vertical at points inside
    it) that leave `fence` by more than _FENCE_TOL."""
    verts = path.vertices()
    legs = [leg for leg in range(len(verts) - 1) if path.leg_kind(leg) in ("waypoint", "return")]
    out = _outside(verts[:, :2], fence)
    return [leg for leg in legs if out[leg]]


def _outside(polyline: np.ndarray, fence: Polygon) -> np.ndarray:
    """(m - 1,) whether each leg of the (m, 2+) polyline leaves `fence` by more than
    _FENCE_TOL."""
    xy = np.asarray(polyline, float)[:, :2]
    lines = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
    return ~shapely.covers(fence.buffer(_FENCE_TOL, join_style=2), lines)


def _detour(path: FlightPath, leg: int, proxy: ProxyMap, margin: float, cap: float, fence: _Fence, why: str,
            what: str, *, around: int | None) -> FlightPath:
    """Leg `leg` (a waypoint leg or the RTL return) replaced by the shortest way from its
    start to its end, `margin` clear of the polyhedra it flies too low to pass over —
    or, where no way is, of those too tall to climb over within `cap` (the others are
    then climbed over). The way keeps inside the area where it can (the fence's
    buffer is then left for the autopilot's errors; an end outside the area, at the
    launch point, enters it by the shortest hop), else inside the fence's inner
    region. `around`: the polyhedron the detour is for (None: the fence). MissionError
    says `why` the leg needed it and what closes the way."""
    verts = path.vertices()
    a, b = verts[leg], verts[leg + 1]
    low = obstacles(proxy, margin, min(a[2], b[2]))
    top = solids_of(proxy).top
    tall = [i for i in low if top[i] + margin > cap + 1e-9]
    route = None
    for which in ([low, tall] if tall != low else [low]):
        for room in (fence.area, fence.inner):
            route = shortest_path(free_space(room, proxy, which, margin), a[:2], b[:2])
            if route is not None and len(route) > 2 and not _outside(route, fence.polygon).any():
                break
            route = None
        if route is not None:
            break
    if route is None:
        closing = ", ".join(polyhedron_label(i, proxy.polyhedra[i]) for i in tall) or (
            f"the geofence itself: it narrows to less than {2 * FENCE_INSET_M:g} m between them (as where the "
            f"corridor to a launch point diagonally off a corner meets the fence at the corner alone)")
        raise MissionError(f"{what} refused: {why}, and no detour inside the geofence ({FENCE_INSET_M:g} m inside "
                           f"it) keeps {margin:g} m from the polyhedra too tall to pass over within the cap "
                           f"({cap:g} m AGL): the way from ({a[0]:.2f}, {a[1]:.2f}) to ({b[0]:.2f}, {b[1]:.2f}) "
                           f"is closed by {closing}")
    flown = lift(route, a[2], b[2])[1:-1]
    added = float(np.sum(np.hypot(*np.diff(route, axis=0).T)) - np.hypot(*(b[:2] - a[:2])))
    at = path.k if path.leg_kind(leg) == "return" else leg - 1
    target = ("keeps it inside the geofence" if around is None
              else f"flies round {polyhedron_label(around, proxy.polyhedra[around])}")
    note = (f"{path.leg_name(leg)} {target}: {len(flown)} transit waypoint{'s' if len(flown) > 1 else ''}, "
            f"{added:.2f} m longer")
    return replace(path, waypoints=np.insert(path.waypoints, at, flown, axis=0),
                   source=np.insert(path.source, at, np.full(len(flown), -1)),
                   repairs=path.repairs + (note,), detour_m=path.detour_m + (added,))


def _violation(path: FlightPath, report: ClearanceReport, leg: int, proxy: ProxyMap, margin: float) -> str:
    poly = int(report.per_leg_poly[leg])
    d = float(report.per_leg_m[leg])
    label = polyhedron_label(poly, proxy.polyhedra[poly])
    if d <= 1e-9:
        return f"{path.leg_name(leg)} enters {label}"
    return f"{path.leg_name(leg)} passes {d:.2f} m from {label}, inside the {margin:g} m clearance"


def _launch_refusal(path: FlightPath, report: ClearanceReport, leg: int, proxy: ProxyMap, margin: float) -> str:
    poly = int(report.per_leg_poly[leg])
    label = polyhedron_label(poly, proxy.polyhedra[poly])
    lx, ly = map(float, path.launch_xy)
    d_ground, _ = point_clearance(np.array([[lx, ly, 0.0]]), proxy, horizon=max(margin, _TOL))
    where = (f"inside {label}" if d_ground[0] <= 1e-9 else
             f"{float(report.per_leg_m[leg]):.2f} m from {label}, inside the {margin:g} m clearance "
             f"({path.leg_name(leg)})")
    spot = nearest_clear_xy(proxy, (lx, ly), margin, within_boundary=False)
    hint = "" if spot is None else f"; the nearest clear launch point is ({spot[0]:.2f}, {spot[1]:.2f})"
    return f"the launch point ({lx:.2f}, {ly:.2f}) is {where}{hint}"


def lowest_clear_altitude(xy, z_from, proxy: ProxyMap, margin: float, cap: float) -> np.ndarray:
    """The lowest altitude in [z_from, cap] at which the point above each of the (n, 2)
    `xy` is `margin` clear (bisection to a millimetre, every answer clear by an exact
    check); NaN where not even `cap` is. Vectorised over the points."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    lo = np.broadcast_to(np.asarray(z_from, dtype=float), (len(xy),)).copy()

    def clear(z: np.ndarray) -> np.ndarray:
        d, _ = point_clearance(np.column_stack([xy, z]), proxy, horizon=max(margin, _TOL))
        return (d >= margin - 1e-6) & (d > 1e-9)

    done = clear(lo)
    # Above every polyhedron by the margin is always clear.
    hi = np.maximum(lo, np.full(len(xy), min(cap, proxy.z_top + margin)))
    ok_hi = clear(hi)
    answer = np.where(done, lo, np.where(ok_hi, hi, np.nan))
    todo = ~done & ok_hi
    while todo.any() and (hi[todo] - lo[todo]).max() > 1e-3:
        mid = 0.5 * (lo + hi)
        good = clear(np.where(todo, mid, hi))
        hi = np.where(todo & good, mid, hi)
        lo = np.where(todo & ~good, mid, lo)
    return np.where(todo, hi, answer)


def _raise_waypoints(path: FlightPath, proxy: ProxyMap, margin: float, cap: float, cap_name: str,
                     what: str) -> FlightPath | None:
    """The path with every waypoint closer than `margin` raised until clear (None when
    all are clear already)."""
    dist, poly = point_clearance(path.waypoints, proxy, horizon=max(margin, _TOL))
    close = np.flatnonzero(dist < max(margin - 1e-6, 1e-9))
    if not len(close):
        return None
    wps = path.waypoints.copy()
    notes = []
    raised = lowest_clear_altitude(wps[close, :2], wps[close, 2], proxy, margin, cap)
    for i, new in zip(close, raised):
        x, y, z = wps[i]
        label = polyhedron_label(int(poly[i]), proxy.polyhedra[int(poly[i])])
        if not np.isfinite(new):
            need = float(lowest_clear_altitude([(x, y)], [z], proxy, margin, math.inf)[0])
            raise MissionError(f"{what} refused: waypoint {i + 1} at ({x:.2f}, {y:.2f}, {z:.2f} m AGL) is "
                               f"{dist[i]:.2f} m from {label}, inside the {margin:g} m clearance; clearing it "
                               f"needs {need:.2f} m AGL, above {cap_name} ({cap:g} m AGL)")
        wps[i, 2] = new
        notes.append(f"waypoint {i + 1} at ({x:.2f}, {y:.2f}) raised from {z:.2f} to {new:.2f} m AGL "
                     f"({dist[i]:.2f} m from {label})")
    return replace(path, waypoints=wps, repairs=path.repairs + tuple(notes))


def _climb_over(path: FlightPath, report: ClearanceReport, leg: int, proxy: ProxyMap, margin: float,
                cap: float, cap_name: str, fence: _Fence, what: str) -> FlightPath:
    """Fly leg `leg` (a waypoint leg or the RTL return) over every polyhedron it passes
    closer than `margin`: at their highest top plus the margin; round them (_detour)
    where that is above `cap`."""
    legs, polys, dist = report.pairs
    near = polys[(legs == leg) & (dist < max(margin - 1e-6, 1e-9))]
    z_safe = float(max(proxy.polyhedra[int(p)].z_max for p in near)) + margin
    poly = int(report.per_leg_poly[leg])
    if z_safe > cap + 1e-9:
        why = (f"{_violation(path, report, leg, proxy, margin)}; flying over it needs {z_safe:.2f} m AGL, "
               f"above {cap_name} ({cap:g} m AGL)")
        return _detour(path, leg, proxy, margin, cap, fence, why, what, around=poly)
    note = f"{path.leg_name(leg)} climbs over {polyhedron_label(poly, proxy.polyhedra[poly])} at {z_safe:.2f} m AGL"
    wps, src, takeoff = path.waypoints.copy(), path.source.copy(), path.takeoff_alt
    kind = path.leg_kind(leg)
    if kind == "return":
        i = path.k - 1   # above the last waypoint; RTL then returns at that altitude
        if i >= 0 and src[i] < 0:
            wps[i, 2] = max(wps[i, 2], z_safe)
        elif i >= 0:
            wps = np.insert(wps, i + 1, [wps[i, 0], wps[i, 1], z_safe], axis=0)
            src = np.insert(src, i + 1, -1)
        else:
            takeoff = max(takeoff, z_safe)
        return replace(path, waypoints=wps, source=src, takeoff_alt=takeoff, repairs=path.repairs + (note,))
    b = leg - 1                  # index of the waypoint the leg ends at
    a = b - 1                    # index of the one it starts at (-1: the takeoff point)
    # End first, so that inserting there does not move index a.
    if src[b] < 0:
        wps[b, 2] = max(wps[b, 2], z_safe)
    elif wps[b, 2] < z_safe:
        wps = np.insert(wps, b, [wps[b, 0], wps[b, 1], z_safe], axis=0)
        src = np.insert(src, b, -1)
    if a < 0:
        takeoff = max(takeoff, z_safe)
    elif src[a] < 0:
        wps[a, 2] = max(wps[a, 2], z_safe)
    elif wps[a, 2] < z_safe:
        wps = np.insert(wps, a + 1, [wps[a, 0], wps[a, 1], z_safe], axis=0)
        src = np.insert(src, a + 1, -1)
    return replace(path, waypoints=wps, source=src, takeoff_alt=takeoff, repairs=path.repairs + (note,))
