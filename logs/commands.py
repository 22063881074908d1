"""Subcommands that the `logs` package adds to the `flighttest` console script:
`review` (Rerun replay), `report` (Table 5.3-style tables and plots), `extract` (a
recording's attachments and metadata back out as files) and `repair` (a truncated
recording rewritten complete and indexed).

Each handler imports the modules it needs (Rerun, matplotlib, numba behind them) when
it runs, so that building the parser — `flighttest --help` — stays light."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from planner.camera import CAMERAS

from .errors import LogError



def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2."""
    return (LogError,)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("flights", nargs="+", type=Path, metavar="FLIGHT.mcap",
                   help="recorded flight(s), or one operation: its run folder or operation-summary.json "
                   "(docs/operations.md)")
    p.add_argument("--targets", type=Path, metavar="targets.json",
                   help="ground targets (default: the targets.json attached to each flight)")
    p.add_argument("--camera", choices=sorted(CAMERAS),
                   help="camera model (default: the flight's recorded camera)")


def _summaries(args: argparse.Namespace, command: str) -> list:
    from .report import summarize
    from .targets import load_targets

    targets = load_targets(args.targets) if args.targets else None
    camera = CAMERAS[args.camera] if args.camera else None
    out = []
    for path in args.flights:
        s = summarize(path, targets=targets, camera=camera,
                      ceiling_amsl_m=getattr(args, "ceiling_amsl", None))
        for w in s.warnings:
            print(f"flighttest {command}: warning: {path}: {w}", file=sys.stderr)
        out.append(s)
    return out


def _operation(args: argparse.Namespace):
    """The operation that `report` / `review` were given (its run folder or its
    operation-summary.json, alone), else None: plain recordings."""
    from .operation_review import operation_summary_path, review_operation

    if len(args.flights) != 1 or operation_summary_path(args.flights[0]) is None:
        return None
    review = review_operation(args.flights[0])
    for r in review.rows:
        for w in (r.summary.warnings if r.summary is not None else (f"{r.flight.status}: no recording",)):
            print(f"flighttest {args.command}: warning: {r.flight.name}: {w}", file=sys.stderr)
    return review


def _review(args: argparse.Namespace) -> int:
    from .colours import vehicle_colour
    from .review import write_rerun

    operation = _operation(args)
    if operation is not None:
        flown = [r for r in operation.rows if r.summary is not None]
        summaries = [r.summary for r in flown]
        saved = write_rerun([s.path for s in summaries], save=args.save, spawn=args.save is None,
                            summaries=summaries, colours=[vehicle_colour(r.flight.vehicle) for r in flown])
    else:
        summaries = _summaries(args, "review")
        saved = write_rerun(args.flights, save=args.save, spawn=args.save is None, summaries=summaries)
    if saved is not None:
        print(f"saved Rerun recording of {len(summaries)} flight(s) to {saved} "
              f"(open with: rerun {saved})")
    return 0


PLAN_SUFFIXES = (".plan", ".waypoints")


def _show(args: argparse.Namespace) -> int:
    from planner.mapfile import load_map
    from planner.missionfile import read_mission

    from .report import summarize
    from .review import write_plan_rerun, write_rerun

    kinds = {"plan" if f.suffix.lower() in PLAN_SUFFIXES else "mcap" if f.suffix.lower() == ".mcap" else f.suffix
             for f in args.files}
    if kinds == {"mcap"}:
        if args.map is not None:
            raise LogError("show --map: a recording brings its own map (map.json attachment); --map is for a plan")
        summaries = [summarize(path) for path in args.files]
        saved = write_rerun(args.files, save=args.save, spawn=args.save is None, summaries=summaries)
        what = f"{len(summaries)} flight(s)"
    elif kinds == {"plan"} and len(args.files) == 1:
        mission = read_mission(args.files[0])
        proxy = load_map(args.map) if args.map is not None else None
        saved = write_plan_rerun(mission, proxy, save=args.save, spawn=args.save is None)
        what = f"plan {args.files[0].name} ({mission.n} waypoints)"
    else:
        raise LogError(f"show: give one plan (.plan or .waypoints) or recordings (.mcap), got "
                       f"{', '.join(str(f) for f in args.files)}")
    if saved is not None:
        print(f"saved Rerun recording of {what} to {saved} (open with: rerun {saved})")
    return 0


def _report(args: argparse.Namespace) -> int:
    from .figure_jobs import FigurePool

    # Forked first, so that its workers import matplotlib while the flights are read.
    with FigurePool() as figures:
        return _report_with(args, figures)


def _report_with(args: argparse.Namespace, figures) -> int:
    from .html_report import write_html
    from .operation_review import format_operation, write_operation_report
    from .report import TABLE_5_3, format_table, format_targets, write_report

    operation = _operation(args)
    summaries = ([r.summary for r in operation.rows if r.summary is not None] if operation is not None
                 else _summaries(args, "report"))
    seed = TABLE_5_3 if args.seed_reference else None
    preface = format_operation(operation) if operation is not None else ""
    if preface:
        print(preface)
    print(format_table(summaries, seed))
    print(format_targets(summaries))
    try:
        paths = write_operation_report(operation, args.out) if operation is not None else {}
        paths.update(write_report(summaries, args.out, seed_reference=seed, figures=figures))
        if args.html or operation is not None:
            images = [p for p in paths.values() if p.suffix == ".png"]
            paths["report.html"] = write_html(summaries, Path(args.out) / "report.html", images=images,
                                              seed_reference=seed, preface=preface,
                                              title="Operation report" if operation is not None else "Flight report")
    except OSError as exc:
        raise LogError(f"report --out {args.out}: cannot write: {exc.strerror or exc}") from None
    print(f"wrote {len(paths)} files to {args.out}")
    return 0


def extract(path: Path, out: Path) -> list[Path]:
    """Write `path`'s attachments (mission.plan, map.json, targets.json, scenario.json,
    ...) into `out` under their own names, and its metadata records as metadata.json;
    the files written. A name is reduced to its last part: nothing lands outside `out`."""
    from .flightlog import read_flight

    log = read_flight(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for name, data in log.attachments.items():
            target = out / (Path(name).name or "attachment")
            target.write_bytes(data)
            written.append(target)
        meta = out / "metadata.json"
        meta.write_text(json.dumps({k: dict(v) for k, v in log.metadata.items()}, indent=1))
    except OSError as exc:
        raise LogError(f"extract --out {out}: cannot write: {exc.strerror or exc}") from None
    return written + [meta]


def _extract(args: argparse.Namespace) -> int:
    written = extract(args.flight, args.out)
    for path in written:
        print(path)
    return 0


def _repair(args: argparse.Namespace) -> int:
    from .repair import repair

    out = args.out or args.flight.with_name(args.flight.stem + "-repaired.mcap")
    done = repair(args.flight, out)
    state = "was complete; rewritten" if done.was_complete else \
        f"was truncated ({done.damage or 'no footer'}); everything before that kept"
    print(f"{args.flight}: {state}: {done.messages} messages, {done.attachments} attachments, "
          f"{done.metadata} metadata records -> {done.path}")
    return 0


def _mcap_coverage(path, proxy, args):
    """`flighttest coverage FLIGHT.mcap`: the flight's camera positions (logs.flown_coverage)."""
    from .flown_coverage import mcap_reader

    return mcap_reader(path, proxy, args)


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the console script."""
    from planner.coverage_cli import FLIGHT_READERS

    FLIGHT_READERS[".mcap"] = _mcap_coverage   # planner's `coverage` reads recordings through logs
    p = sub.add_parser("review", help="replay recorded flights in Rerun (viewer, or --save FILE.rrd)",
                       description="Log flights to Rerun: map and polyhedra in 3D, planned and flown "
                       "paths, camera footprint, targets coloured by DRI class, time series and a "
                       "map view. Without --save the viewer is spawned.")
    _common(p)
    p.add_argument("--save", type=Path, metavar="FILE.rrd", help="write an .rrd file instead of spawning")
    p.set_defaults(func=_review)

    p = sub.add_parser("show", help="open a plan before flying it, or recorded flights, in Rerun",
                       description="A plan (.plan or .waypoints, with --map for its trees): the route coloured "
                       "by altitude with numbered waypoints, the geofence, the map view, and the height "
                       "profile along the route with z_min, z_max and the ceiling. Recordings (.mcap): what "
                       "`review` shows. Without --save the viewer is spawned.",
                       epilog="Example: flighttest show mission.plan --map map.json --save plan.rrd")
    p.add_argument("files", nargs="+", type=Path, metavar="PLAN|FLIGHT.mcap", help="one plan, or recordings")
    p.add_argument("--map", type=Path, metavar="MAP.json", help="the map a plan was made on (docs/map-format.md)")
    p.add_argument("--save", type=Path, metavar="FILE.rrd", help="write an .rrd file instead of spawning")
    p.set_defaults(func=_show)

    p = sub.add_parser("report", help="Table 5.3-style comparison of recorded flights, plus plots",
                       description="Metrics (distance, time, speed, battery, energy, thrust), DRI "
                       "pixels-on-target per target, side by side per FOV group; text to stdout, "
                       "table.txt/.csv/.json, targets.txt/.csv and PNG plots in --out.")
    _common(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory for the report files")
    p.add_argument("--ceiling-amsl", type=float, metavar="M", dest="ceiling_amsl",
                   help="report the share of airborne time above this altitude (e.g. 245)")
    p.add_argument("--html", action="store_true",
                   help="also write report.html: one self-contained page with the table, DRI, every plot "
                   "and the run metadata")
    p.add_argument("--seed-reference", action="store_true",
                   help="show the seed's Table 5.3 values beside matching columns (46/vwsga+ ...)")
    p.set_defaults(func=_report)

    p = sub.add_parser("extract", help="write a recording's attachments (the flown .plan, map, targets) as files",
                       description="Write every attachment of a recorded flight (mission.plan — the mission "
                       "as flown, ready for QGroundControl —, map.json, targets.json, scenario.json) and its "
                       "metadata (metadata.json) into --out; prints the files written.")
    p.add_argument("flight", type=Path, metavar="FLIGHT.mcap", help="a recorded flight")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory to write the files into")
    p.set_defaults(func=_extract)

    p = sub.add_parser("repair", help="rewrite a truncated recording (a killed writer) as a complete, indexed MCAP",
                       description="Read every record of a recording up to its damage and write them again "
                       "with chunk indexes, statistics, summary and footer, so that indexed readers (Foxglove, "
                       "mcap's SeekingReader) open it. The source is left as it is.")
    p.add_argument("flight", type=Path, metavar="FLIGHT.mcap", help="a (truncated) recording")
    p.add_argument("--out", type=Path, metavar="FIXED.mcap", help="where to write (default FLIGHT-repaired.mcap)")
    p.set_defaults(func=_repair)
