"""`flighttest coverage PLAN.plan|FLIGHT.mcap --map MAP.json`: what a plan's viewpoints,
as written, or a flight's recorded camera positions cover (planner.coverage.coverage_check).

A plan is read here; a recording by the logs package (logs/flown_coverage.py reads an
".mcap"), which this console-script layer may import and the planner does not.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable

DEFAULT_DRAWS = 20


def _mcap_positions(path, proxy, args):
    """`flighttest coverage FLIGHT.mcap`: the flight's camera positions (logs.flown_coverage),
    imported only when a recording is read."""
    from logs.flown_coverage import mcap_reader

    return mcap_reader(path, proxy, args)


# suffix -> reader(path, proxy, args) -> (positions (k, 3), alpha_deg, what) of a recording
FLIGHT_READERS: dict[str, Callable] = {".mcap": _mcap_positions}


def register(sub: argparse._SubParsersAction) -> None:
    from .plan import (DEFAULT_ALTITUDE_TOLERANCE_M, DEFAULT_MIN_INCIDENCE_DEG, DEFAULT_POSITION_TOLERANCE_M,
                       DEFAULT_SPACING_M, RULES)

    p = sub.add_parser("coverage", help="what a plan's viewpoints or a flight's camera positions cover of a map",
                       description="Eq. 4.1 under the seed's and the chosen visibility rule, the shares of "
                       "side-face area and open ground, the missed elements by name and, with --jitter, the "
                       "worst over random shifts of every position. A .plan / .waypoints is judged at its "
                       "viewpoints as written; a recording (.mcap) at its recorded positions (video: every "
                       "position; photo or distance capture: the capture events) with its camera's FOV.",
                       epilog="Example: flighttest coverage mission.plan --map map.json --jitter 2 --draws 20")
    p.add_argument("source", metavar="PLAN.plan|FLIGHT.mcap")
    p.add_argument("--map", required=True, metavar="MAP.json", help="the map the plan was made for")
    p.add_argument("--rule", choices=RULES, default="robust", help="visibility rule (default robust)")
    p.add_argument("--position-tolerance", type=float, default=DEFAULT_POSITION_TOLERANCE_M, metavar="M")
    p.add_argument("--altitude-tolerance", type=float, default=DEFAULT_ALTITUDE_TOLERANCE_M, metavar="M")
    p.add_argument("--min-incidence", type=float, default=DEFAULT_MIN_INCIDENCE_DEG, metavar="DEG")
    p.add_argument("--alpha", type=float, metavar="DEG",
                   help="camera FOV, full angle (default: the plan's alpha, or the flight's camera)")
    p.add_argument("--jitter", type=float, metavar="M",
                   help="also the worst over --draws draws moving every position by up to M m horizontally "
                   "and M/2 vertically (--jitter-z)")
    p.add_argument("--jitter-z", type=float, metavar="M", help="vertical shift bound with --jitter (default M/2)")
    p.add_argument("--draws", type=int, default=DEFAULT_DRAWS, metavar="N",
                   help=f"random draws with --jitter (default {DEFAULT_DRAWS})")
    p.add_argument("--spacing", type=float, default=DEFAULT_SPACING_M, metavar="M",
                   help=f"sample spacing of the shares, m (default {DEFAULT_SPACING_M:g})")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .plan import rule_of
    from planner.coverage.coverage_check import check_lines, check_positions
    from planner.maps.mapfile import load_map
    from planner.mission.missionfile import MissionError

    proxy = load_map(args.map)
    rule = rule_of(args)
    suffix = Path(args.source).suffix.lower()
    if suffix in FLIGHT_READERS:
        positions, alpha, what = FLIGHT_READERS[suffix](args.source, proxy, args)
    elif suffix in (".plan", ".waypoints", ".txt"):
        positions, alpha, what = plan_positions(args.source, proxy)
    else:
        known = ", ".join(sorted({".plan", ".waypoints", *FLIGHT_READERS}))
        raise MissionError(f"{args.source}: not a plan or a recording this command reads ({known})")
    alpha = args.alpha if args.alpha is not None else alpha
    if alpha is None or not 0 < alpha < 180:
        raise MissionError(f"{args.source}: no camera FOV recorded; give --alpha DEG (0..180)")
    check = check_positions(proxy, positions, alpha, rule, spacing_m=args.spacing, jitter_m=args.jitter,
                            jitter_z_m=args.jitter_z, draws=args.draws)
    if args.json:
        json.dump({"source": args.source, "map": args.map, "what": what, "alpha_deg": alpha, **check.as_dict()},
                  sys.stdout, indent=1)
        print()
    else:
        print(f"{args.source}: {what}, alpha {alpha:g} deg, map {args.map}")
        print("\n".join(check_lines(check)))
    return 0


def plan_positions(path: str, proxy) -> tuple:
    """A mission file's viewpoints as written (not its transit or terrain waypoints),
    in the map's frame, and its planned alpha."""
    import numpy as np

    from planner.mission.missionbuild import written_points
    from planner.mission.missionfile import MissionError, read_mission

    mission = read_mission(path)
    if not mission.waypoints:
        raise MissionError(f"{path}: the mission has no waypoints")
    c = mission.meta.get("clearance", {}) or {}
    skip = set(c.get("transit_waypoints", ())) | set(c.get("terrain_waypoints", ()))
    points = written_points(mission, proxy.origin)
    keep = np.array([i not in skip for i in range(len(points))])
    alpha = (mission.meta.get("constraints") or {}).get("alpha_deg")
    return points[keep], alpha, f"{int(keep.sum())} viewpoints of the {mission.algorithm} plan as written"
