"""`flighttest fidelity`: does a rehearsal on the embedded simulator predict the flight
on a real autopilot? Fly one mission on both (or take the reference from a recording),
one after the other, and lay them side by side with logs.fidelity.

Two forms:
- PLAN.plan --against URL|embedded:PROFILE|px4|ardupilot: fly the plan on the reference
  target, then on the embedded simulator (the candidate), both from the plan's home.
- REF.mcap: the recording is the reference; its attached mission is flown on the
  embedded simulator from the recording's home.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

from rich.console import Console

from flighttest import interrupts
from flighttest.backends import CONTAINERS, backend_name, simulator_log, sitl
from flighttest.connection import check_url
from flighttest.flight import FlightResult, fly_mission
from flighttest.param_sync import ATTACHMENT, ParamRequest
from flighttest.progress import ProgressDisplay, flight_summary, summary_table
from logs.errors import LogError
from logs.fidelity import FidelityReport, compare
from logs.fidelity_plot import overlay_plot
from logs.flightlog import KNOWN_TOPICS, FlightLog, read_flight
from logs.readers import is_flight_file
from logs.track import home_origin
from planner.mission.mission import Mission
from planner.mission.missionfile import read_plan
from planner.outfile import write_bytes, write_text
from planner.vehicle.paramfile import ParamFileError, header_lines, read_param_lines

# The candidate's profile when --embedded is not given: the one modelled on the reference
# autopilot's SITL airframe (PX4 SIH's quadrotor, ArduPilot SITL's `--model +` quad), once
# the simulator has it (else the simulator's default vehicle).
PREFERRED_PROFILE = "px4-sih-quadx"
PREFERRED_PROFILES = {"px4": PREFERRED_PROFILE, "ardupilot": "ardupilot-sitl-quad"}
AUTOPILOTS = ("px4", "ardupilot")   # the embedded simulator's personas
EMBEDDED_PREFIX = "embedded:"


class FidelityError(ValueError):
    """An unusable `fidelity` input; the message names the file, option or profile."""


@dataclass(frozen=True)
class Target:
    """Where one flight of the comparison flies: `backend` is "embedded", a container
    service name or an autopilot URL; `vehicle` the embedded profile ("" otherwise)."""

    role: str
    backend: str
    vehicle: str
    speedup: float
    autopilot: str = "px4"     # the embedded simulator's persona
    params: ParamRequest | None = None   # set before the upload (the reference's own)
    firmware: str = ""         # the embedded parameter table's version

    @property
    def description(self) -> str:
        where = self.backend
        if self.backend == "embedded":
            persona = "" if self.autopilot == "px4" else f" ({self.autopilot} persona)"
            where = f"embedded simulator, profile {self.vehicle}{persona}"
        return f"{where}, speed-up {self.speedup:g}"


@dataclass(frozen=True)
class FidelityRequest:
    """The command line, checked: `source` is a .plan (then `against` names the
    reference target) or a reference recording."""

    source: Path
    against: str | None
    embedded: str | None
    speedup: float
    against_speedup: float | None
    out: Path | None
    check: bool
    embedded_autopilot: str | None = None   # the candidate's persona (default: the reference's autopilot)


def known_profiles() -> tuple[str, ...]:
    from flighttest.sim.config import VEHICLES  # the simulator is only needed to fly on it

    return tuple(VEHICLES)


def default_profile(autopilot: str = "px4") -> str:
    from flighttest.sim.config import SimConfig

    preferred = PREFERRED_PROFILES.get(autopilot, PREFERRED_PROFILE)
    return preferred if preferred in known_profiles() else SimConfig().vehicle


def checked_autopilot(name: str | None) -> str | None:
    if name is not None and name not in AUTOPILOTS:
        raise FidelityError(f"--embedded-autopilot: {name!r} is not one of {', '.join(AUTOPILOTS)}")
    return name


def recorded_autopilot(log: FlightLog) -> str:
    """The autopilot a recording says it flew on (its `flight` metadata), as one of the
    embedded simulator's personas: ardupilot, or px4 for anything else."""
    return "ardupilot" if log.flight.get("autopilot", "").lower() == "ardupilot" else "px4"


def candidate_target(request: FidelityRequest, autopilot: str, speedup: float,
                     params: "ReferenceParams | None" = None) -> Target:
    profile = checked_profile(request.embedded, "--embedded") if request.embedded else default_profile(autopilot)
    if params is None:
        return Target("candidate", "embedded", profile, speedup, autopilot)
    return Target("candidate", "embedded", profile, speedup, autopilot, params.request, params.firmware)


@dataclass(frozen=True)
class ReferenceParams:
    """The reference autopilot's parameters, to apply to the candidate before it flies:
    `request` sets them (names the embedded model lacks are skipped), `firmware` the
    embedded table of that version, `source` says where they came from."""

    request: ParamRequest
    firmware: str
    source: str
    values: dict


SIDECAR = "autopilot.params"   # beside a reference recorded before recordings carried their set


def reference_parameters(log: FlightLog, path: Path) -> ReferenceParams | None:
    """The reference's parameter set: its own attachment (what the harness read over
    MAVLink before takeoff), else an `autopilot.params` file beside it (the README there
    says how it was made), else None."""
    if ATTACHMENT in log.attachments:
        text, source = log.attachments[ATTACHMENT].decode("utf-8", "replace"), f"{path.name}:{ATTACHMENT}"
        version = log.metadata.get("params", {}).get("version", "")
    elif (path.parent / SIDECAR).is_file():
        text, source = (path.parent / SIDECAR).read_text(), str(path.parent / SIDECAR)
        version = " ".join(header_lines(text)[:1])
    else:
        return None
    try:
        lines = tuple(read_param_lines(text))
    except ParamFileError as exc:
        raise FidelityError(f"{source}: {exc}") from None
    # The set is that firmware's: a name another version types otherwise (ArduCopter 4.6
    # announces BATT_CAPACITY as INT32, the 4.7 persona has it REAL32) is applied by value,
    # typed as the embedded vehicle has it; names it lacks are skipped.
    lines = tuple(replace(p, is_int=None) for p in lines)
    request = ParamRequest(source, lines, ignore_unknown=True)
    firmware = "main" if ("main" in version or version.startswith("1.17")) else ""
    return ReferenceParams(request, firmware, source, {p.name: p.value for p in lines})


def checked_profile(name: str, option: str) -> str:
    if name.lower().endswith(".toml"):   # a profile fitted by `flighttest calibrate`
        from planner.vehicle.vehiclefile import VehicleFileError, read_vehicle_file
        try:
            read_vehicle_file(name)
        except VehicleFileError as exc:
            raise FidelityError(f"{option}: {exc}") from None
        return name
    if name not in known_profiles():
        raise FidelityError(f"{option}: vehicle profile {name!r} is unknown; known: {', '.join(known_profiles())}")
    return name


def checked_speedup(value: float, option: str) -> float:
    if not value > 0:
        raise FidelityError(f"{option} must be > 0, got {value:g}")
    return value


def reference_target(against: str, speedup: float | None, embedded_speedup: float,
                     autopilot: str = "px4") -> Target:
    """--against: embedded:PROFILE, a container service (px4, ardupilot) or a URL. A
    running autopilot flies at its own pace: 1x unless --against-speedup says otherwise."""
    if against.startswith(EMBEDDED_PREFIX):
        profile = checked_profile(against[len(EMBEDDED_PREFIX):], "--against")
        return Target("reference", "embedded", profile,
                      checked_speedup(speedup or embedded_speedup, "--against-speedup"), autopilot)
    backend = against if against in CONTAINERS else check_url(against)
    return Target("reference", backend, "", checked_speedup(speedup or 1.0, "--against-speedup"))


def is_recording(path: Path) -> bool:
    """A .mcap name, MCAP's magic bytes or an autopilot's log told by its content (a
    ULog, DataFlash .bin or tlog: logs.readers); a missing file goes on to be read as a
    plan, which says it cannot be read."""
    return is_flight_file(path)


def read_reference(path: Path) -> FlightLog:
    """The reference recording, refused unless it is a flighttest flight with its mission."""
    try:
        log = read_flight(path)
    except LogError as exc:
        raise FidelityError(f"not a flight recording: {exc}") from None
    if not any(log.channel(topic) is not None for topic in KNOWN_TOPICS):
        raise FidelityError(f"{path}: not a flighttest recording (none of its topics: "
                            f"{', '.join(sorted(log.channels)) or 'no messages'})")
    if "mission.plan" not in log.attachments:
        raise FidelityError(f"{path}: the recording has no mission attachment (mission.plan), "
                            "so there is nothing to fly again")
    if home_origin(log) is None:
        raise FidelityError(f"{path}: the recording has no position, so its home is unknown")
    return log


def attached_mission(log: FlightLog, out_dir: Path) -> Mission:
    """The recording's mission, saved as out_dir/mission.plan (what the candidate flew)
    and read back with the planner's own .plan reader."""
    path = out_dir / "mission.plan"
    write_bytes(path, log.attachments["mission.plan"])
    return read_plan(path)


def output_dir(out: Path | None) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = out or Path("runs") / f"fidelity-{stamp}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FidelityError(f"--out {out}: cannot create the folder: {exc.strerror}") from None
    return out


async def fly_target(target: Target, mission: Mission, home: tuple[float, float, float], out: Path,
                     console: Console) -> FlightResult:
    """Fly `mission` on `target` with the live progress line, record it to `out`."""
    console.print(f"flying the {target.role}: {target.description} -> {out}", highlight=False, soft_wrap=True)
    metadata = {"backend": backend_name(target.backend), "vehicle_profile": target.vehicle,
                "fidelity_role": target.role}
    # The embedded simulator's only:
    profile = {"vehicle": target.vehicle, "autopilot": target.autopilot,
               "firmware": target.firmware} if target.vehicle else {}
    async with sitl(target.backend, home=home, speedup=target.speedup, log_path=simulator_log(out),
                    **profile) as url:
        with ProgressDisplay(console) as display:
            result = await fly_mission(mission, url=url, out=out, metadata=metadata, speedup=target.speedup,
                                       progress=display, process_exit=url.process_exit, params=target.params)
    console.print(summary_table(flight_summary(result), title=f"{target.role}: {mission.name}"))
    return result


def write_outputs(report: FidelityReport, reference: FlightLog, candidate: FlightLog,
                  out_dir: Path) -> dict[str, Path]:
    paths = {"table": out_dir / "fidelity.txt", "json": out_dir / "fidelity.json",
             "plot": out_dir / "fidelity_overlay.png"}
    write_text(paths["table"], report.table() + "\n")
    write_text(paths["json"], json.dumps(report.as_dict(), indent=1) + "\n")
    overlay_plot(report, reference, candidate, paths["plot"])
    return paths


def run_fidelity(request: FidelityRequest) -> int:
    """Fly, compare, print and write. Exit status: 0 it ran; 1 a flight did not complete,
    or --check and the candidate is outside the default tolerances."""
    speedup = checked_speedup(request.speedup, "--speedup")
    explicit_autopilot = checked_autopilot(request.embedded_autopilot)
    if request.embedded:
        checked_profile(request.embedded, "--embedded")
    console = Console(stderr=True)
    if is_recording(request.source):
        if request.against is not None:
            raise FidelityError("--against flies a plan; a recording is already the reference "
                                "(give PLAN.plan --against TARGET, or REF.mcap alone)")
        reference_log = read_reference(request.source)
        out_dir = output_dir(request.out)
        mission = attached_mission(reference_log, out_dir)
        origin = home_origin(reference_log)
        home = (origin.lat_deg, origin.lon_deg, origin.ground_amsl_m)
        reference = None
        reference_path = request.source
        written = [out_dir / "mission.plan"]
        ref_params = reference_parameters(reference_log, request.source)
    else:
        if request.against is None:
            raise FidelityError("a plan needs a reference to fly on: --against URL|embedded:PROFILE|px4|ardupilot")
        reference = reference_target(request.against, request.against_speedup, speedup,
                                     explicit_autopilot or "px4")
        mission = read_plan(request.source)
        out_dir = output_dir(request.out)
        home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
        reference_path = out_dir / "reference.mcap"
        written = []
        ref_params = None

    async def fly_all() -> list[FlightResult]:
        results = []
        if reference is not None:
            results.append(await fly_target(reference, mission, home, reference_path, console))
            if results[0].vehicle_time_s <= 0.0:   # never connected or never flew: nothing to compare
                return results
        # The candidate speaks as the reference autopilot did, unless told otherwise.
        nonlocal ref_params
        flown = read_flight(reference_path)
        autopilot = explicit_autopilot or recorded_autopilot(flown)
        # A reference autopilot flown just now records its own set; an embedded:PROFILE
        # reference does not pass it on (the two profiles are what is compared).
        if ref_params is None and reference is not None and reference.backend != "embedded":
            ref_params = reference_parameters(flown, reference_path)
        if ref_params is not None:
            console.print(f"the candidate gets the reference's parameters: {ref_params.source} "
                          f"({len(ref_params.values)})", highlight=False, soft_wrap=True)
        else:
            console.print("the candidate flies on its profile's own parameters", highlight=False)
        candidate = candidate_target(request, autopilot, speedup, ref_params)
        results.append(await fly_target(candidate, mission, home, out_dir / "candidate.mcap", console))
        return results

    results = interrupts.run(fly_all())   # SIGTERM/SIGHUP stop it as Ctrl-C does
    if reference is not None and results[0].vehicle_time_s <= 0.0:
        print(f"flighttest fidelity: the reference autopilot ({reference.description}) did not fly the mission: "
              f"{results[0].reason or results[0].status}; nothing was compared (its recording: {reference_path})",
              file=sys.stderr)
        return 1
    reference_log, candidate_log = read_flight(reference_path), read_flight(out_dir / "candidate.mcap")
    report = compare(reference_log, candidate_log,
                     reference_params=ref_params.values if ref_params is not None else None)
    print(report.table())
    paths = write_outputs(report, reference_log, candidate_log, out_dir)
    print(f"\nfolder: {out_dir}")
    for path in (reference_path, *written, out_dir / "candidate.mcap", *paths.values()):
        print(f"  {path}")
    failed = [r for r in results if r.status != "completed"]
    for r in failed:
        print(f"FAIL: flight {r.mcap_path} {r.status}: {r.reason}", file=sys.stderr)
    if failed:
        return 1
    if request.check and report.within():
        print(f"FAIL: the candidate is outside the tolerances ({len(report.within())} measure(s))",
              file=sys.stderr)
        return 1
    return 0
