"""Subcommands that the `logs` package adds to the `flighttest` console script:
`review` (Rerun replay), `report` (Table 5.3-style tables and plots), `extract` (a
recording's attachments and metadata back out as files), `repair` (a truncated
recording rewritten complete and indexed), `convert` (an autopilot's log as our MCAP)
and `compare` (a rehearsal beside the real flight). Every one that reads flights takes
our MCAP and the autopilots' own logs (logs.readers), told by content.

Each handler imports the modules it needs (Rerun, matplotlib, numba behind them) when
it runs, so that building the parser — `flighttest --help` — stays light."""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from planner.vehicle.camera import CAMERAS

from .errors import LogError



def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2."""
    return (LogError,)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("flights", nargs="+", type=Path, metavar="FLIGHT",
                   help="recorded flight(s) — our .mcap, or an autopilot's own log: PX4 .ulg, ArduPilot .bin, "
                   "MAVLink .tlog, told by content, mixed freely (docs/flight-logs.md) —, a run folder (every "
                   ".mcap in it), or one operation: its run folder or operation-summary.json (docs/operations.md)")
    p.add_argument("--targets", type=Path, metavar="targets.json",
                   help="ground targets (default: the targets.json attached to each flight)")
    p.add_argument("--camera", choices=sorted(CAMERAS),
                   help="camera model (default: the flight's recorded camera)")


def flight_files(paths: list[Path]) -> list[Path]:
    """The recordings named: files as given, and for a folder (a run of `flighttest run`
    or `demo`) every .mcap in it, in name order."""
    out: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(path.glob("*.mcap"))
            if not found:
                raise LogError(f"{path}: a folder with no recordings (.mcap) in it")
            out += found
        else:
            out.append(path)
    return out


def _summaries(args: argparse.Namespace, command: str) -> list:
    from .report import summarize
    from .targets import load_targets

    targets = load_targets(args.targets) if args.targets else None
    camera = CAMERAS[args.camera] if args.camera else None
    out = []
    args.flights = flight_files(args.flights)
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


def _claimed(path: Path | None, option: str):
    """`path` held for this command while it runs (planner.outfile): a second command
    writing it is refused, naming this one. Nothing to hold without a path."""
    from planner.outfile import claimed

    return claimed(path, option) if path is not None else contextlib.nullcontext()


def _review(args: argparse.Namespace) -> int:
    with _claimed(args.save, "--save"):
        return _review_claimed(args)


def _review_claimed(args: argparse.Namespace) -> int:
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
        print(f"saved Rerun recording of {len(summaries)} flight(s) to {saved} (open with: {rerun_command()} {saved})")
    return 0


def rerun_command() -> str:
    """How to start the Rerun viewer installed beside this Python (it is in the venv's
    bin/, which a shell that did not activate the venv does not search)."""
    import shutil

    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file() and shutil.which("rerun") != str(beside):
        return str(beside)
    return "rerun"


PLAN_SUFFIXES = (".plan", ".waypoints")


def _is_flight(path: Path) -> bool:
    from .readers import is_flight_file   # a recording, or an autopilot's log told by content

    return is_flight_file(path)


def _show(args: argparse.Namespace) -> int:
    with _claimed(args.save, "--save"):
        return _show_claimed(args)


def _show_claimed(args: argparse.Namespace) -> int:
    from planner.maps.mapfile import load_map
    from planner.mission.map_fit import map_mismatch
    from planner.mission.missionfile import read_mission

    from .report import summarize
    from .review import write_plan_rerun, write_rerun

    kinds = {"plan" if f.suffix.lower() in PLAN_SUFFIXES else "mcap" if _is_flight(f) else f.suffix
             for f in args.files}
    if kinds == {"mcap"}:
        if args.map is not None:
            raise LogError("show --map: a recording brings its own map (map.json attachment); --map is for a plan")
        summaries = [summarize(path) for path in args.files]
        saved = write_rerun(args.files, save=args.save, spawn=args.save is None, summaries=summaries)
        what = f"{len(summaries)} flight(s)"
    elif kinds == {"plan"} and len(args.files) == 1:
        mission = read_mission(args.files[0])
        if args.map is None:   # the map `plan --generate` wrote beside the plan, else say what is left out
            beside = args.files[0].with_name(f"{args.files[0].stem}.map.json")
            args.map = beside if beside.is_file() else None
            print(f"flighttest show: --map {beside} (found beside the plan)" if args.map else
                  "flighttest show: no --map: the trees are not drawn (give --map MAP.json, the map the plan was "
                  "made on)", file=sys.stderr)
        proxy = load_map(args.map) if args.map is not None else None
        why = map_mismatch(mission, proxy) if proxy is not None else None
        if why is not None:
            raise LogError(f"show --map {args.map}: {why}")
        saved = write_plan_rerun(mission, proxy, save=args.save, spawn=args.save is None)
        what = f"plan {args.files[0].name} ({mission.n} waypoints)"
    else:
        raise LogError(f"show: give one plan (.plan or .waypoints) or flights (.mcap, .ulg, .bin, .tlog), got "
                       f"{', '.join(str(f) for f in args.files)}")
    if saved is not None:
        print(f"saved Rerun recording of {what} to {saved} (open with: {rerun_command()} {saved})")
    return 0


def _report(args: argparse.Namespace) -> int:
    from .figure_jobs import FigurePool

    if args.out is None:   # beside the (first) input: forest.mcap -> forest-report/, runs/x/ -> runs/x-report/
        first = args.flights[0].resolve()
        args.out = first.with_name((first.name if first.is_dir() else first.stem) + "-report")
    # The folder claimed before the workers fork (they inherit the claim and write into
    # it), and they are forked first so that they import matplotlib while the flights are read.
    with _claimed(args.out, "--out"), FigurePool() as figures:
        return _report_with(args, figures)


def _report_with(args: argparse.Namespace, figures) -> int:
    from .html_report import write_html
    from .operation_review import format_operation, write_operation_report
    from .report import TABLE_5_3, format_table, format_targets, parameter_table, write_report

    operation = _operation(args)
    summaries = ([r.summary for r in operation.rows if r.summary is not None] if operation is not None
                 else _summaries(args, "report"))
    seed = TABLE_5_3 if args.seed_reference else None
    preface = format_operation(operation) if operation is not None else ""
    if preface:
        print(preface)
    print(format_table(summaries, seed))
    print(format_targets(summaries))
    print(parameter_table(summaries))
    sources = format_log_sources(summaries)
    if sources:
        print(sources)
    before = _files_in(Path(args.out))
    try:
        paths = write_operation_report(operation, args.out) if operation is not None else {}
        paths.update(write_report(summaries, args.out, seed_reference=seed, figures=figures))
        if args.html or operation is not None:
            images = [p for p in paths.values() if p.suffix == ".png"]
            paths["report.html"] = write_html(summaries, Path(args.out) / "report.html", images=images,
                                              seed_reference=seed, preface=preface,
                                              title="Operation report" if operation is not None else "Flight report")
    except OSError as exc:   # a full disk: what this report began is taken away again
        _remove_new(Path(args.out), before)
        raise LogError(f"report --out {args.out}: cannot write: {exc.strerror or exc}; nothing was left "
                       "half-written") from None
    print(f"wrote {len(paths)} files to {args.out}")
    return 0


def _files_in(folder: Path) -> set[Path] | None:
    """The files under `folder` now (None: it does not exist yet)."""
    return {p for p in folder.rglob("*")} if folder.is_dir() else None


def _remove_new(folder: Path, before: set[Path] | None) -> None:
    """Remove what appeared under `folder` since `before` (the folder too, if it is new)."""
    for path in sorted(set(folder.rglob("*")) - (before or set()), reverse=True) if folder.is_dir() else ():
        (path.rmdir if path.is_dir() else path.unlink)()
    if before is None and folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()


def format_log_sources(summaries) -> str:
    """One line per autopilot log among the flights (logs.readers): what it is, where its
    flight window came from and its GPS fix quality ("" when all are our recordings)."""
    lines = []
    for s in summaries:
        f = s.flight
        if f.get("backend") != "log":
            continue
        window = s.metrics.window_source or "no flight: never took off"
        window = "the log's land detector" if window == "vehicle state in_air" else window
        kind = {"ulog": "ULog", "dataflash": "DataFlash log", "tlog": "tlog"}.get(f.get("source", ""), "log")
        lines.append(f"{s.label}: {f.get('autopilot', '?')} {kind}, {f.get('vehicle', '')} "
                     f"{f.get('firmware', '')}, started {f.get('started_utc', 'at an unknown UTC')}; flight window: "
                     f"{window}; GPS: {f.get('gps_fix', 'not in log')}")
    return ("autopilot logs:\n" + "\n".join(f"  {line}" for line in lines) + "\n") if lines else ""


def extract(path: Path, out: Path) -> list[Path]:
    """Write `path`'s attachments (mission.plan, map.json, targets.json, scenario.json,
    ...) into `out` under their own names, and its metadata records as metadata.json;
    the files written. A name is reduced to its last part: nothing lands outside `out`."""
    from planner.outfile import write_bytes, write_text

    from .flightlog import read_flight

    log = read_flight(path)
    before = _files_in(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for name, data in log.attachments.items():
            target = out / (Path(name).name or "attachment")
            write_bytes(target, data)
            written.append(target)
        meta = out / "metadata.json"
        write_text(meta, json.dumps({k: dict(v) for k, v in log.metadata.items()}, indent=1))
    except OSError as exc:   # a full disk: what this extract began is taken away again
        _remove_new(out, before)
        raise LogError(f"extract --out {out}: cannot write: {exc.strerror or exc}; nothing was left "
                       "half-written") from None
    return written + [meta]


def _extract(args: argparse.Namespace) -> int:
    with _claimed(args.out, "--out"):
        written = extract(args.flight, args.out)
    for path in written:
        print(path)
    return 0


def _repair(args: argparse.Namespace) -> int:
    from .repair import repair

    out = args.out or args.flight.with_name(args.flight.stem + "-repaired.mcap")
    with _claimed(out, "--out"):
        done = repair(args.flight, out)
    state = "was complete; rewritten" if done.was_complete else \
        f"was truncated ({done.damage or 'no footer'}); everything before that kept"
    print(f"{args.flight}: {state}: {done.messages} messages, {done.attachments} attachments, "
          f"{done.metadata} metadata records -> {done.path}")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from .convert import convert

    out = args.out or args.log.with_suffix(".mcap")
    if out.resolve() == args.log.resolve():
        raise LogError(f"convert --out {out}: is the source itself; name another file")
    with _claimed(out, "--out"):
        counts = convert(args.log, out)
    total = sum(counts.values())
    print(f"{args.log} -> {out}: {total} messages on {len(counts)} topics "
          f"({', '.join(f'{k} {v}' for k, v in counts.items())})")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .compare import write_compare

    out = args.out or Path("runs") / f"compare-{args.real.stem}"
    try:
        with _claimed(out, "--out"):
            result, paths = write_compare(args.rehearsal, args.real, out, rrd=not args.no_rerun,
                                          time_tol=args.time_tol / 100.0, battery_tol=args.battery_tol)
    except OSError as exc:
        raise LogError(f"compare --out {out}: cannot write: {exc.strerror or exc}") from None
    print(result.text())
    print(f"wrote {', '.join(p.name for p in paths.values())} to {out}")
    return 0 if result.passed else 1


def _calibrate(args: argparse.Namespace) -> int:
    with _claimed(args.out, "--out"):
        return _calibrate_claimed(args)


def _calibrate_claimed(args: argparse.Namespace) -> int:
    from planner.outfile import write_text
    from planner.vehicle.vehiclefile import format_vehicle_file

    from .calibrate import calibrate
    from .flightlog import read_flight

    logs = [read_flight(p) for p in args.logs]
    fitted = calibrate(logs, base=args.base, name=args.name or args.out.stem)
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_text(args.out, format_vehicle_file(fitted, header=f"flighttest calibrate: fitted from "
                                                 f"{', '.join(p.name for p in args.logs)}"))
    except OSError as exc:
        raise LogError(f"calibrate --out {args.out}: cannot write: {exc.strerror or exc}") from None
    print(f"fitted {fitted.profile.name} on {fitted.base} from {len(logs)} log(s):")
    for key, record in fitted.fit.items():
        if key != "logs":
            print(f"  {key} = {record['value']:g}  ({record['source']})")
    print(f"wrote {args.out} (fly it: flighttest fly MISSION --vehicle {args.out})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the console script."""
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
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="directory for the report files (default: beside the first input, NAME-report/)")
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
    p.add_argument("flight", type=Path, metavar="FLIGHT",
                   help="a recorded flight (.mcap) or an autopilot's log (.ulg, .bin, .tlog: its mission, "
                   "parameters as autopilot.params, metadata)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory to write the files into")
    p.set_defaults(func=_extract)

    p = sub.add_parser("convert", help="write an autopilot's log (.ulg, .bin, .tlog) as our MCAP recording",
                       description="Read a PX4 ULog, ArduPilot DataFlash log or MAVLink tlog (told by content) and "
                       "write it in our recording's schema (docs/mcap-format.md): vehicle time from the log's own "
                       "clock, log_time in the source's UTC, the mission as mission.plan and the parameters as "
                       "autopilot.params. Every command (report, review, extract, fidelity, compare) and Foxglove "
                       "read the result.",
                       epilog="Example: flighttest convert 00000042.BIN --out flight42.mcap")
    p.add_argument("log", type=Path, metavar="LOG", help="an autopilot's log (.ulg, .bin, .tlog) or a recording")
    p.add_argument("--out", type=Path, metavar="F.mcap", help="where to write (default LOG with .mcap)")
    p.set_defaults(func=_convert)

    p = sub.add_parser("compare", help="the rehearsal beside the real flight: phases, overlay, Rerun, a verdict",
                       description="Compare a rehearsal (our recording of the mission flown on a simulator) with "
                       "the real flight (the autopilot's ULog, DataFlash .bin or tlog, or our recording), phase by "
                       "phase as `fidelity` does, the real flight as the reference. Writes compare.txt/.json, "
                       "overlay.png (both tracks from above, height and battery), phases.png and compare.rrd "
                       "(both tracks in one Rerun recording). Exit 0 when the rehearsal predicted mission time and "
                       "battery at landing (and coverage as flown, where the coverage module gives it) within "
                       "tolerance, 1 when not.",
                       epilog="Example: flighttest compare runs/rehearsal.mcap 00000042.BIN --out runs/compare42")
    p.add_argument("rehearsal", type=Path, metavar="REHEARSAL.mcap", help="the rehearsal flight")
    p.add_argument("real", type=Path, metavar="REAL", help="the real flight: .ulg, .bin, .tlog or .mcap")
    p.add_argument("--out", type=Path, metavar="DIR", help="directory for the files (default runs/compare-REAL)")
    p.add_argument("--time-tol", type=float, default=5.0, metavar="PCT",
                   help="mission time: rehearsal within this %% of the real flight (default 5)")
    p.add_argument("--battery-tol", type=float, default=5.0, metavar="POINTS",
                   help="battery remaining at landing: within this many points (default 5)")
    p.add_argument("--no-rerun", action="store_true", help="skip compare.rrd")
    p.set_defaults(func=_compare)

    p = sub.add_parser("calibrate", help="fit the embedded flight model to real logs: a profile.toml to fly",
                       description="Fit the embedded simulator's vehicle profile (speeds, acceleration, "
                       "vertical speeds, landing speed, waypoint acceptance, hover and cruise power, battery "
                       "capacity) to real flights — the autopilot's own parameters where the logs hold them, "
                       "else the logs' motion, battery voltage and current — and write it as a profile file "
                       "that `fly --vehicle profile.toml` and `fidelity --embedded profile.toml` fly.",
                       epilog="Example: flighttest calibrate 00000042.BIN 00000043.BIN --out myquad.toml")
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="flights: .ulg, .bin, .tlog or .mcap")
    p.add_argument("--out", type=Path, required=True, metavar="profile.toml", help="the profile file to write")
    p.add_argument("--base", metavar="PROFILE", help="the built-in profile whose airframe it keeps (default: "
                   "px4-sih-quadx, or ardupilot-sitl-quad for ArduPilot logs)")
    p.add_argument("--name", help="the profile's name (default: the file's stem)")
    p.set_defaults(func=_calibrate)

    p = sub.add_parser("repair", help="rewrite a truncated recording (a killed writer) as a complete, indexed MCAP",
                       description="Read every record of a recording up to its damage and write them again "
                       "with chunk indexes, statistics, summary and footer, so that indexed readers (Foxglove, "
                       "mcap's SeekingReader) open it. The source is left as it is.")
    p.add_argument("flight", type=Path, metavar="FLIGHT.mcap", help="a (truncated) recording")
    p.add_argument("--out", type=Path, metavar="FIXED.mcap", help="where to write (default FLIGHT-repaired.mcap)")
    p.set_defaults(func=_repair)
