"""The one call that users and scenarios make: map + constraints + algorithm -> a
checked, sequenced mission with its coverage (Algorithm 3 followed by Sec. 4.1.3)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Point, Polygon

from .constraints import Constraints
from .coverage.coverage import CoverageReport, plan_coverage
from .coverage.dense_coverage import DEFAULT_SPACING_M, DenseCoverage, plan_dense_coverage
from .coverage.surface_cover import rule_dense
from .coverage.visibility import SEED, VisibilityRule, rule_record
from .geometry.clearance import ClearanceReport
from .geometry.proxy import ProxyError, ProxyMap
from .geometry.terrain import carried, follow_terrain
from .geometry.validation import polyhedron_label, validate_constraints, validate_map
from .mission.mission import Mission
from .mission.missionbuild import ENDS, fence_polygon, mission_from_waypoints, written_points
from .mission.missionfile import MissionError, check_mission
from .mission.saferoute import FlightPath, clearance_summary, make_clear
from .plan import ViewpointPlan
from .route.nofly import without_no_fly
from .route.route import polyline_length, sequence
from .viewpoints.algorithms import NAMES, algorithm as registered, plan_viewpoints

# Survey speeds a multirotor flies: slower never finishes, faster blurs every photo.
CRUISE_SPEED_RANGE_MS = (0.5, 30.0)
ALGORITHMS = NAMES  # planner/viewpoints/algorithms.py
LAUNCH_RANGE_M = 10_000.0   # how far outside the boundary a launch point may be
# What each mission waypoint is: a viewpoint, a clearance or fence transit, or one that follows the terrain.
VIEWPOINT, TRANSIT, TERRAIN = 0, 1, 2


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned mission and how it was made. route_length_m is the 3D length of the
    whole flight: climb from the launch point, every waypoint, then the return and
    descent ("rtl") or the descent at the last waypoint ("land"). clearance: that
    path's exact least distance to the polyhedra (stats["clearance"] and the
    mission's meta["clearance"] hold it with the repairs made, as JSON values)."""

    mission: Mission
    viewpoints: ViewpointPlan
    coverage: CoverageReport
    route_length_m: float
    solver: str
    stats: dict = field(default_factory=dict)
    clearance: ClearanceReport | None = None
    dense: DenseCoverage | None = None


WALL_CLOCK_STATS = frozenset({"repair_s", "solve_s", "visibility_s"})   # stage durations, seconds


def plan_mission(proxy: ProxyMap, constraints: Constraints, algorithm: str, *, solver: str = "ils",
                 launch_xy: tuple[float, float] = (0.0, 0.0), top_faces: bool = False,
                 transect_angle_deg: float = 0.0, overlap: float | None = None, cruise_speed_ms: float = 5.0,
                 end: str = "rtl", name: str | None = None, vantage: str = "colouring",
                 options: dict | None = None, dense_spacing_m: float = DEFAULT_SPACING_M,
                 rule: VisibilityRule = SEED) -> PlanResult:
    """Validate, plan viewpoints, sequence them from the launch point, make the flown
    path keep `constraints.clearance` from every polyhedron (planner/mission/saferoute.py),
    build the mission, check it against the ceiling (constraints.ceiling_agl; over a
    map's terrain along every leg) and the geofence it carries, and measure its
    coverage (Eq. 4.1) and, sampled every `dense_spacing_m`, the seen shares of
    side-face area and open ground (planner/coverage/dense_coverage.py). Over a terrain,
    waypoints are added where a leg between two waypoints, flown straight in AMSL,
    would stray more than 0.5 m from its planned height above the terrain or rise
    above the ceiling; where an RTL's return at the last altitude AMSL would, the
    return is flown as waypoints to above the launch point at the last height.

    Lawnmowers ("lawn30", "lawn70") fly their transects in order, entered from the end
    nearer the launch point; `overlap` overrides their side overlap. A lawnmower whose
    path comes closer than the clearance to a polyhedron is flown instead at the
    tallest polyhedron's top plus the clearance. VWSGA variants are sequenced by
    `solver` (planner.route.route.SOLVERS); `vantage` picks their vantage vertices
    ("colouring", the seed's recipe, or "fewest": the smallest valid set); their
    repairs (raised waypoints, climb-over transit waypoints, a moved landing) stay
    within z_max for VWSGA+ and VWSGA-capped and within the ceiling for all; a leg
    whose climb-over would not flies round the polyhedra instead. Every leg of every
    algorithm is kept inside the geofence (detour waypoints at concave notches).

    A launch point inside or nearer than the clearance to a polyhedron is refused
    (MissionError, with the nearest clear launch point), as is a repair that would
    break an altitude limit (naming the leg, the polyhedron and the distance).

    "optimal" (planner/viewpoints/optimal.py) is sequenced and repaired like VWSGA+; `options`
    carries an algorithm's own keyword options (e.g. optimal's time_limit and
    altitude_weight), refused by name where the algorithm takes no such option."""
    algo = registered(algorithm)
    options = dict(options or {})
    low, high = CRUISE_SPEED_RANGE_MS
    if not low <= cruise_speed_ms <= high:
        raise ProxyError(f"cruise speed must be within {low:g}..{high:g} m/s, got {cruise_speed_ms:g}")
    if not -360.0 <= transect_angle_deg <= 360.0:
        raise ProxyError(f"transect angle must be within -360..360 degrees, got {transect_angle_deg:g}")
    proxy = validate_map(proxy)
    validate_constraints(constraints, proxy, algorithm=algorithm)
    if end not in ENDS:
        raise MissionError(f"end must be one of {', '.join(ENDS)}, got {end!r}")
    launch_xy = check_launch(proxy, launch_xy)
    launch = np.array([launch_xy[0], launch_xy[1], constraints.z_min], dtype=float)
    margin = constraints.clearance
    what = f"{algorithm} mission"
    if algo.ordered:
        def lawn(altitude: float, repairs: tuple[str, ...] = ()) -> tuple[ViewpointPlan, FlightPath]:
            plan = without_no_fly(plan_viewpoints(algorithm, proxy, constraints, angle_deg=transect_angle_deg,
                                                  overlap=overlap, altitude=altitude, **options), proxy)
            order = np.arange(len(plan.points))
            if len(order) and _xy_distance(plan.points[-1], launch) < _xy_distance(plan.points[0], launch):
                order = order[::-1]
            return plan, FlightPath(np.asarray(launch_xy, float), altitude, plan.points[order], order, end, repairs,
                                    cruise_ms=cruise_speed_ms)

        plan, path = lawn(constraints.z_min)
        report = path.clearance(proxy, max(margin, 1e-6))
        crossing = [int(i) for i in report.violations(margin) if path.leg_kind(int(i)) in ("waypoint", "return")]
        if crossing:
            z = proxy.z_top + margin
            leg = crossing[0]
            poly = int(report.per_leg_poly[leg])
            why = (f"{path.leg_name(leg)} came {report.per_leg_m[leg]:.2f} m from "
                   f"{polyhedron_label(poly, proxy.polyhedra[poly])}")
            if z > constraints.ceiling_agl + 1e-9:
                raise MissionError(f"{what} refused: {why}, inside the {margin:g} m clearance; flying over the "
                                   f"tallest polyhedron ({proxy.z_top:.2f} m) needs {z:.2f} m AGL, above the "
                                   f"ceiling ({constraints.ceiling_agl:g} m AGL)")
            plan, path = lawn(z, (f"lawnmower altitude raised from {constraints.z_min:g} to {z:.2f} m AGL, the "
                                  f"tallest polyhedron ({proxy.z_top:.2f} m) plus the {margin:g} m clearance: "
                                  f"{why}",))
        used_solver = "transects"
        cap, cap_name = constraints.ceiling_agl, "the ceiling"
    else:
        if overlap is not None:
            raise ProxyError(f"overlap applies to the lawnmowers only, not to {algorithm}")
        defaults = {"top_faces": top_faces, "vantage": vantage, "rule": rule}
        plan = without_no_fly(plan_viewpoints(algorithm, proxy, constraints,
                                              **{k: v for k, v in defaults.items() if k in algo.options}, **options),
                              proxy)
        order = sequence(plan.points, launch, solver=solver)
        used_solver = solver
        path = FlightPath(np.asarray(launch_xy, float), constraints.z_min, np.asarray(plan.points, float)[order],
                          np.asarray(order), end, cruise_ms=cruise_speed_ms)
        if algo.windowed:
            cap = min(constraints.z_max, constraints.ceiling_agl)
            cap_name = "z_max" if constraints.z_max <= constraints.ceiling_agl else "the ceiling"
        else:
            cap, cap_name = constraints.ceiling_agl, "the ceiling"
    # The fence the mission carries: every leg is kept inside it, and its waypoints are checked against it.
    fence = fence_polygon(proxy, launch_xy)

    def build(plan: ViewpointPlan, path: FlightPath):
        """make_clear, the terrain, the mission and its checks for a sequenced plan."""
        path, report = make_clear(path, proxy, margin, cap=cap, cap_name=cap_name, what=what, fence=fence)
        viewpoint = path.source >= 0
        moved = np.asarray(plan.points, float)[path.source[viewpoint]]
        if not np.array_equal(moved, path.waypoints[viewpoint]):
            points = np.asarray(plan.points, float).copy()
            points[path.source[viewpoint]] = path.waypoints[viewpoint]
            plan = dataclasses.replace(plan, points=points)
        flown, kind = path.waypoints, np.where(np.asarray(path.source) >= 0, VIEWPOINT, TRANSIT)
        if proxy.terrain is not None:  # legs flown straight in AMSL keep to the heights planned above the terrain
            flown, added = follow_terrain(proxy.terrain, flown, ceiling_agl=constraints.ceiling_agl,
                                          home_xy=launch_xy if end == "rtl" else None)
            kind = carried(kind, added, TERRAIN)
        mission = mission_from_waypoints(flown, plan, proxy, constraints, launch_xy=launch_xy,
                                         takeoff_alt_agl=path.takeoff_alt, cruise_speed_ms=cruise_speed_ms, end=end,
                                         name=name)
        try:
            check_mission(mission, ceiling_agl=constraints.ceiling_agl, geofence=fence, origin=proxy.origin,
                          terrain=proxy.terrain)
        except MissionError as exc:
            hint = ("; VWSGA's altitudes are unbounded (Sec. 3.1): vwsga-capped or vwsga+ keep within --z-max"
                    if algorithm == "vwsga" and "exceeds the ceiling" in str(exc) else "")
            raise MissionError(f"{what} refused: {exc}{hint}") from None
        return plan, path, report, mission, kind

    plan, path, report, mission, kind = build(plan, path)
    export_added = 0
    if not algo.ordered:
        # Export-safe: the coverage is that of the coordinates as written (and uploaded);
        # what the rounding loses is repaired (planner.viewpoints.cover_repair) before anything is written.
        written = _written_viewpoints(mission, proxy, plan, path, kind)
        nominal = plan_coverage(proxy, plan, constraints.alpha_deg, include_top_faces=top_faces, rule=rule)
        as_written = plan_coverage(proxy, plan, constraints.alpha_deg, include_top_faces=top_faces, rule=rule,
                                   points=written)
        # A plan that lists what it cannot cover (planned to a rule) must see the rest as
        # written (make_clear may have moved a viewpoint too); any other, what it saw in memory.
        blind = plan.stats.get("not_coverable")
        lost = (bool(set(as_written.missed) - set(blind)) if blind is not None
                else _seen(as_written) < _seen(nominal))
        if lost:
            from .viewpoints.cover_repair import repair_plan

            fixed = repair_plan(proxy, dataclasses.replace(plan, points=written), constraints, rule,
                                top_faces=top_faces)
            export_added = fixed.stats["repair_added"]
            points = np.concatenate([np.asarray(plan.points, float), fixed.points[len(plan.points):]])
            plan = without_no_fly(dataclasses.replace(plan, points=points), proxy)   # nor the repair's in a zone
            order = sequence(plan.points, launch, solver=solver)
            path = FlightPath(np.asarray(launch_xy, float), constraints.z_min, plan.points[order], np.asarray(order),
                              end, cruise_ms=cruise_speed_ms)
            plan, path, report, mission, kind = build(plan, path)
        plan = dataclasses.replace(plan, stats={**plan.stats, "export_repair_added": int(export_added)})
        cov_points = _written_viewpoints(mission, proxy, plan, path, kind)
    else:
        cov_points = None
    # Eq. 4.1 as the seed counts it (Table 4.1's figure), and under the plan's rule: both as written.
    report_cov = plan_coverage(proxy, plan, constraints.alpha_deg, include_top_faces=top_faces, points=cov_points)
    ruled = report_cov if rule.name == "seed" else plan_coverage(
        proxy, plan, constraints.alpha_deg, include_top_faces=top_faces, rule=rule, points=cov_points)
    # Eq. 4.1 checks face vertices only; the sampled surfaces show the gaps between them.
    dense = plan_dense_coverage(proxy, plan, constraints.alpha_deg, spacing_m=dense_spacing_m)
    views = cov_points if cov_points is not None else plan.points if plan.camera_points is None else plan.camera_points
    rule_cov = rule_summary(ruled, plan, rule_dense(proxy, views, constraints.alpha_deg, rule,
                                                         spacing_m=dense_spacing_m), rule)
    # Numbered as the mission's waypoints (terrain-following ones included).
    clearance = {**clearance_summary(path, report, proxy, margin, fence),
                 "transit_waypoints": np.flatnonzero(kind == TRANSIT).tolist(),
                 "terrain_waypoints": np.flatnonzero(kind == TERRAIN).tolist()}
    z = plan.points[:, 2] if len(plan.points) else np.zeros(1)
    stats = {
        "algorithm": algorithm,
        "method": plan.method,
        "waypoints": mission.n,
        "z_min_agl": float(z.min()),
        "z_max_agl": float(z.max()),
        "ground_amsl_m": proxy.origin.ground_amsl_m,
        "viewpoint_plan": dict(plan.stats),
        "clearance": clearance,
        "dense_coverage": dataclasses.asdict(dense),
        "visibility": rule_cov,
    }
    # The .plan carries the planner's scalar stats (optimal's bound and gap among them),
    # but not how long its stages took: the same inputs write the same bytes (issue 26.4).
    scalars = {k: v for k, v in plan.stats.items()
               if (v is None or isinstance(v, (bool, int, float, str))) and k not in WALL_CLOCK_STATS}
    mission = dataclasses.replace(mission, meta={**mission.meta, "coverage_percent": float(report_cov.percent),
                                                 "visibility": {k: v for k, v in rule_cov.items() if k != "missed"},
                                                 "clearance": clearance, "viewpoint_stats": scalars,
                                                 "dense_coverage": {"side_percent": 100.0 * dense.side_fraction,
                                                                    "ground_percent": 100.0 * dense.ground_fraction,
                                                                    "spacing_m": dense.spacing_m}})
    return PlanResult(mission=mission, viewpoints=plan, coverage=report_cov,
                      route_length_m=flight_length(mission), solver=used_solver, stats=stats, clearance=report,
                      dense=dense)


def check_launch(proxy: ProxyMap, launch_xy) -> tuple[float, float]:
    """The launch point as two floats if it is finite and within LAUNCH_RANGE_M of the
    map's boundary; ProxyError otherwise (a launch kilometres away is a typo, and
    astronomically far ones overflow the route solver)."""
    try:
        x, y = (float(v) for v in launch_xy)
    except (TypeError, ValueError):
        raise ProxyError(f"launch point must be two numbers (x, y) in metres, got {launch_xy!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ProxyError(f"launch point must be finite, got ({x}, {y})")
    gap = Polygon(np.asarray(proxy.boundary, float)[:, :2]).distance(Point(x, y))
    if not gap <= LAUNCH_RANGE_M:
        far = f"{gap:.4g} m" if math.isfinite(gap) else "farther than any float can say"
        raise ProxyError(f"launch point ({x:g}, {y:g}) is {far} from the map's boundary; it must lie within "
                         f"{LAUNCH_RANGE_M / 1000:g} km of it")
    return x, y


def flight_length(mission: Mission) -> float:
    """3D length (m) of the flown path in the mission's local frame: vertical climb
    at the launch point, the waypoints, then RTL (straight back at the last altitude and
    down) or a landing below the last waypoint."""
    launch = np.array(mission.meta.get("launch_xy", [0.0, 0.0]), dtype=float)
    path = [np.array([launch[0], launch[1], 0.0]), np.array([launch[0], launch[1], mission.takeoff_alt_agl])]
    path += [np.array([w.x, w.y, w.z]) for w in mission.waypoints]
    last = path[-1]
    if mission.end == "rtl":
        path += [np.array([launch[0], launch[1], last[2]]), path[0]]
    else:
        path.append(np.array([last[0], last[1], 0.0]))
    return polyline_length(np.array(path))


def _xy_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def rule_summary(report: CoverageReport, plan: ViewpointPlan, dense, rule: VisibilityRule) -> dict:
    """The coverage under the plan's rule, as JSON: Eq. 4.1 over all elements and over
    the coverable ones (those not listed as not coverable from the band), the elements
    missed by name, the rule's dense side and ground shares."""
    blind = list(plan.stats.get("not_coverable", ()))
    total = report.faces_total + report.vertices_total
    seen = _seen(report)
    coverable = total - len(blind)
    return {"rule": rule_record(rule), "percent": report.percent,
            "coverable_percent": 100.0 * seen / coverable if coverable > 0 else 100.0,
            "elements": total, "seen": seen, "not_coverable": blind,
            "missed": [m for m in report.missed if m not in set(blind)],
            "side_percent": 100.0 * dense.side_fraction, "ground_percent": 100.0 * dense.ground_fraction,
            "dense_spacing_m": dense.spacing_m, "repair_added": int(plan.stats.get("repair_added", 0)),
            "fragile_added": int(plan.stats.get("fragile_added", 0)),
            "export_repair_added": int(plan.stats.get("export_repair_added", 0))}


def _seen(report: CoverageReport) -> int:
    return report.faces_seen + report.vertices_seen


def _written_viewpoints(mission: Mission, proxy: ProxyMap, plan: ViewpointPlan, path: FlightPath,
                        kind: np.ndarray) -> np.ndarray:
    """(k, 3) the plan's viewpoints, in plan order, as the mission file writes them
    (planner.mission.missionbuild.written_points of its viewpoint waypoints)."""
    written = written_points(mission, proxy.origin)[np.asarray(kind) == VIEWPOINT]
    out = np.asarray(plan.points, float).copy()
    out[np.asarray(path.source)[np.asarray(path.source) >= 0]] = written
    return out
