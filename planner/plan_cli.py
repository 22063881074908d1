"""`flighttest plan`: map file (or generated map) + constraints -> mission file, with a
summary of waypoints, altitudes, route length and coverage."""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from .algorithms import algorithm
from .camera import CAMERAS, CAPTURE_MODES, Capture, camera_for_fov, trigger_distance_m
from .constraints import DEFAULT_CLEARANCE_M, FAA_CEILING_AGL_M, Constraints
from .dense_coverage import DEFAULT_SPACING_M, DenseCoverage
from .generators import monte_carlo_map, voronoi_map
from .lawnmower import LAWN_OVERLAPS
from .mapfile import load_map, save_map
from .mission import with_capture
from .missionfile import MissionError, write_plan, write_wpl
from .optimal import DEFAULT_TIME_LIMIT_S
from .plan_figure import plot_plan
from .pipeline import ALGORITHMS, PlanResult, check_launch, plan_mission
from .proxy import ProxyError, ProxyMap
from .route import SOLVERS
from .validation import polyhedron_label

USER_ERRORS: tuple[type[BaseException], ...] = (ProxyError, MissionError)
MAX_HOLD_S = 3600.0       # the pre-flight check's limit (flighttest.mission_check)
DEFAULT_PHOTO_HOLD_S = 2.0
GENERATORS = {"montecarlo": monte_carlo_map, "voronoi": voronoi_map}


def register(sub: argparse._SubParsersAction) -> None:
    """Add `plan` to the console script."""
    p = sub.add_parser(
        "plan", help="plan a coverage mission and write it as a QGroundControl .plan (and WPL) file",
        description="Plan an occlusion-aware coverage mission (VWSGA, VWSGA-capped, VWSGA+) or a lawnmower "
        "baseline over a map, sequence it from the launch point, check it against the ceiling and the map "
        "boundary, and write it. All altitudes on this command line are metres above ground level (AGL); "
        "mission files get absolute altitudes (AMSL) from the map's ground altitude.",
        epilog="Example: flighttest plan map.json --algorithm vwsga+ --alpha 46 --z-min 30 --z-max 60 "
        "--out mission.plan. Map format: docs/map-format.md.")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("map", nargs="?", metavar="MAP.json", help="map file (docs/map-format.md)")
    source.add_argument("--generate", metavar="KIND:SEED", type=_generator,
                        help="plan on a generated map instead of a file: montecarlo:SEED (Sec. 4.2, 40x40 m) "
                        "or voronoi:SEED (Appendix A)")
    p.add_argument("--save-map", metavar="PATH", help="also write the (generated or loaded) map to PATH")
    p.add_argument("--algorithm", required=True, choices=ALGORITHMS,
                   help="viewpoint planner: vwsga (Sec. 3.1, altitudes unbounded), vwsga-capped (clipped to "
                   "z-max), vwsga+ (Sec. 3.2, within [z-min, z-max]), lawn30 / lawn70 (lawnmower, 30 %% / 70 %% "
                   "side overlap), optimal (fewest viewpoints seeing VWSGA+'s faces, by weighted set cover, "
                   "within [z-min, z-max])")
    p.add_argument("--time-limit", type=float, metavar="S",
                   help=f"optimal: seconds the exact set cover (HiGHS MILP) may take before the best answer "
                   f"found stands, with its gap to the LP bound (default {DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--altitude-weight", type=float, metavar="W",
                   help="optimal: a viewpoint costs 1 + W x (z - z_min) / (z_max - z_min), so W > 0 prefers "
                   "lower viewpoints over fewer ones (default 0: fewest viewpoints)")
    p.add_argument("--route-weight", type=float, metavar="W", help="optimal: W > 0 swaps viewpoints for ones that "
                   "see the same and shorten the tour, never adding one (default 0: the cover as solved)")
    p.add_argument("--alpha", type=float, required=True, metavar="DEG",
                   help="conic field of view of the camera, full angle in degrees (e.g. 46 thermal, 85 visual)")
    p.add_argument("--z-min", type=float, required=True, metavar="M",
                   help="lowest allowed waypoint altitude, m AGL (also the takeoff and lawnmower altitude)")
    p.add_argument("--z-max", type=float, required=True, metavar="M",
                   help="highest altitude VWSGA+ may use (and the cap of vwsga-capped), m AGL")
    p.add_argument("--z-sm", type=float, default=0.5, metavar="M",
                   help="vertical safety margin above polyhedra, m (default 0.5)")
    p.add_argument("--epsilon", type=float, metavar="M",
                   help="flat-ground tolerance epsilon, m (default: the map's epsilon_m)")
    p.add_argument("--clearance", type=float, default=DEFAULT_CLEARANCE_M, metavar="M",
                   help="least 3D distance, m, that every leg of the flown path (takeoff climb, waypoint legs, "
                   "RTL return and descent, landing) keeps from every polyhedron; closer legs are repaired "
                   "(climb over, a lateral detour where climbing would break z_max or the ceiling, raised "
                   "waypoints, moved landing, lawnmowers raised above the tallest polyhedron) or the mission "
                   f"is refused (default {DEFAULT_CLEARANCE_M:g})")
    p.add_argument("--ceiling", type=float, default=FAA_CEILING_AGL_M, metavar="M",
                   help="refuse missions with any waypoint above this altitude, m AGL "
                   f"(default {FAA_CEILING_AGL_M:g}, the FAA limit; 'inf' for none)")
    p.add_argument("--solver", choices=SOLVERS, default="fast-tsp",
                   help="route solver for VWSGA variants: fast-tsp (default) or 2-opt (python-tsp, the seed's)")
    p.add_argument("--launch", type=_xy, default=(0.0, 0.0), metavar="X,Y",
                   help="launch point in the map's local frame, m east,north of the origin (default 0,0; "
                   "write --launch=-5,3 for negative values)")
    p.add_argument("--overlap", type=float, metavar="FRACTION",
                   help="lawnmower side overlap in [0, 1), overriding the 0.3 / 0.7 of lawn30 / lawn70")
    p.add_argument("--transect-angle", type=float, default=0.0, metavar="DEG",
                   help="lawnmower transect heading, degrees clockwise from north (default 0)")
    p.add_argument("--top-faces", action="store_true",
                   help="VWSGA: also cover polyhedron top faces (default: side faces only, the SAR setting)")
    p.add_argument("--vantage", choices=("colouring", "fewest"), default="colouring",
                   help="VWSGA variants: how vantage vertices are chosen: colouring (the seed's minimum colour "
                        "class, a hitting set of the triangles where the colouring fails; default) or fewest "
                        "(the smallest valid set of the colour class and the hitting sets: fewer waypoints)")
    p.add_argument("--dense-spacing", type=float, default=DEFAULT_SPACING_M, metavar="M",
                   help="spacing of the samples on side faces and open ground for the dense coverage printed "
                   f"beside Eq. 4.1's (default {DEFAULT_SPACING_M:g}; smaller is finer and slower)")
    p.add_argument("--speed", type=float, default=5.0, metavar="M/S", help="cruise speed, m/s (default 5)")
    p.add_argument("--end", choices=("rtl", "land"), default="rtl",
                   help="after the last waypoint: rtl (return to launch and land, default) or land there")
    p.add_argument("--name", help="mission name (default ALGORITHM-MAPNAME)")
    p.add_argument("--out", required=True, metavar="PATH.plan", help="QGroundControl .plan file to write")
    p.add_argument("--wpl", metavar="PATH", help="also write MAVLink WPL 110 text (QGC .waypoints)")
    p.add_argument("--figure", metavar="PATH.png",
                   help="also draw the plan: top view (trees, area, geofence, route, launch, waypoints by "
                   "altitude) and the altitude profile along the route with z-min, z-max and the ceiling")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the table")
    p.add_argument("--camera", choices=(*CAMERAS, "none"),
                   help="camera recorded in the .plan (and so in the flight's recording, for DRI): thermal "
                   "(640x512, 46 deg) or visual (8000x6000, 85 deg); default: the one whose FOV is --alpha, "
                   "else none")
    p.add_argument("--capture", choices=CAPTURE_MODES,
                   help="camera items in the mission (gimbal down after takeoff, level before the end, and): "
                   "video (record the whole survey; default for vwsga variants), photo (a still at each "
                   "viewpoint after a --hold), distance (trigger every footprint x (1 - overlap) metres along "
                   "the transects, as QGroundControl's survey; lawnmowers only, their default) or none")
    p.add_argument("--hold", type=float, metavar="S",
                   help=f"with --capture photo: seconds to hold at each viewpoint before the still "
                   f"(default {DEFAULT_PHOTO_HOLD_S:g})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    capture_mode, hold = _capture_options(args)
    if args.generate:
        kind, seed = args.generate
        proxy = GENERATORS[kind](seed)
    else:
        proxy = load_map(args.map)
    if args.epsilon is not None:
        proxy = dataclasses.replace(proxy, epsilon=args.epsilon)
    if args.save_map:
        save_map(proxy, args.save_map)
    try:
        check_launch(proxy, args.launch)
    except ProxyError as exc:
        raise ProxyError(f"--launch={args.launch[0]:g},{args.launch[1]:g}: {exc}") from None
    if not (math.isfinite(args.dense_spacing) and args.dense_spacing > 0):
        raise ProxyError(f"--dense-spacing must be a positive number of metres, got {args.dense_spacing:g}")
    constraints = Constraints(alpha_deg=args.alpha, z_min=args.z_min, z_max=args.z_max, z_sm=args.z_sm,
                              ceiling_agl=args.ceiling, clearance=args.clearance)
    result = plan_mission(proxy, constraints, args.algorithm, solver=args.solver, launch_xy=args.launch,
                          top_faces=args.top_faces, transect_angle_deg=args.transect_angle, overlap=args.overlap,
                          cruise_speed_ms=args.speed, end=args.end, name=args.name, vantage=args.vantage,
                          options=_algorithm_options(args), dense_spacing_m=args.dense_spacing)
    result = dataclasses.replace(result, mission=_with_camera(result, args, capture_mode, hold))
    write_plan(result.mission, args.out)
    if args.wpl:
        write_wpl(result.mission, args.wpl)
    if args.figure:
        try:
            plot_plan(proxy, result.mission, constraints, args.figure)
        except OSError as exc:
            raise MissionError(f"--figure {args.figure}: cannot write: {exc.strerror or exc}") from None
    summary = _summary(result, args, proxy)
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        print()
    else:
        _print_table(summary)
    return 0


def _algorithm_options(args: argparse.Namespace) -> dict:
    """The algorithm-specific options given on the command line (plan_mission refuses
    them, by name, for an algorithm that takes none such)."""
    given = {"time_limit": args.time_limit, "altitude_weight": args.altitude_weight, "route_weight": args.route_weight}
    for key, value in given.items():
        if value is not None and key not in algorithm(args.algorithm).options:
            raise ProxyError(f"--{key.replace('_', '-')} applies to optimal only, not to {args.algorithm}")
        if value is not None and not (math.isfinite(value) and (value > 0 if key == "time_limit" else value >= 0)):
            flag = "--" + key.replace("_", "-")
            raise ProxyError(f"{flag} must be a {'positive' if key == 'time_limit' else 'non-negative'} "
                             f"finite number, got {value:g}")
    return {k: v for k, v in given.items() if v is not None}


def _capture_options(args: argparse.Namespace) -> tuple[str, float]:
    """--capture (or the algorithm's default) and --hold, checked before any planning."""
    lawnmower = args.algorithm in LAWN_OVERLAPS
    mode = args.capture or ("distance" if lawnmower else "video")
    if args.hold is not None and mode != "photo":
        raise MissionError(f"--hold applies to --capture photo, not to --capture {mode}")
    hold = DEFAULT_PHOTO_HOLD_S if args.hold is None else args.hold
    if not (math.isfinite(hold) and 0.0 <= hold <= MAX_HOLD_S):
        raise MissionError(f"--hold must be within 0..{MAX_HOLD_S:g} s, got {hold:g}")
    if mode == "distance" and not lawnmower:
        raise MissionError(f"--capture distance triggers along lawnmower transects; {args.algorithm} flies "
                           "viewpoints: use --capture photo or video")
    return mode, hold


def _with_camera(result: PlanResult, args: argparse.Namespace, mode: str, hold: float):
    """The planned mission with its camera (--camera) and capture items."""
    camera = camera_for_fov(args.alpha) if args.camera is None else CAMERAS.get(args.camera)
    stats = result.viewpoints.stats
    # Front overlap as the side overlap (QGroundControl's default): one still per transect spacing.
    capture = Capture(mode, trigger_distance_m(stats["altitude_m"], args.alpha, stats["overlap"])
                      if mode == "distance" else 0.0)
    transit = frozenset(result.stats.get("clearance", {}).get("transit_waypoints", ()))
    return with_capture(result.mission, camera, capture, hold_s=hold, skip=transit)


def _summary(result: PlanResult, args: argparse.Namespace, proxy: ProxyMap) -> dict:
    m, cov = result.mission, result.coverage
    agl = [w.z for w in m.waypoints] or [0.0]
    amsl = [w.alt_amsl_m for w in m.waypoints] or [m.launch_amsl_m]
    return {
        "mission": m.name,
        "map": m.meta.get("map", ""),
        "algorithm": m.algorithm,
        "method": result.viewpoints.method,
        "solver": result.solver,
        "constraints": m.meta.get("constraints", {}),
        "launch": {"lat_deg": m.launch_lat_deg, "lon_deg": m.launch_lon_deg, "amsl_m": m.launch_amsl_m,
                   "takeoff_alt_agl": m.takeoff_alt_agl},
        "end": m.end,
        "waypoints": [{"index": i, "x": w.x, "y": w.y, "alt_agl_m": w.z, "alt_amsl_m": w.alt_amsl_m,
                       "lat_deg": w.lat_deg, "lon_deg": w.lon_deg, "yaw_deg": w.yaw_deg}
                      for i, w in enumerate(m.waypoints)],
        "altitude_agl_m": {"min": min(agl), "max": max(agl)},
        "altitude_amsl_m": {"min": min(amsl), "max": max(amsl)},
        "route_length_m": result.route_length_m,
        "clearance": dict(result.stats.get("clearance", {})),
        "coverage": {"percent": cov.percent, "faces_seen": cov.faces_seen, "faces_total": cov.faces_total,
                     "vertices_seen": cov.vertices_seen, "vertices_total": cov.vertices_total},
        "dense_coverage": _dense_summary(result.dense, proxy),
        "viewpoint_stats": _jsonable(result.viewpoints.stats),
        "files": {"plan": args.out, "wpl": args.wpl, "map": args.save_map},
    }


def _print_table(s: dict) -> None:
    print(f"mission {s['mission']}: {s['algorithm']} on map {s['map'] or '(unnamed)'}, "
          f"viewpoints by {s['method']}, route by {s['solver']}")
    print(f"{'#':>4} {'x m':>9} {'y m':>9} {'AGL m':>8} {'AMSL m':>9} {'lat':>12} {'lon':>13} {'yaw':>6}")
    for w in s["waypoints"]:
        yaw = "-" if w["yaw_deg"] is None else f"{w['yaw_deg']:.0f}"
        print(f"{w['index']:>4} {w['x']:>9.2f} {w['y']:>9.2f} {w['alt_agl_m']:>8.2f} {w['alt_amsl_m']:>9.2f} "
              f"{w['lat_deg']:>12.7f} {w['lon_deg']:>13.7f} {yaw:>6}")
    agl, amsl, cov = s["altitude_agl_m"], s["altitude_amsl_m"], s["coverage"]
    print(f"waypoints: {len(s['waypoints'])}, then {s['end']}")
    print(f"altitude: {agl['min']:.2f} .. {agl['max']:.2f} m AGL, {amsl['min']:.2f} .. {amsl['max']:.2f} m AMSL")
    print(f"route length: {s['route_length_m']:.1f} m (takeoff, waypoints, {s['end']})")
    c = s["clearance"]
    if c:
        low = "no polyhedra" if c["min_m"] is None else f"{c['min_m']:.2f} m ({c['leg']}, {c['polyhedron']})"
        print(f"clearance: min {low}; margin {c['margin_m']:g} m")
        if "outside_fence_m" in c:
            detours = (f"; {c['detours']} detour{'s' if c['detours'] != 1 else ''} "
                       f"(+{c['detour_added_m']:.1f} m)" if c["detours"] else "")
            print(f"geofence: farthest outside {c['outside_fence_m']:.2f} m (the area's boundary: "
                  f"{c['outside_area_m']:.2f} m){detours}")
        for note in c["repairs"]:
            print(f"  repaired: {note}")
        if c["transit_waypoints"]:
            transit = ", ".join(map(str, c["transit_waypoints"]))
            print(f"  transit waypoints (added for clearance and the fence): {transit}")
    print(f"coverage (Eq. 4.1): {cov['percent']:.2f} % (faces {cov['faces_seen']}/{cov['faces_total']}, "
          f"ground vertices {cov['vertices_seen']}/{cov['vertices_total']})")
    d = s["dense_coverage"]
    if d:
        least = min(d["per_polyhedron"], key=lambda row: row["side_percent"], default=None)
        worst = f"; least seen {least['polyhedron']} {least['side_percent']:.1f} %" if least else ""
        print(f"coverage (sampled every {d['spacing_m']:g} m): side-face area {d['side_percent']:.2f} % "
              f"({d['side_points_seen']}/{d['side_points']} samples), open ground {d['ground_percent']:.2f} % "
              f"({d['ground_points_seen']}/{d['ground_points']}){worst}")
    by_method = s["viewpoint_stats"].get("viewpoints_by_method")
    if by_method:
        counts = ", ".join(f"{k} {'n/a' if v is None else v}" for k, v in by_method.items())
        print(f"viewpoint counts by method: {counts} (used: {s['method']})")
    vs = s["viewpoint_stats"]
    if "bound" in vs:
        lp = "" if vs.get("lp_bound") is None else f" (LP {vs['lp_bound']:.2f})"
        print(f"set cover: {vs['objective']:g} (cost), lower bound {vs['bound']:g}{lp}, "
              f"gap {100 * vs['gap']:.1f} %, {vs['candidates_kept']} candidates x {vs['elements']} faces and "
              f"vertices, solved in {vs['solve_s']:.1f} s (VWSGA+: {vs['vwsga_plus_viewpoints']} viewpoints)")
    if s["viewpoint_stats"].get("d_hat") is not None:
        print(f"d_hat (Eq. 3.3): {s['viewpoint_stats']['d_hat']:.2f} m")
    written = ", ".join(f"{k} {v}" for k, v in s["files"].items() if v)
    print(f"wrote {written}")


def _dense_summary(dense: DenseCoverage | None, proxy: ProxyMap) -> dict:
    """Dense coverage as percentages, each polyhedron named as error messages name it."""
    if dense is None:
        return {}
    return {"side_percent": 100.0 * dense.side_fraction, "ground_percent": 100.0 * dense.ground_fraction,
            "side_points": dense.side_points, "side_points_seen": dense.side_points_seen,
            "ground_points": dense.ground_points, "ground_points_seen": dense.ground_points_seen,
            "spacing_m": dense.spacing_m,
            "per_polyhedron": [{"polyhedron": polyhedron_label(i, proxy.polyhedra[i]),
                                "side_percent": 100.0 * f} for i, f in enumerate(dense.per_polyhedron)]}


def _jsonable(value):
    """Stats as plain JSON values (numpy scalars and arrays become numbers and lists)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _generator(text: str) -> tuple[str, int]:
    kind, _, seed = text.partition(":")
    if kind not in GENERATORS or not seed.isdigit():
        raise argparse.ArgumentTypeError(f"expected montecarlo:SEED or voronoi:SEED, got {text!r}")
    return kind, int(seed)


def _xy(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"launch point must be finite, got {text!r}")
    return x, y
