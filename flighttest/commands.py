"""Subcommands that the `flighttest` package adds to the `flighttest` console script:
`fly MISSION.plan|MISSION.waypoints --sitl embedded|px4|ardupilot|URL --speedup N --out FILE.mcap`
and `fly-operation MISSION... --mode sequential|concurrent --out DIR`."""
from __future__ import annotations

import argparse
import json
import math
import os
import stat
import sys
from datetime import datetime, timezone
from pathlib import Path

from planner.jsontext import JsonTextError, parse_json, read_text_bounded


MAX_INSTANCE = 100              # container instances: ports base + step * instance


class FlyInputError(ValueError):
    """An unusable `fly` argument (e.g. an unreadable map file)."""


# The parser's defaults, checked against the modules that own them by
# tests/test_cli.py (importing those here would make `flighttest --help` slow).
DEFAULT_MAX_DISTANCE_M = 10_000.0        # flighttest.mission_check.MAX_DISTANCE_M
DEFAULT_GCS_URL = "udp://127.0.0.1:14550"   # flighttest.sim.config.DEFAULT_GCS: PX4 SITL's, QGroundControl's
DEFAULT_SEPARATION_M = (10.0, 5.0)       # flighttest.separation.Thresholds()


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2."""
    from planner.mission.missionfile import MissionError
    from planner.vehicle.paramfile import ParamFileError

    from .backends import BackendUnavailable
    from .connection import BadUrl
    from .operation_flight import OperationError

    return MissionError, BadUrl, BackendUnavailable, FlyInputError, OperationError, ParamFileError


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the console script."""
    fly = sub.add_parser(
        "fly", help="fly a mission on a SITL autopilot and record it to MCAP",
        description="Fly a mission (QGroundControl .plan or MAVLink WPL 110 .waypoints) through "
                    "MAVSDK on the embedded simulator, a PX4 or ArduPilot SITL container, or any "
                    "autopilot URL, and record the flight to MCAP. The mission is checked first "
                    "(coordinates, distance from home, altitudes, speeds, holds, radii, item count, "
                    "commands): a refusal names the item and field, and nothing is started or "
                    "recorded. SIGINT, SIGTERM and SIGHUP command an airborne vehicle to return, "
                    "close the recording (outcome aborted) and exit 128 + the signal's number. "
                    "Exit status: 0 completed, 1 flight failed, 2 bad input.")
    fly.add_argument("mission", type=Path, help="mission file (.plan or .waypoints)")
    fly.add_argument("--sitl", default="embedded", metavar="BACKEND",
                     help="embedded (default), px4, ardupilot, or an autopilot URL such as "
                          "udpin://0.0.0.0:14540 or tcpout://127.0.0.1:5760")
    fly.add_argument("--speedup", type=float, default=10.0,
                     help="simulation speed factor (default 10)")
    fly.add_argument("--out", type=Path, default=None,
                     help="MCAP file to write (default runs/<mission>-<UTC time>.mcap)")
    fly.add_argument("--vehicle", default="mavic2-ea",
                     help="embedded vehicle profile, or a profile.toml fitted by `flighttest calibrate`")
    fly.add_argument("--reserve", type=float, default=0.25, metavar="FRACTION",
                     help="battery to land with (default 0.25): before arming, fly says so where the vehicle's "
                          "energy model predicts the mission lands with less")
    fly.add_argument("--wind", default=None, metavar="SPEED@FROM_DEG[~GUST]",
                     help="embedded: steady wind, e.g. 8@270")
    fly.add_argument("--fault", action="append", default=[], metavar="KIND@AT_S[:duration=S][:value=V]",
                     help="embedded: inject a fault, e.g. battery_low@120:value=20 (repeatable)")
    fly.add_argument("--map", type=Path, default=None,
                     help="the mission's map.json: attached to the recording, its polyhedra solid in "
                          "the embedded simulator, and watched by the harness on any autopilot (flying "
                          "into one fails the flight as a collision, exit 1)")
    fly.add_argument("--targets", type=Path, default=None, metavar="targets.json",
                     help="ground targets (docs/mcap-format.md) attached to the recording, so that "
                          "`flighttest report` gives their DRI with no options")
    fly.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None,
                     help="with --sitl embedded: the autopilot the simulator speaks as (px4 default, "
                          "or ardupilot: the ArduCopter persona); otherwise: override the autopilot "
                          "type the heartbeat reports")
    fly.add_argument("--instance", type=int, default=0, help="container instance (port offset)")
    add_gcs_option(fly)
    add_live_option(fly)
    fly.add_argument("--max-distance", type=float, default=DEFAULT_MAX_DISTANCE_M, metavar="M",
                     help="refuse a mission with a position farther than this from home, m "
                          f"(default {DEFAULT_MAX_DISTANCE_M:g})")
    add_params_options(fly)
    fly.set_defaults(func=run_fly)
    register_fly_operation(sub)


def add_live_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--live", default=None, metavar="foxglove[=ws://HOST:PORT]|rerun[=URL]",
                        help="watch while it flies: foxglove serves every recorded topic (same schemas as the "
                             "MCAP, the 3D scene too) on a Foxglove WebSocket (default ws://127.0.0.1:8765); "
                             "rerun streams to a Rerun viewer (spawned, or at a rerun+http:// URL) with "
                             "review's entities. A slow or gone viewer never costs the recording: drops "
                             "are counted in the summary")


def open_live_feed(args: argparse.Namespace, console):
    """--live's feed (bad input: exit 2 before anything flies), said where to watch."""
    if args.live is None:
        return None
    from .live import LiveError, open_live

    try:
        feed, where = open_live(args.live)
    except LiveError as exc:
        raise FlyInputError(str(exc)) from None
    console.print(f"live: {feed.name} at {where}", highlight=False)
    return feed


def add_gcs_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gcs", default=None, metavar="udp://HOST:PORT|none",
                        help="embedded: where the simulator's ground-station link pushes, as PX4 SITL's "
                             f"(default {DEFAULT_GCS_URL}, where QGroundControl listens: heartbeat, "
                             "telemetry, the mission on request, parameters, commands); none: off")


def gcs_link(args: argparse.Namespace) -> str | None:
    """--gcs checked now (bad input starts nothing); the default where not given."""
    from .sim.gcs_link import parse_gcs

    if args.gcs is None:
        return None
    try:
        parse_gcs(args.gcs)
    except ValueError as exc:
        raise FlyInputError(f"--gcs: {exc}") from None
    if args.gcs.strip().lower() != "none" and args.sitl != "embedded":
        raise FlyInputError("--gcs goes with the embedded simulator (a real SITL's ground-station link is its own)")
    return args.gcs


def add_params_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", type=Path, default=None, metavar="FILE",
                        help="a parameter file (QGroundControl .params or ArduPilot .parm) set on the "
                             "vehicle before the upload (embedded or by URL); the recording shows them. "
                             "A name the vehicle lacks, a wrong type or a value out of range: exit 2, "
                             "nothing flown")
    parser.add_argument("--params-ignore-unknown", action="store_true",
                        help="with --params: skip (and count) the names the vehicle does not have, "
                             "or types otherwise, as for a full dump from another version")
    parser.add_argument("--firmware", default="", metavar="VERSION",
                        help="embedded: the autopilot version whose parameter table it has "
                             "(PX4: v1.16, the default, or main)")


def param_request(args: argparse.Namespace):
    """--params, checked now against the embedded vehicle's own table (so bad input
    starts nothing); for an autopilot by URL against its list once connected."""
    if args.params is None:
        if args.params_ignore_unknown:
            raise FlyInputError("--params-ignore-unknown goes with --params FILE")
        return None
    from .param_sync import ParamRequest
    from .sim.params import PX4_DEFAULT_VERSION, px4_ranges

    ranges = {"px4": px4_ranges(args.firmware if args.firmware in ("v1.16", "main") else PX4_DEFAULT_VERSION)}
    request = ParamRequest.from_file(args.params, ignore_unknown=args.params_ignore_unknown, ranges=ranges)
    if args.sitl == "embedded":
        autopilot = args.autopilot or "px4"
        request.check(embedded_table(args.vehicle, autopilot, args.firmware), autopilot)
    return request


def embedded_table(vehicle: str, autopilot: str, firmware: str = ""):
    """The parameters an embedded vehicle boots with (its persona's table and boot file)."""
    from .backends import embedded_boot_params
    from .sim import SimConfig
    from .sim.config import SimConfigError
    from .sim.persona import persona_for

    try:
        config = SimConfig(vehicle=vehicle, autopilot=autopilot, firmware=firmware,
                           params=embedded_boot_params(autopilot))
    except SimConfigError as exc:
        raise FlyInputError(str(exc)) from None
    return persona_for(config).make_autopilot(config).params


def register_fly_operation(sub: argparse._SubParsersAction) -> None:
    op = sub.add_parser(
        "fly-operation", help="fly several missions as one operation: one after another or several vehicles at once",
        description="Fly several missions as one operation (docs/operations.md): --mode sequential flies them "
                    "one after another on one vehicle, with a battery swap between them (the embedded SITL "
                    "restarts charged at the next mission's home; an autopilot URL flies on, no swap); "
                    "--mode concurrent flies mission i on vehicle i (or as --vehicles says), each on its own "
                    "SITL, all at once in one airspace. A separation monitor watches every pair of vehicles: "
                    "closer than --separation-horizontal and --separation-vertical at once is a loss of "
                    "separation, recorded as a `separation` event in both vehicles' MCAPs and the summary. "
                    "Writes one MCAP per mission and operation-summary.json into --out. Exit status: 0 every "
                    "flight completed and no loss of separation, 1 otherwise, 2 bad input.")
    op.add_argument("missions", type=Path, nargs="+", metavar="MISSION",
                    help="mission files (.plan or .waypoints), or one planned operation: the operation.json "
                         "`flighttest plan --sorties` wrote, or its folder (its sorties, vehicles and start times)")
    op.add_argument("--mode", choices=("sequential", "concurrent"), default=None,
                    help="sequential (one vehicle, battery swaps; the default for mission files) or concurrent "
                         "(a vehicle each; the default for an operation planned for several vehicles)")
    op.add_argument("--out", type=Path, default=None,
                    help="folder for the recordings and operation-summary.json (default runs/operation-<UTC time>)")
    op.add_argument("--start-s", default=None, metavar="S,S,...",
                    help="each mission's takeoff on the operation's clock, vehicle seconds (default all 0: "
                         "as soon as ready); a vehicle waits on the ground, ready, until then")
    op.add_argument("--vehicles", default=None, metavar="N,N,...",
                    help="concurrent: each mission's vehicle number (default: mission i on vehicle i); "
                         "a vehicle's missions fly one after another")
    op.add_argument("--sitl", action="append", default=None, metavar="BACKEND",
                    help="embedded (default), px4, ardupilot, or an autopilot URL; concurrent with URLs: "
                         "repeat it, one URL per vehicle")
    op.add_argument("--speedup", type=float, default=10.0, help="simulation speed factor (default 10)")
    add_gcs_option(op)
    add_live_option(op)
    op.add_argument("--vehicle", default="mavic2-ea", help="embedded vehicle profile")
    op.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None,
                    help="the autopilot the embedded simulator speaks as, or the type to assume")
    op.add_argument("--separation-horizontal", type=float, default=DEFAULT_SEPARATION_M[0], metavar="M",
                    help="horizontal separation threshold, m (default %(default)g)")
    op.add_argument("--separation-vertical", type=float, default=DEFAULT_SEPARATION_M[1], metavar="M",
                    help="vertical separation threshold, m (default %(default)g)")
    op.add_argument("--max-distance", type=float, default=DEFAULT_MAX_DISTANCE_M, metavar="M",
                    help=f"refuse a mission with a position farther than this from home, m "
                         f"(default {DEFAULT_MAX_DISTANCE_M:g})")
    op.add_argument("--map", type=Path, default=None,
                    help="the operation's map.json: attached to every recording, its polyhedra solid and watched "
                         "(as fly --map); its origin is the frame separation is measured in")
    op.add_argument("--targets", type=Path, default=None, metavar="targets.json",
                    help="ground targets attached to every recording (as fly --targets)")
    op.set_defaults(func=run_fly_operation, instance=0)


def _read_map(path: Path | None):
    """The --map file's map (a ProxyMap) and the recording's attachment of it."""
    from planner.geometry.proxy import ProxyError
    from planner.maps.mapfile import MAX_MAP_BYTES, loads_map

    if path is None:
        return None, {}
    try:
        text = read_text_bounded(path, max_bytes=MAX_MAP_BYTES, what="map file")
        proxy = loads_map(text, source=str(path))
    except OSError as exc:
        raise FlyInputError(f"--map {path}: cannot read: {exc.strerror or exc}") from None
    except JsonTextError as exc:
        raise FlyInputError(f"--map {path}: {exc}") from None
    except ProxyError as exc:  # its message names the file already
        raise FlyInputError(f"--map {exc}") from None
    return proxy, {"map.json": text.encode("utf-8")}


MAX_TARGETS_BYTES = 1 << 20
TARGET_NUMBERS = ("x", "y", "width_m", "length_m")


def _read_targets(path: Path | None) -> dict[str, bytes]:
    """The --targets file as the recording's targets.json attachment, once it is a list
    of uniquely named targets with their position and size (logs reads the rest)."""
    if path is None:
        return {}
    try:
        doc = parse_json(read_text_bounded(path, max_bytes=MAX_TARGETS_BYTES, what="targets file"))
    except OSError as exc:
        raise FlyInputError(f"--targets {path}: cannot read: {exc.strerror or exc}") from None
    except JsonTextError as exc:
        raise FlyInputError(f"--targets {path}: {exc}") from None
    if not isinstance(doc, list) or not doc:
        raise FlyInputError(f"--targets {path}: expected a non-empty list of targets")
    names = []
    for i, item in enumerate(doc):
        if not isinstance(item, dict) or not isinstance(item.get("name"), str) or not item["name"]:
            raise FlyInputError(f"--targets {path}: [{i}] must be an object with a non-empty 'name'")
        missing = [k for k in TARGET_NUMBERS if k not in item or item[k] is None]
        if missing:
            raise FlyInputError(f"--targets {path}: [{i}] ({item['name']!r}): {', '.join(missing)} missing "
                                "(docs/mcap-format.md, targets.json)")
        bad = [k for k in TARGET_NUMBERS if isinstance(item.get(k), bool) or not isinstance(item.get(k), (int, float))]
        if bad:
            raise FlyInputError(f"--targets {path}: [{i}] ({item['name']!r}): {', '.join(bad)} must be numbers")
        names.append(item["name"])
    if len(set(names)) != len(names):
        raise FlyInputError(f"--targets {path}: target names must be unique, got {names}")
    return {"targets.json": json.dumps(doc, indent=1).encode()}


def _simulator_options(args: argparse.Namespace):
    """--wind and --fault, parsed by the simulator's own parsers (imported only here:
    the simulator is needed only to fly on it)."""
    from .sim.config import SimConfigError, parse_fault, parse_wind
    try:
        return (parse_wind(args.wind) if args.wind else None,
                tuple(parse_fault(text) for text in args.fault))
    except SimConfigError as exc:
        raise FlyInputError(str(exc)) from None


def _limits(args: argparse.Namespace):
    """The pre-flight check's FlightLimits from the options."""
    from .mission_check import FlightLimits

    if not (math.isfinite(args.max_distance) and args.max_distance > 0):
        raise FlyInputError(f"--max-distance must be a positive number of metres, got {args.max_distance:g}")
    # Without --autopilot: the embedded simulator speaks as PX4, and elsewhere the autopilot is
    # known only once connected, so PX4's capacity (the larger) applies.
    return FlightLimits(max_distance_m=args.max_distance, autopilot=args.autopilot or "px4")


def _check_sitl_options(args: argparse.Namespace) -> None:
    from planner.vehicle.vehiclefile import VehicleFileError, is_vehicle_file, read_vehicle_file

    from .sim.config import SPEEDUP_RANGE, VEHICLES  # the simulator is only needed to fly on it
    low, high = SPEEDUP_RANGE
    if not low <= args.speedup <= high:
        raise FlyInputError(f"--speedup must be within {low:g}..{high:g}, got {args.speedup:g}")
    if args.sitl == "embedded" and is_vehicle_file(args.vehicle):   # fitted by `flighttest calibrate`
        try:
            read_vehicle_file(args.vehicle)
        except VehicleFileError as exc:
            raise FlyInputError(f"--vehicle {exc}") from None
    elif args.sitl == "embedded" and args.vehicle not in VEHICLES:
        raise FlyInputError(f"--vehicle {args.vehicle!r} is not a vehicle profile (one of {', '.join(VEHICLES)}, "
                            "or a profile.toml from `flighttest calibrate`)")
    if not 0 <= args.instance <= MAX_INSTANCE:
        raise FlyInputError(f"--instance must be within 0..{MAX_INSTANCE}, got {args.instance}")


def writable_output(path: Path) -> Path:
    """`path` once it is known that a file can be written there: its folder made,
    not a directory itself, and (for a new file or a device) a first byte accepted,
    so that a full disk or /dev/full says so now rather than mid-flight;
    FlyInputError naming the option otherwise (a FIFO or socket, which would block or
    swallow the recording, and a device but /dev/null, too). Nothing is left behind."""
    try:
        if path.is_dir():
            raise FlyInputError(f"--out {path}: is a directory; give a file name such as {path / 'flight.mcap'}")
        kind = path.stat().st_mode if path.exists() else 0
        if stat.S_ISFIFO(kind) or stat.S_ISSOCK(kind):
            raise FlyInputError(f"--out {path}: is a {'FIFO' if stat.S_ISFIFO(kind) else 'socket'}, not a file a "
                                "recording can be written to")
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_file():
            if not os.access(path, os.W_OK):
                raise PermissionError(13, "Permission denied")
            return path
        existed = path.exists()
        try:
            with open(path, "ab") as probe:
                probe.write(b"\0")
                probe.flush()
        finally:   # the probe's file goes, written or not (a full disk left it at 0 bytes)
            if not existed:
                path.unlink(missing_ok=True)
    except OSError as exc:
        raise FlyInputError(f"--out {path}: cannot write: {exc.strerror or exc}") from None
    if (stat.S_ISCHR(kind) or stat.S_ISBLK(kind)) and not os.path.samefile(path, os.devnull):
        # The recording is read back once flown (the summary): /dev/zero gave an internal error.
        raise FlyInputError(f"--out {path}: is a device; give a file for the recording, or /dev/null to keep none")
    return path


def _beside_plan(plan: Path, suffix: str, option: str) -> Path | None:
    """m.targets.json beside m.plan (what `plan --generate` writes), said on stderr, else None."""
    found = plan.with_name(f"{plan.stem}.{suffix}")
    if not found.is_file():
        return None
    print(f"flighttest: {option} {found} (found beside the plan; give {option} to choose another)", file=sys.stderr)
    return found


def battery_warning(mission, args: argparse.Namespace) -> str | None:
    """What to say before arming when the embedded vehicle's energy model predicts the
    mission lands below --reserve (`plan` says the same), else None."""
    from planner.operations.budget import predicted_flight
    from planner.vehicle.vehicle import VEHICLES

    if not (math.isfinite(args.reserve) and 0.0 <= args.reserve < 1.0):
        raise FlyInputError(f"--reserve must be a fraction of the battery in [0, 1), got {args.reserve:g}")
    if args.sitl != "embedded" or args.vehicle not in VEHICLES:
        return None
    f = predicted_flight(mission, VEHICLES[args.vehicle], args.reserve)
    if "unavailable" in f or f["fits_one_battery"]:
        return None
    return (f"the {f['vehicle']}'s energy model predicts this mission lands with {f['battery_at_landing']:.0%} of "
            f"the battery, below the {f['reserve']:.0%} reserve ({f['time_s'] / 60:.1f} min, {f['energy_wh']:.1f} Wh): "
            "split it with `flighttest plan ... --sorties auto` and fly the sorties with `fly-operation`")


def _check_map_fits(path: Path | None, proxy, missions) -> None:
    """Refuse a --map that does not hold every mission (a map of another site)."""
    from planner.mission.map_fit import map_mismatch

    for mission in missions if proxy is not None else ():
        why = map_mismatch(mission, proxy)
        if why is not None:
            raise FlyInputError(f"--map {path}: {why}")


def read_flyable_mission(path: Path, limits):
    """The mission in `path` (.plan or WPL), refused (MissionError) unless flyable."""
    from planner.mission.missionfile import mission_from_file, read_mission_file

    from .mission_check import check_flyable

    return mission_from_file(check_flyable(read_mission_file(path), limits))


def run_fly(args: argparse.Namespace) -> int:
    from rich.console import Console

    from planner.outfile import claimed

    from . import interrupts
    from .backends import backend_name, simulator_log, sitl
    from .flight import fly_mission
    from .obstacles import body_radius_m
    from .progress import ProgressDisplay, flight_summary, summary_table

    limits = _limits(args)
    mission = read_flyable_mission(args.mission, limits)
    wind, faults = _simulator_options(args)
    if args.sitl != "embedded" and (wind or faults):
        raise FlyInputError("--wind and --fault act on the embedded simulator only (--sitl embedded)")
    trees, attachments = _read_map(args.map)
    _check_map_fits(args.map, trees, [mission])
    args.targets = args.targets or _beside_plan(args.mission, "targets.json", "--targets")
    attachments.update(_read_targets(args.targets))
    _check_sitl_options(args)
    gcs = gcs_link(args)
    params = param_request(args)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = args.out or Path("runs") / f"{args.mission.stem}-{stamp}.mcap"
    console = Console(stderr=True)
    warning = battery_warning(mission, args)
    if warning:
        console.print(f"[bold yellow]warning:[/] {warning}", highlight=False)
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    metadata = {"backend": backend_name(args.sitl),
                "vehicle_profile": args.vehicle if args.sitl == "embedded" else ""}

    feed = open_live_feed(args, console)
    tap = feed.tap() if feed else None

    async def fly():
        async with sitl(args.sitl, home=home, speedup=args.speedup, instance=args.instance,
                        vehicle=args.vehicle, wind=wind, faults=faults,
                        autopilot=args.autopilot or "px4", log_path=simulator_log(out),
                        map_path=args.map, firmware=args.firmware, gcs=gcs) as url:
            with ProgressDisplay(console) as display:
                return await fly_mission(mission, url=url, out=out, autopilot=args.autopilot,
                                         attachments=attachments, metadata=metadata,
                                         speedup=args.speedup, progress=display,
                                         process_exit=url.process_exit, limits=limits,
                                         trees=trees, body_radius_m=body_radius_m(args.sitl, args.vehicle),
                                         params=params, live=tap)

    try:
        # One writer per recording: a second `fly --out` of it is refused, before the probe
        # of writable_output (it writes a byte to a new file: another fly's, just begun).
        # Unlike every other output, the recording is written under its own name as the
        # flight goes, not through a temporary name: a flight killed mid-air leaves what
        # it recorded readable where the user looks for it (`report` / `repair` it).
        with claimed(out):
            writable_output(out)
            result = interrupts.run(fly())
    except interrupts.Interrupted:
        if out.exists():
            console.print(f"recording: {out}{_nothing_recorded(out)}", highlight=False)
        raise
    finally:
        if feed is not None:
            feed.close()
    rows = flight_summary(result)
    if tap is not None:
        rows.append(("live", tap.snapshot().describe()))
    log = simulator_log(out)
    if args.sitl == "embedded" and log.exists():
        rows.append(("simulator log", str(log)))
    Console().print(summary_table(rows, title=f"flight {mission.name}"))
    return 0 if result.status == "completed" else 1


def _nothing_recorded(out: Path) -> str:
    """" — why nothing was recorded" for a recording stopped before the autopilot answered."""
    from .recorder import read_recording

    try:
        recording = read_recording(out)
    except Exception:   # a recording cut short is still the recording: its path is said as it is
        return ""
    if any(recording.messages.values()):
        return ""
    return f" — {recording.metadata.get('outcome', {}).get('reason', 'nothing was recorded: no autopilot answered')}"


def _numbers(text: str | None, option: str, count: int, kind=float) -> list | None:
    """A comma-separated list of `count` numbers given to `option`, or None."""
    if text is None:
        return None
    try:
        values = [kind(part) for part in text.split(",")]
    except ValueError:
        raise FlyInputError(f"{option} {text!r}: expected {count} comma-separated numbers") from None
    if len(values) != count:
        raise FlyInputError(f"{option} {text!r}: {len(values)} value(s) for {count} mission(s)")
    return values


def planned_operation(args: argparse.Namespace) -> list | None:
    """The flights of a planned operation (`flighttest plan --sorties` wrote it) when
    the one MISSION given is its operation.json or the folder holding it: each sortie
    as planned (vehicle, start time), the mode from it unless --mode says; else None."""
    from planner.operations.operation import FILE_NAME, read_operation

    from .operation_flight import OperationFlight

    if len(args.missions) != 1:
        return None
    path = args.missions[0]
    if not (path.name == FILE_NAME or (path.is_dir() and (path / FILE_NAME).is_file())):
        return None
    if args.start_s is not None or args.vehicles is not None:
        raise FlyInputError("--start-s and --vehicles come from the operation file (its sorties' start times "
                            "and vehicles)")
    op = read_operation(path)
    args.mode = args.mode or ("concurrent" if op.vehicles > 1 else "sequential")
    vehicles = [s.vehicle for s in op.sorties] if args.mode == "concurrent" else [1] * op.k
    return [OperationFlight(s.file_stem, v, s.mission, s.start_s) for s, v in zip(op.sorties, vehicles)]


def operation_flights(args: argparse.Namespace, limits) -> list:
    """The flights of the operation: a planned operation's sorties, or one
    OperationFlight per mission file, named after the file (made unique)."""
    from .operation_flight import OperationFlight

    planned = planned_operation(args)
    if planned is not None:
        return planned
    args.mode = args.mode or "sequential"
    n = len(args.missions)
    starts = _numbers(args.start_s, "--start-s", n) or [0.0] * n
    vehicles = _numbers(args.vehicles, "--vehicles", n, int) or list(range(1, n + 1))
    if args.mode == "sequential" and args.vehicles is not None:
        raise FlyInputError("--vehicles applies to --mode concurrent (sequential flies every mission on one vehicle)")
    flights, names = [], set()
    for path, start, vehicle in zip(args.missions, starts, vehicles):
        name, k = path.stem, 1
        while name in names:
            k += 1
            name = f"{path.stem}-{k}"
        names.add(name)
        flights.append(OperationFlight(name, vehicle, read_flyable_mission(path, limits), start))
    return flights


def _operation_dir(path: Path | None) -> Path:
    from .operation_flight import SUMMARY_NAME

    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = path or Path("runs") / f"operation-{stamp}"
    if path.exists() and not path.is_dir():
        raise FlyInputError(f"--out {path}: is a file; give a folder for the recordings")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FlyInputError(f"--out {path}: cannot create: {exc.strerror or exc}") from None
    writable_output(path / SUMMARY_NAME)
    return path


def run_fly_operation(args: argparse.Namespace) -> int:
    from rich.console import Console

    from planner.outfile import claimed

    from . import interrupts
    from .backends import simulator_log
    from .operation_flight import SUMMARY_NAME, fly_operation
    from .progress import OperationDisplay
    from .separation import Thresholds

    limits = _limits(args)
    flights = operation_flights(args, limits)
    backends = args.sitl or ["embedded"]
    args.sitl = backends[0]
    _check_sitl_options(args)
    gcs = gcs_link(args)
    for option, value in (("--separation-horizontal", args.separation_horizontal),
                          ("--separation-vertical", args.separation_vertical)):
        if not (math.isfinite(value) and value > 0):
            raise FlyInputError(f"{option} must be a positive number of metres, got {value:g}")
    thresholds = Thresholds(args.separation_horizontal, args.separation_vertical)
    trees, _ = _read_map(args.map)   # refused here naming --map, before anything starts
    _check_map_fits(args.map, trees, [f.mission for f in flights])
    attachments = _read_targets(args.targets)
    out_dir = _operation_dir(args.out)
    console = Console(stderr=True)
    backend = backends[0] if len(backends) == 1 else backends
    feed = open_live_feed(args, console)
    try:
        # The folder held while the operation flies: a second fly-operation into it is refused.
        with claimed(out_dir, "--out"), OperationDisplay(console) as display:
            result = interrupts.run(fly_operation(
                flights, mode=args.mode, out_dir=out_dir, backend=backend, speedup=args.speedup,
                vehicle_profile=args.vehicle, autopilot=args.autopilot or "px4", thresholds=thresholds,
                limits=limits, progress=display.progress, say=display.say, map_path=args.map,
                attachments=attachments, gcs=gcs, live=feed))
    except interrupts.Interrupted:
        if (out_dir / SUMMARY_NAME).exists():
            console.print(f"summary: {out_dir / SUMMARY_NAME}", highlight=False)
        raise
    finally:
        if feed is not None:
            feed.close()
    Console().print(operation_table(result))
    if feed is not None:   # one stream of every vehicle: its counts together
        Console().print(f"live: {feed.snapshot().describe()}", highlight=False, markup=False, soft_wrap=True)
    written = [p for f in result.flights if f.mcap_path for p in (f.mcap_path, simulator_log(f.mcap_path))]
    Console().print("files written:\n" + "\n".join(f"  {p}" for p in [*written, result.summary_path] if p.exists()),
                    highlight=False, markup=False, soft_wrap=True)   # paths whole, to copy
    for line in result.failures:
        console.print(f"flighttest fly-operation: {line}", highlight=False, markup=False, soft_wrap=True)
    return 0 if result.passed else 1


def operation_table(result):
    """Every flight of an operation and the separation seen (a rich Table)."""
    from rich.table import Table

    from .progress import mmss

    table = Table(title=f"operation ({result.mode}): {'PASS' if result.passed else 'FAIL'}", title_justify="left")
    for column in ("vehicle", "flight", "status", "waypoints", "vehicle time", "battery"):
        table.add_column(column, overflow="fold")
    for f in result.flights:
        r = f.result
        battery = "" if f.battery_start_pct is None else f"{f.battery_start_pct:.0f} -> {f.battery_landing_pct:.0f} %"
        table.add_row(str(f.vehicle), f.flight.name, f.status + (f" — {f.reason}" if f.reason else ""),
                      f"{r.waypoints_reached}/{r.waypoints_total}" if r else "", mmss(r.vehicle_time_s) if r else "",
                      battery)
    sep = result.separation
    least = sep["least"]
    closest = (f"least separation {least['horizontal_m']:.1f} m horizontally, {least['vertical_m']:.1f} m vertically "
               f"(vehicles {least['vehicles'][0]} and {least['vehicles'][1]})") if least else "no two vehicles in the air at once"
    table.caption = (f"{sep['losses']} loss(es) of separation (closer than {sep['thresholds']['horizontal_m']:g} m "
                     f"horizontally and {sep['thresholds']['vertical_m']:g} m vertically); {closest}; "
                     f"summary: {result.summary_path}")
    table.caption_justify = "left"
    return table
