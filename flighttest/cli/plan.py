"""`flighttest plan`: map file (or generated map) + constraints -> mission file, with a
summary of waypoints, altitudes, route length and coverage."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from planner.constraints import DEFAULT_CLEARANCE_M, FAA_CEILING_AGL_M, Constraints
from planner.jsontext import JsonTextError, parse_json, read_text_bounded
from planner.route.nofly import ZONE_MARGIN_M
from planner.vehicle.camera import CAMERAS, CAPTURE_MODES, Capture, camera_for_fov, trigger_distance_m
from planner.vehicle.vehicle import VEHICLES

if TYPE_CHECKING:
    from planner.coverage.dense_coverage import DenseCoverage
    from planner.geometry.proxy import ProxyMap
    from planner.operations.operation import Operation
    from planner.pipeline import PlanResult

# The parser's choices and defaults as plain values, so that building it (`flighttest
# --help`) imports none of the planners; tests/test_plan_cli.py checks each against the
# module that owns it.
ALGORITHMS = ("vwsga", "vwsga-capped", "vwsga+", "lawn30", "lawn70", "optimal")   # algorithms.NAMES
LAWNMOWERS = ("lawn30", "lawn70")                                                # lawnmower.LAWN_OVERLAPS
SOLVERS = ("ils", "fast-tsp", "2-opt")                                                  # route.SOLVERS
SORTIE_SOLVERS = ("pyvrp", "smt")                                                # sorties.SOLVERS
DEFAULT_SPACING_M = 0.5                                                          # dense_coverage
DEFAULT_TIME_LIMIT_S = 10.0                                                      # optimal
DEFAULT_RESERVE = 0.25                                                           # sorties
MAX_HOLD_S = 3600.0       # the pre-flight check's limit (flighttest.mission_check)
DEFAULT_PHOTO_HOLD_S = 2.0
GENERATORS = ("montecarlo", "voronoi")   # planner.maps.generators: monte_carlo_map, voronoi_map
RULES = ("seed", "robust")                                                       # visibility.RULES
DEFAULT_POSITION_TOLERANCE_M = 2.0                                               # visibility
DEFAULT_ALTITUDE_TOLERANCE_M = 1.0
DEFAULT_MIN_INCIDENCE_DEG = 5.0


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
    p.add_argument("--algorithm", required=True, choices=ALGORITHMS, type=str.lower,   # VWSGA+ as outputs spell it
                   help="viewpoint planner: vwsga (Sec. 3.1, altitudes unbounded), vwsga-capped (clipped to "
                   "z-max), vwsga+ (Sec. 3.2, within [z-min, z-max]), lawn30 / lawn70 (lawnmower, 30 %% / 70 %% "
                   "side overlap), optimal (fewest viewpoints seeing VWSGA+'s faces, by weighted set cover, "
                   "within [z-min, z-max])")
    p.add_argument("--time-limit", type=float, metavar="S",
                   help=f"optimal: seconds the exact set cover (HiGHS MILP) may take before the best answer "
                   f"found stands, with its gap to the LP bound (default {DEFAULT_TIME_LIMIT_S:g}); a plan "
                   "stopped by this limit is not repeatable: another run may find another answer")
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
    p.add_argument("--solver", choices=SOLVERS, default="ils",
                   help="route solver: ils (default; repeatable, the same route on every run), fast-tsp "
                   "(searches for a time budget: a little shorter on big plans, but the route can change "
                   "from run to run) or 2-opt (python-tsp, the seed's)")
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
    vis = p.add_argument_group("visibility (planner/coverage/visibility.py; docs/visibility.md)")
    vis.add_argument("--rule", choices=RULES, default="robust",
                     help="visibility rule every algorithm plans to: robust (default: an element is seen only from "
                     "every point of the viewpoint's tolerance volume, a side face only from its front at >= "
                     "--min-incidence; docs/visibility.md) or seed (Eq. 4.1 at the exact viewpoints, as Table 4.1 "
                     "counts it)")
    vis.add_argument("--position-tolerance", type=float, default=DEFAULT_POSITION_TOLERANCE_M, metavar="M",
                     help="robust: horizontal radius of the tolerance volume, m (default "
                     f"{DEFAULT_POSITION_TOLERANCE_M:g}: PX4's multicopter acceptance radius NAV_ACC_RAD; "
                     "add the GNSS error where it is larger)")
    vis.add_argument("--altitude-tolerance", type=float, default=DEFAULT_ALTITUDE_TOLERANCE_M, metavar="M",
                     help=f"robust: half-height of the tolerance volume, m (default {DEFAULT_ALTITUDE_TOLERANCE_M:g})")
    vis.add_argument("--min-incidence", type=float, default=DEFAULT_MIN_INCIDENCE_DEG, metavar="DEG",
                     help="robust: least angle between a face's plane and the line of sight "
                     f"(default {DEFAULT_MIN_INCIDENCE_DEG:g})")
    p.add_argument("--dense-spacing", type=float, default=DEFAULT_SPACING_M, metavar="M",
                   help="spacing of the samples on side faces and open ground for the dense coverage printed "
                   f"beside Eq. 4.1's (default {DEFAULT_SPACING_M:g}; smaller is finer and slower)")
    p.add_argument("--speed", type=float, default=5.0, metavar="M/S", help="cruise speed, m/s (default 5)")
    p.add_argument("--end", choices=("rtl", "land"), default="rtl",
                   help="after the last waypoint: rtl (return to launch and land, default) or land there")
    p.add_argument("--name", help="mission name (default ALGORITHM-MAPNAME)")
    p.add_argument("--out", metavar="PATH.plan", required=True,
                   help="QGroundControl .plan file to write; with --sorties, the folder for the "
                   "operation: sortie-NN.plan and .waypoints per sortie and operation.json")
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
    sortie = p.add_argument_group("sorties (the seed's Appendix B: a plan bigger than one battery)")
    sortie.add_argument("--sorties", type=_sorties, metavar="auto|K",
                        help="split the plan's viewpoints into sorties from --homes that each land with --reserve "
                        "of the battery under the vehicle's energy model: auto (the fewest that fit) or K "
                        "(exactly K); prints the sortie table")
    sortie.add_argument("--homes", metavar="X,Y;X,Y|FILE",
                        help="home points (launch and recovery), m in the map's local frame: 'x,y;x,y', or a file "
                        "of one x,y a line or a JSON list of [x, y] or {name, x, y} (default: --launch)")
    sortie.add_argument("--vehicles", type=int, default=1, metavar="K",
                        help="vehicles flying at once: sorties get start times that keep them 10 m apart "
                        "horizontally or 5 m vertically (default 1: one after another)")
    sortie.add_argument("--reserve", type=float, default=DEFAULT_RESERVE, metavar="FRACTION",
                        help=f"battery left at every landing, 0..1 (default {DEFAULT_RESERVE:g}); without "
                        "--sorties, the plan's predicted flight is judged against it")
    sortie.add_argument("--vehicle", choices=tuple(VEHICLES), default="mavic2-ea",
                        help="vehicle profile whose battery and energy model budget the sorties, or predict the "
                        "single flight's time and battery without --sorties (default mavic2-ea)")
    sortie.add_argument("--sortie-solver", choices=SORTIE_SOLVERS, default="pyvrp",
                        help="pyvrp (vehicle routing, default) or smt (the seed's Eq. B.1-B.5 by z3; small plans)")
    p.set_defaults(func=run_claimed)


def run_claimed(args: argparse.Namespace) -> int:
    """`plan`, its --out (the .plan, or the sorties' folder) held while it plans: a second
    `plan --out` of the same file is refused at once, naming this process."""
    from planner.outfile import claimed

    with claimed(args.out, "--out") if args.out else contextlib.nullcontext():
        return run(args)


def run(args: argparse.Namespace) -> int:
    from planner.geometry.proxy import ProxyError
    from planner.maps.generators import monte_carlo_map, voronoi_map
    from planner.maps.mapfile import load_map, save_map
    from planner.mission.missionfile import MissionError, write_plan, write_wpl
    from planner.mission.plan_figure import plot_plan
    from planner.pipeline import check_launch, plan_mission

    capture_mode, hold = _capture_options(args)
    _sortie_options(args)
    if args.generate:
        kind, seed = args.generate
        proxy = (monte_carlo_map if kind == "montecarlo" else voronoi_map)(seed)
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
                          options=_algorithm_options(args), dense_spacing_m=args.dense_spacing,
                          rule=rule_of(args))
    result = dataclasses.replace(result, mission=_with_camera(result, args, capture_mode, hold))
    if args.sorties is not None:
        if args.generate:   # once planned: the map (fly --map, show) and people to find on it (DRI)
            _write_generated(proxy, args)
        return _run_sorties(result, proxy, constraints, args)
    outputs = [args.out, args.wpl, args.figure, *((_beside(args, "map.json"), _beside(args, "targets.json"))
                                                  if args.generate else ())]
    with _whole_or_none(outputs):   # a full disk half way leaves none of this plan's files
        if args.generate:
            _write_generated(proxy, args)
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


@contextlib.contextmanager
def _whole_or_none(paths):
    """Remove each of `paths` the block created when it fails (the ones there before stay)."""
    fresh = [Path(p) for p in paths if p and not Path(p).exists()]
    try:
        yield
    except BaseException:
        for path in fresh:
            with contextlib.suppress(OSError):
                path.unlink()
        raise


def rule_of(args: argparse.Namespace):
    """The visibility rule of --rule and its tolerances (ProxyError naming a bad one)."""
    from planner.coverage.visibility import rule_named

    return rule_named(args.rule, position_tolerance_m=args.position_tolerance,
                      altitude_tolerance_m=args.altitude_tolerance, min_incidence_deg=args.min_incidence)


def _sortie_options(args: argparse.Namespace) -> None:
    """--out, --homes, --vehicles and --reserve checked before any planning (the
    sortie options without --sorties are refused by name; --vehicle and --reserve also
    judge a single flight's predicted battery)."""
    from planner.mission.missionfile import MissionError

    if not (math.isfinite(args.reserve) and 0.0 <= args.reserve < 1.0):
        raise MissionError(f"--reserve must be a fraction of the battery in [0, 1), got {args.reserve:g}")
    if args.sorties is None:
        for flag, given in (("--homes", args.homes is not None), ("--vehicles", args.vehicles != 1),
                            ("--sortie-solver", args.sortie_solver != "pyvrp")):
            if given:
                raise MissionError(f"{flag} applies with --sorties only")
        if not args.out:
            raise MissionError("--out PATH.plan is required")
        return
    if args.wpl:
        raise MissionError("--wpl: with --sorties every sortie's .waypoints is written into the --out folder")
    if not 1 <= args.vehicles <= 100:
        raise MissionError(f"--vehicles must be within 1..100, got {args.vehicles}")
    args.home_points = [args.launch] if args.homes is None else parse_homes(args.homes)


def _run_sorties(result: PlanResult, proxy: ProxyMap, constraints: Constraints, args: argparse.Namespace) -> int:
    """--sorties: split the plan, print the sortie table, write the operation into --out."""
    from planner.mission.missionfile import MissionError
    from planner.operations.operation import operation_document, write_operation
    from planner.operations.sorties import plan_sorties

    try:
        op = plan_sorties(result, proxy, constraints, args.home_points, vehicle=args.vehicle,
                          cruise_speed_ms=args.speed, reserve=args.reserve, k=args.sorties, vehicles=args.vehicles,
                          solver=args.sortie_solver, name=args.name)
    except MissionError as exc:
        raise MissionError(f"--sorties {args.sorties}: {exc}") from None
    written = write_operation(op, args.out) if args.out else None
    if args.json:
        json.dump({"plan": _summary(result, args, proxy), "operation": operation_document(op),
                   "operation_file": str(written) if written else None}, sys.stdout, indent=1)
        print()
    else:
        print_sortie_table(op)
        if written:
            print(f"wrote {written} and {op.k} x sortie-NN.plan / .waypoints beside it")
    return 0


def print_sortie_table(op: Operation) -> None:
    """The operation's sorties, one a line, and its totals."""
    print(f"operation {op.name}: {op.k} sorties of {op.algorithm} by {op.solver} on {op.vehicles} vehicle"
          f"{'s' if op.vehicles != 1 else ''} ({op.vehicle_profile}), budget {op.energy_budget_wh:.1f} Wh a sortie "
          f"(landing with {op.reserve:.0%}; T_max {op.t_max_s / 60:.1f} min at {op.cruise_speed_ms:g} m/s)")
    print(f"{'sortie':>6} {'vehicle':>7} {'home':>6} {'start':>8} {'waypoints':>9} {'distance m':>10} "
          f"{'time':>7} {'energy Wh':>9} {'battery':>8}")
    for s in op.sorties:
        print(f"{s.index:>6} {s.vehicle:>7} {s.home:>6} {_mmss(s.start_s):>8} {len(s.viewpoints):>9} "
              f"{s.distance_m:>10.0f} {_mmss(s.expected_time_s):>7} {s.expected_energy_wh:>9.1f} "
              f"{s.battery_at_landing:>8.0%}")
    least = (f"{op.least_separation_m:.1f} m horizontally within 5 m vertically" if op.least_separation_m is not None
             else "no two vehicles within 5 m vertically at once" if op.vehicles > 1 else "one vehicle")
    print(f"total: {_mmss(op.total_time_s)} flying (Eq. B.5), longest {_mmss(op.longest_s)}, last landing at "
          f"{_mmss(op.makespan_s)}; lower bound {op.lower_bound_k} sorties (total work / budget); solved in "
          f"{op.solve_s:.1f} s; least planned separation {least}")
    for h in op.homes:
        print(f"home {h.name}: ({h.x:.1f}, {h.y:.1f}) m, {h.lat_deg:.7f}, {h.lon_deg:.7f}, {h.amsl_m:.1f} m AMSL")


def _mmss(seconds: float) -> str:
    return f"{int(seconds // 60)}:{int(round(seconds % 60)):02d}" if seconds % 60 < 59.5 else \
        f"{int(seconds // 60) + 1}:00"


def parse_homes(text: str) -> list[tuple]:
    """--homes: 'x,y;x,y', or a file of one x,y a line or a JSON list of [x, y] or
    {"name", "x", "y"}; MissionError naming --homes and what is wrong."""
    from planner.mission.missionfile import MissionError

    path = Path(text)
    where = "--homes"
    if path.is_file():
        where = f"--homes {text}"
        try:
            body = read_text_bounded(path, max_bytes=1 << 20, what="homes file")
        except (OSError, JsonTextError) as exc:
            raise MissionError(f"{where}: cannot read: {exc}") from None
        if body.lstrip().startswith("["):
            try:
                items = parse_json(body)
            except JsonTextError as exc:
                raise MissionError(f"{where}: {exc}") from None
            return [_home_item(item, f"{where}: item {i}") for i, item in enumerate(items)] or _no_homes(where)
        lines = [(n, line.split("#")[0].strip()) for n, line in enumerate(body.splitlines(), 1)]
        return [_home_xy(line, f"{where}: line {n}") for n, line in lines if line] or _no_homes(where)
    parts = [p.strip() for p in text.split(";") if p.strip()]
    return [_home_xy(p, where) for p in parts] or _no_homes(where)


def _no_homes(where: str):
    from planner.mission.missionfile import MissionError

    raise MissionError(f"{where}: no home point given")


def _home_xy(text: str, where: str) -> tuple[float, float]:
    from planner.mission.missionfile import MissionError

    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise MissionError(f"{where}: expected X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MissionError(f"{where}: a home point must be finite, got {text!r}")
    return x, y


def _home_item(item, where: str) -> tuple:
    from planner.mission.missionfile import MissionError

    if isinstance(item, dict):
        name = item.get("name")
        if not (isinstance(name, str) and name):
            raise MissionError(f"{where}: name must be a non-empty string, got {name!r}")
        return (name, *_home_item([item.get("x"), item.get("y")], where))
    if not (isinstance(item, list) and len(item) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)):
        raise MissionError(f"{where}: expected [x, y] or {{name, x, y}} in metres, got {item!r}")
    return _home_xy(f"{item[0]},{item[1]}", where)


def _algorithm_options(args: argparse.Namespace) -> dict:
    """The algorithm-specific options given on the command line (plan_mission refuses
    them, by name, for an algorithm that takes none such)."""
    from planner.geometry.proxy import ProxyError
    from planner.viewpoints.algorithms import algorithm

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
    from planner.mission.missionfile import MissionError

    lawnmower = args.algorithm in LAWNMOWERS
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
    from planner.mission.mission import with_capture

    camera = camera_for_fov(args.alpha) if args.camera is None else CAMERAS.get(args.camera)
    stats = result.viewpoints.stats
    # Front overlap as the side overlap (QGroundControl's default): one still per transect spacing.
    capture = Capture(mode, trigger_distance_m(stats["altitude_m"], args.alpha, stats["overlap"])
                      if mode == "distance" else 0.0)
    c = result.stats.get("clearance", {})
    transit = frozenset(c.get("transit_waypoints", ())) | frozenset(c.get("terrain_waypoints", ()))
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
        "waypoints": [{"index": i + 1, "x": w.x, "y": w.y, "alt_agl_m": w.z, "alt_amsl_m": w.alt_amsl_m,
                       "lat_deg": w.lat_deg, "lon_deg": w.lon_deg, "yaw_deg": w.yaw_deg}
                      for i, w in enumerate(m.waypoints)],
        "altitude_agl_m": {"min": min(agl), "max": max(agl)},
        "altitude_amsl_m": {"min": min(amsl), "max": max(amsl)},
        "route_length_m": result.route_length_m,
        "clearance": dict(result.stats.get("clearance", {})),
        "coverage": {"percent": cov.percent, "faces_seen": cov.faces_seen, "faces_total": cov.faces_total,
                     "vertices_seen": cov.vertices_seen, "vertices_total": cov.vertices_total},
        "dense_coverage": _dense_summary(result.dense, proxy),
        "visibility": _jsonable(result.stats.get("visibility", {})),
        "viewpoint_stats": _jsonable(result.viewpoints.stats),
        "predicted": _prediction(m, args),
        "files": {"plan": args.out, "wpl": args.wpl, "map": args.save_map,
                  "targets": str(getattr(args, "save_targets", "") or "") or None},
    }


def _write_generated(proxy, args: argparse.Namespace) -> None:
    """A generated map beside the plan (unless --save-map wrote it already) and three
    targets on it (planner/maps/target_sites.py)."""
    from planner.maps.mapfile import save_map
    from planner.maps.target_sites import target_sites
    from planner.mission.missionfile import MissionError
    from planner.outfile import write_text

    try:
        _beside(args, "map.json").parent.mkdir(parents=True, exist_ok=True)
        if not args.save_map:
            args.save_map = str(_beside(args, "map.json"))
            save_map(proxy, args.save_map)
        args.save_targets = _beside(args, "targets.json")
        write_text(args.save_targets, json.dumps(target_sites(proxy), indent=1))
    except OSError as exc:
        raise MissionError(f"--out {args.out}: cannot write the generated map or targets beside it: "
                           f"{exc.strerror or exc}") from None


def _beside(args: argparse.Namespace, suffix: str) -> Path:
    """m.plan -> m.map.json beside it; with --sorties (--out a folder) inside it."""
    out = Path(args.out)
    return out / suffix if args.sorties is not None else out.with_name(f"{out.stem}.{suffix}")


def _prediction(mission, args: argparse.Namespace) -> dict:
    """The flight as the --vehicle's energy model predicts it, against --reserve."""
    from planner.operations.budget import predicted_flight

    return predicted_flight(mission, VEHICLES[args.vehicle], args.reserve)


def _prediction_line(f: dict) -> str:
    if "unavailable" in f:
        return f"predicted flight: none for the {f['vehicle']} ({f['unavailable']}; see --vehicle)"
    verdict = (f"lands with {f['battery_at_landing']:.0%}, above the {f['reserve']:.0%} reserve"
               if f["fits_one_battery"] else
               f"it uses {1 - f['battery_at_landing']:.0%} of the battery, more than the {1 - f['reserve']:.0%} "
               f"above the {f['reserve']:.0%} reserve: fly it as sorties (--sorties auto)")
    return f"predicted flight ({f['vehicle']}'s energy model): {_mmss(f['time_s'])}, {f['energy_wh']:.1f} Wh; {verdict}"


def _print_table(s: dict) -> None:
    print(f"mission {s['mission']}: {s['algorithm']} on map {s['map'] or '(unnamed)'}, "
          f"viewpoints by {s['method']}, route by {s['solver']}")
    print(f"{'wp':>4} {'x m':>9} {'y m':>9} {'AGL m':>8} {'AMSL m':>9} {'lat':>12} {'lon':>13} {'yaw':>6}")
    for w in s["waypoints"]:
        yaw = "-" if w["yaw_deg"] is None else f"{w['yaw_deg']:.0f}"
        print(f"{w['index']:>4} {w['x']:>9.2f} {w['y']:>9.2f} {w['alt_agl_m']:>8.2f} {w['alt_amsl_m']:>9.2f} "
              f"{w['lat_deg']:>12.7f} {w['lon_deg']:>13.7f} {yaw:>6}")
    agl, amsl, cov = s["altitude_agl_m"], s["altitude_amsl_m"], s["coverage"]
    print(f"waypoints: {len(s['waypoints'])}, then {s['end']}")
    print(f"altitude: {agl['min']:.2f} .. {agl['max']:.2f} m AGL, {amsl['min']:.2f} .. {amsl['max']:.2f} m AMSL")
    print(f"route length: {s['route_length_m']:.1f} m (takeoff, waypoints, {s['end']})")
    print(_prediction_line(s["predicted"]))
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
        if c.get("terrain_waypoints"):
            print(f"  terrain waypoints (added to keep the heights above the terrain): {len(c['terrain_waypoints'])}")
    print(f"coverage (Eq. 4.1, seed rule): {cov['percent']:.2f} % (faces {cov['faces_seen']}/{cov['faces_total']}, "
          f"ground vertices {cov['vertices_seen']}/{cov['vertices_total']})")
    d = s["dense_coverage"]
    if d:
        least = min(d["per_polyhedron"], key=lambda row: row["side_percent"], default=None)
        worst = f"; least seen {least['polyhedron']} {least['side_percent']:.1f} %" if least else ""
        print(f"coverage (sampled every {d['spacing_m']:g} m): side-face area {d['side_percent']:.2f} % "
              f"({d['side_points_seen']}/{d['side_points']} samples), open ground {d['ground_percent']:.2f} % "
              f"({d['ground_points_seen']}/{d['ground_points']}){worst}")
    _print_visibility(s.get("visibility") or {})
    by_method = s["viewpoint_stats"].get("viewpoints_by_method")
    if by_method:
        counts = ", ".join(f"{k} {'n/a' if v is None else v}" for k, v in by_method.items())
        print(f"viewpoint counts by method: {counts} (used: {s['method']})")
    vs = s["viewpoint_stats"]
    if vs.get("no_fly_dropped"):
        print(f"no-fly zones: {vs['no_fly_dropped']} viewpoint(s) within {ZONE_MARGIN_M:g} m of one dropped (what only "
              "they saw is in the missed list above); legs round them are the detours")
    if "bound" in vs:
        lp = "" if vs.get("lp_bound") is None else f" (LP {vs['lp_bound']:.2f})"
        rows = (f"{vs['elements']} faces, vertices and samples once and {vs['fragile_samples']} samples seen only "
                f"exactly up to 3 times (the robust elements alone: {vs['robust_objective']:g}, bound "
                f"{vs['robust_bound']:g})") if vs.get("one_cover") else f"{vs['elements']} faces and vertices"
        print(f"set cover: {vs['objective']:g} (cost), lower bound {vs['bound']:g}{lp}, "
              f"gap {100 * vs['gap']:.1f} %, {vs['candidates_kept']} candidates x {rows}, solved in "
              f"{vs['solve_s']:.1f} s (VWSGA+: {vs['vwsga_plus_viewpoints']} viewpoints)")
    if s["viewpoint_stats"].get("d_hat") is not None:
        print(f"d_hat (Eq. 3.3): {s['viewpoint_stats']['d_hat']:.2f} m")
    written = ", ".join(f"{k} {v}" for k, v in s["files"].items() if v)
    print(f"wrote {written}")


def _print_visibility(v: dict, *, names: int = 5) -> None:
    """The coverage under the plan's visibility rule (pipeline.rule_summary)."""
    if not v:
        return
    rule = v["rule"]
    how = (f"within {rule['position_tolerance_m']:g} m / {rule['altitude_tolerance_m']:g} m, faces at >= "
           f"{rule['min_incidence_deg']:g} deg" if rule["name"] == "robust" else "at the exact viewpoints")
    blind = v["not_coverable"]
    print(f"coverage ({rule['name']} rule, {how}; on the coordinates as written): Eq. 4.1 {v['percent']:.2f} % of "
          f"{v['elements']} elements, {v['coverable_percent']:.2f} % of the {v['elements'] - len(blind)} coverable; "
          f"side-face area {v['side_percent']:.2f} %, open ground {v['ground_percent']:.2f} % "
          f"(sampled every {v['dense_spacing_m']:g} m)")
    if v.get("repair_added") or v.get("export_repair_added") or v.get("fragile_added"):
        fragile = v.get("fragile_added", 0)
        if v.get("repair_added"):   # a construction repaired: the fragile ones are among those it added
            how = (f"{v['repair_added']} viewpoints added for what the construction missed under the {rule['name']} "
                   f"rule ({fragile} of them for the samples the band sees only exactly, each from up to 3)")
        else:                       # optimal: its one cover holds them; these are beyond the robust elements' own
            how = (f"{fragile} viewpoints beyond the robust elements' own cover, for the samples the band sees "
                   f"only exactly (each from up to 3)")
        print(f"  repair: {how}, {v['export_repair_added']} for what the written coordinates missed")
    if blind:
        more = f" (and {len(blind) - names} more)" if len(blind) > names else ""
        print(f"  not coverable from the altitude band under the {rule['name']} rule: {', '.join(blind[:names])}{more}")
    missed = v.get("missed", [])
    if missed:
        more = f" (and {len(missed) - names} more)" if len(missed) > names else ""
        print(f"  missed: {', '.join(missed[:names])}{more}")


def _dense_summary(dense: DenseCoverage | None, proxy: ProxyMap) -> dict:
    """Dense coverage as percentages, each polyhedron named as error messages name it."""
    from planner.geometry.validation import polyhedron_label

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


def _sorties(text: str) -> int | str:
    if text == "auto":
        return text
    if not text.isdigit() or not 1 <= int(text) <= 1000:
        raise argparse.ArgumentTypeError(f"expected auto or a number of sorties 1..1000, got {text!r}")
    return int(text)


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
