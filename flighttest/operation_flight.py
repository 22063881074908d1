"""Several missions flown as one operation (docs/operations.md).

- sequential: one vehicle flies every flight, one after another (in order of start
  time). Between two flights the battery is swapped: the vehicle's SITL is taken down
  and a fresh one, charged, is started at the next flight's home (embedded; a container
  backend restarts its container the same way). An autopilot given by URL cannot be
  restarted: its next flight connects to the same vehicle, which the previous flight
  left landed and disarmed, on the battery it has left.
- concurrent: each vehicle number flies its own flights (one after another, as above)
  on its own SITL — embedded: a process each, with its own port and MAVLink system
  id; containers: instance k; URLs: one per vehicle — all at once, in one airspace.

A flight takes off at its `start_s` on the operation's clock (vehicle seconds since the
operation began: wall seconds times the speed-up), or as soon after it as its vehicle
is ready: its SITL is started, connected, healthy and given its mission beforehand,
and held on the ground until then. Every flight is flown by
flighttest.flight as `fly` flies one, to its own MCAP, its positions fed to the
separation monitor (flighttest.separation), which writes its events into the
recordings of both vehicles concerned. A flight that fails (its SITL dies, say) ends
with its recording closed; that vehicle's later flights are skipped ("skipped") and the
other vehicles fly on. Then `operation-summary.json` lists every flight and the
separation seen; the operation passes when every flight completed and no two vehicles
lost separation.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from planner.geometry.proxy import GeoOrigin, ProxyError, ProxyMap
from planner.maps.mapfile import loads_map
from planner.mission.mission import Mission
from planner.operations.separation import PAD_LEAD_S   # how long before its start a vehicle may stand on its pad
from planner.outfile import write_text

from .backends import BACKENDS, CONTAINERS, backend_name, require_container_engine, simulator_log, sitl
from .connection import check_url
from .executor import roomy_default_executor
from .flight import Deadlines, FlightResult, fly_mission
from .interrupts import stop_signal_of
from .mission_check import FlightLimits, check_mission_flyable
from .obstacles import body_radius_m
from .progress import ProgressEvent
from .recorder import read_recording
from .separation import Encounter, SeparationMonitor, Thresholds

MODES = ("sequential", "concurrent")
SUMMARY_NAME = "operation-summary.json"
FLOWN = ("completed", "degraded")   # the vehicle came down and may fly its next flight


class OperationError(ValueError):
    """An operation that cannot be flown as given (the message names the flight or option)."""


@dataclass(frozen=True)
class OperationFlight:
    """One mission of an operation: flown by vehicle number `vehicle` (1, 2, ...), taking
    off `start_s` seconds into the operation's clock (or as soon after as it is ready)."""

    name: str
    vehicle: int
    mission: Mission
    start_s: float = 0.0


@dataclass(frozen=True)
class FlownFlight:
    """What became of one flight of the operation. `status`: the flight's ("completed",
    "degraded", "failed", "aborted"), "skipped" (an earlier flight of its vehicle did not
    come down as planned) or "error" (its SITL did not start)."""

    flight: OperationFlight
    vehicle: int                    # the vehicle that flew it (sequential: the one vehicle)
    status: str
    reason: str
    mcap_path: Path | None = None
    sitl: str = ""                  # the URL flown
    started_op_s: float | None = None   # when it was cleared to arm and take off
    ended_op_s: float | None = None
    result: FlightResult | None = None
    battery_start_pct: float | None = None
    battery_landing_pct: float | None = None

    def as_dict(self) -> dict:
        r = self.result
        return {"name": self.flight.name, "vehicle": self.vehicle, "planned_vehicle": self.flight.vehicle,
                "mission": self.flight.mission.name, "status": self.status, "reason": self.reason,
                "mcap": str(self.mcap_path) if self.mcap_path else None, "sitl": self.sitl,
                "start_s": self.flight.start_s, "started_op_s": _round(self.started_op_s),
                "ended_op_s": _round(self.ended_op_s),
                "waypoints_reached": r.waypoints_reached if r else 0, "waypoints_total": self.flight.mission.n,
                "vehicle_time_s": _round(r.vehicle_time_s) if r else None,
                "wall_time_s": _round(r.wall_time_s) if r else None,
                "battery_start_pct": self.battery_start_pct, "battery_landing_pct": self.battery_landing_pct}


@dataclass(frozen=True)
class OperationResult:
    mode: str
    flights: tuple[FlownFlight, ...]
    separation: dict                # SeparationMonitor.report()
    summary_path: Path
    interrupted: str | None = None

    @property
    def failures(self) -> list[str]:
        """One line per problem, each naming the vehicle."""
        lines = [f"operation {self.interrupted}"] if self.interrupted else []
        lines += [f"vehicle {f.vehicle} flight {f.flight.name}: {f.status}" + (f" — {f.reason}" if f.reason else "")
                  for f in self.flights if f.status != "completed"]
        for event in self.separation["events"]:
            a, b = event["vehicles"]
            closest = event["closest"]
            lines.append(f"vehicles {a} and {b}: loss of separation at operation time {event['began_op_s']:.1f} s, "
                         f"closest {closest['horizontal_m']:.1f} m horizontally and "
                         f"{closest['vertical_m']:.1f} m vertically")
        return lines

    @property
    def passed(self) -> bool:
        return not self.failures


class OperationClock:
    """Vehicle seconds since the operation began, as the vehicles live them: each step of
    wall time advances it by the least vehicle time any vehicle heard in that step
    advanced (the slowest simulator: a loaded host runs its simulators below the asked
    speed-up, and wall time times the speed-up then ran ahead of them — a second vehicle
    held for 770 s took off when the first had flown 350); while no vehicle is heard, by
    wall time times the speed-up.

    It starts at 0 when the first vehicle is ready to take off: a planned start time
    counts from the first takeoff, not from the simulators' start-up.
    """

    QUIET_WALL_S = 1.0   # heard within this: the vehicles' clocks rule

    def __init__(self, speedup: float):
        self.speedup = speedup
        self.running = False
        self.started = asyncio.Event()
        self._wall = time.monotonic()
        self._heard_wall = self._wall - 2 * self.QUIET_WALL_S   # nobody heard yet
        self._now = 0.0
        self._last: dict[int, float] = {}      # each vehicle's latest vehicle time
        self._advance: dict[int, float] = {}   # vehicle seconds each advanced since the last step

    def heard(self, vehicle: int, t_s: float) -> None:
        """A fix of `vehicle` at its own time `t_s` (a fresh simulator starts again at 0)."""
        previous = self._last.get(vehicle)
        self._last[vehicle] = t_s
        self._heard_wall = time.monotonic()
        if previous is not None and 0.0 < t_s - previous < 10.0:
            self._advance[vehicle] = self._advance.get(vehicle, 0.0) + t_s - previous

    def start(self) -> None:
        if not self.running:
            self.running, self._wall, self._now = True, time.monotonic(), 0.0
            self._advance.clear()
            self.started.set()

    def now(self) -> float:
        wall = time.monotonic()
        if not self.running:
            self._advance.clear()
            return 0.0
        if wall - self._heard_wall > self.QUIET_WALL_S:
            self._now += (wall - self._wall) * self.speedup
        elif self._advance:
            self._now += min(self._advance.values())
        self._advance.clear()
        self._wall = wall
        return self._now

    async def until(self, op_s: float) -> None:
        """Return at operation time `op_s` (at once before the clock runs: op_s <= 0)."""
        while self.running and self.now() < op_s:
            await asyncio.sleep(min(0.05, max(0.005, (op_s - self._now) / self.speedup)))


def vehicle_lanes(flights: Sequence[OperationFlight], mode: str) -> dict[int, list[OperationFlight]]:
    """The flights each vehicle flies, in order of start time: all on one vehicle (the
    lowest number given) in sequential mode, by vehicle number when concurrent."""
    if mode not in MODES:
        raise OperationError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if not flights:
        raise OperationError("an operation needs at least one flight")
    names = [f.name for f in flights]
    for f in flights:
        if not f.name or names.count(f.name) > 1:
            raise OperationError(f"flight names must be unique and non-empty, got {f.name!r}")
        if isinstance(f.vehicle, bool) or not isinstance(f.vehicle, int) or f.vehicle < 1:
            raise OperationError(f"flight {f.name}: vehicle must be a number 1, 2, ..., got {f.vehicle!r}")
        if not (isinstance(f.start_s, (int, float)) and math.isfinite(f.start_s) and f.start_s >= 0):
            raise OperationError(f"flight {f.name}: start_s must be a number of seconds >= 0, got {f.start_s!r}")
    ordered = sorted(flights, key=lambda f: f.start_s)
    if mode == "sequential":
        return {min(f.vehicle for f in flights): ordered}
    lanes: dict[int, list[OperationFlight]] = {}
    for f in ordered:
        lanes.setdefault(f.vehicle, []).append(f)
    return dict(sorted(lanes.items()))


def lane_backends(backend: str | Sequence[str], vehicles: Sequence[int]) -> dict[int, str]:
    """The SITL backend of each vehicle: "embedded" or a container service for all
    (each its own instance), or one autopilot URL per vehicle."""
    if isinstance(backend, str):
        if backend in BACKENDS:
            return dict.fromkeys(vehicles, backend)
        backend = [backend]
    named = [b for b in backend if b in BACKENDS]
    if named and len(backend) > 1:
        raise OperationError(f"backend {named[0]!r} is given once for every vehicle; several backends are "
                             "autopilot URLs, one per vehicle")
    urls = [check_url(url) for url in backend]
    if len(urls) != len(vehicles):
        raise OperationError(f"{len(vehicles)} vehicle(s) fly at once but {len(urls)} autopilot URL(s) were "
                             "given: each vehicle needs its own autopilot, one URL per vehicle")
    return dict(zip(vehicles, urls))


def flight_file(out_dir: Path, vehicle: int, flight: OperationFlight) -> Path:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in flight.name)
    return Path(out_dir) / f"v{vehicle}-{safe}.mcap"


def battery_levels(path: Path) -> tuple[float | None, float | None]:
    """(remaining % at the first battery sample, at the landing) from a recording: the
    last sample up to its `landed` event, or the lowest when it never landed (an
    autopilot's battery may refill once disarmed)."""
    recording = read_recording(path)
    samples = [(b["t"], b["remaining_pct"]) for b in recording.topic("/vehicle/battery")
               if b.get("remaining_pct") is not None]
    if not samples:
        return None, None
    landed = [e["t"] for e in recording.topic("/flight/event") if e["event"] == "landed"]
    if landed:
        at_landing = [pct for t, pct in samples if t <= landed[-1]] or [samples[0][1]]
        return samples[0][1], at_landing[-1]
    return samples[0][1], min(pct for _, pct in samples)


async def fly_operation(flights: Sequence[OperationFlight], *, mode: str = "sequential", out_dir: Path,
                        backend: str | Sequence[str] = "embedded", speedup: float = 1.0,
                        vehicle_profile: str = "mavic2-ea", autopilot: str = "px4",
                        origin: GeoOrigin | None = None, thresholds: Thresholds = Thresholds(),
                        limits: FlightLimits | None = None, deadlines: Deadlines = Deadlines(),
                        progress: Callable[[OperationFlight, ProgressEvent], None] | None = None,
                        say: Callable[[str], None] | None = None,
                        on_sitl: Callable[[int, str], None] | None = None,
                        map_path: Path | None = None, attachments: dict[str, bytes] | None = None,
                        name: str | None = None, gcs: str | None = None, live=None) -> OperationResult:
    """Fly `flights` as one operation into `out_dir` (one MCAP per flight and
    operation-summary.json); see the module. `origin`: the shared local frame the
    separation monitor measures in (default: the map's origin, else the first flight's
    launch point). `map_path` (a map.json): its polyhedra are solid in the embedded
    simulator and watched by the harness, as `fly --map` does; it is attached to every
    recording with `attachments` (e.g. targets.json). `name` (default: the folder's)
    is recorded in every flight's metadata as `operation`. `gcs`: where every embedded
    vehicle's ground-station link pushes (flighttest.backends.sitl; one port, each
    vehicle its own MAVLink system id, as PX4 SITL instances share 14550). `live` (a
    flighttest.live LiveFeed): one stream of every vehicle, each flight's topics under
    /vehicleN.
    `progress(flight, event)` gets each flight's progress; `say(line)` the operation's
    own news (a flight starting or ending, a battery swap, a loss of separation);
    `on_sitl(vehicle, url)` each SITL as it comes up (e.g. to connect a ground station,
    or for a crash drill to kill it). Bad input (OperationError, MissionError, BadUrl,
    BackendUnavailable) is raised before anything flies."""
    lanes = vehicle_lanes(flights, mode)
    if not (math.isfinite(speedup) and speedup > 0):
        raise OperationError(f"speedup must be a positive number, got {speedup!r}")
    roomy_default_executor()   # several vehicles' MAVSDK calls and SITL starts at once
    backends = lane_backends(backend, list(lanes))
    limits = limits or FlightLimits(autopilot=autopilot)
    for f in flights:
        check_mission_flyable(f.mission, limits)
    if any(b in CONTAINERS for b in backends.values()):
        await require_container_engine()
    trees, attachments = _with_map(map_path, attachments)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    first = min(flights, key=lambda f: f.start_s).mission
    origin = origin or (trees.origin if trees is not None else
                        GeoOrigin(first.launch_lat_deg, first.launch_lon_deg, first.launch_amsl_m))
    operation = _Operation(mode, name or out_dir.resolve().name, out_dir, backends, speedup, vehicle_profile,
                           autopilot, limits, deadlines, progress, say or (lambda line: None), on_sitl, origin,
                           thresholds, map_path, trees, attachments, gcs, live,
                           clock_starter=min(f.start_s for f in flights) <= PAD_LEAD_S)
    tasks = [asyncio.ensure_future(operation.fly_lane(i, v, lane)) for i, (v, lane) in enumerate(lanes.items())]
    interrupted = None
    try:
        await asyncio.wait(tasks)
    except asyncio.CancelledError as cancelled:   # a stop signal: every vehicle is brought home first
        name = stop_signal_of(cancelled)
        interrupted = f"interrupted by {name}" if name else "cancelled"
        for task in tasks:
            task.cancel(name)
        await asyncio.wait(tasks)
        raise
    finally:
        result = _finish(mode, lanes, operation.flown, operation.monitor, out_dir, interrupted)
    bugs = [t.exception() for t in tasks if not t.cancelled() and t.exception() is not None]
    if bugs:
        raise bugs[0]
    return result


@dataclass
class _Operation:
    """What every vehicle's flights share: the options, the clock, the separation board
    and the outcomes so far (per vehicle, as they end)."""

    mode: str
    name: str
    out_dir: Path
    backends: dict[int, str]
    speedup: float
    vehicle_profile: str
    autopilot: str
    limits: FlightLimits
    deadlines: Deadlines
    progress: Callable[[OperationFlight, ProgressEvent], None] | None
    tell: Callable[[str], None]
    on_sitl: Callable[[int, str], None] | None
    origin: GeoOrigin
    thresholds: Thresholds
    map_path: Path | None
    trees: ProxyMap | None
    attachments: dict[str, bytes]
    gcs: str | None = None   # the embedded vehicles' ground-station link (flighttest.backends.sitl)
    live: object = None      # a flighttest.live LiveFeed every flight taps
    clock_starter: bool = True   # some flight takes off within PAD_LEAD_S: the clock starts with it
    clock: OperationClock = field(init=False)
    monitor: SeparationMonitor = field(init=False)
    flown: dict[int, list[FlownFlight]] = field(init=False)

    def __post_init__(self):
        self.clock = OperationClock(self.speedup)
        self.monitor = SeparationMonitor(self.origin, self.thresholds, clock=self.clock.now, speedup=self.speedup,
                                         on_encounter=self.tell_encounter)
        self.flown = {vehicle: [] for vehicle in self.backends}

    async def fly_lane(self, instance: int, vehicle: int, lane: list[OperationFlight]) -> None:
        """One vehicle's flights, one after another; after one that did not come down as
        planned, the rest are skipped."""
        done = self.flown[vehicle]
        try:
            for k, flight in enumerate(lane):
                if done and done[-1].status not in FLOWN:
                    done.append(FlownFlight(flight, vehicle, "skipped", f"not flown: vehicle {vehicle}'s flight "
                                            f"{done[-1].flight.name} ended {done[-1].status}"))
                else:
                    done.append(await self.fly_one(vehicle, instance, flight, swap=k > 0))
        finally:
            # The clock starts at the first takeoff; a vehicle that ended without one (its
            # SITL died before the first heartbeat) would leave the others waiting for
            # it for ever: their start times count from here instead.
            if not self.clock.running:
                self.tell(f"vehicle {vehicle}: ended before any vehicle took off; the operation's clock starts now")
                self.clock.start()

    async def fly_one(self, vehicle: int, instance: int, flight: OperationFlight, swap: bool) -> FlownFlight:
        """A SITL at the flight's home (a fresh battery), the flight flown and recorded as
        `fly` does — held on the ground, ready, until its start time — with its positions
        on the separation board."""
        m, out, where = flight.mission, flight_file(self.out_dir, vehicle, flight), self.backends[vehicle]
        home = (float(m.launch_lat_deg), float(m.launch_lon_deg), float(m.launch_amsl_m))
        if swap and where in BACKENDS:
            self.tell(f"vehicle {vehicle}: battery swap — a fresh {where} SITL, charged, at "
                      f"{home[0]:.6f}, {home[1]:.6f}, {home[2]:.1f} m for {flight.name}")
        elif swap:
            self.tell(f"vehicle {vehicle}: {flight.name} on the same autopilot ({where}), no battery swap")
        metadata = {"backend": backend_name(where), "operation": self.name, "operation_mode": self.mode,
                    "operation_flight": flight.name, "operation_vehicle": str(vehicle),
                    "operation_start_s": f"{flight.start_s:g}",
                    "vehicle_profile": self.vehicle_profile if where == "embedded" else ""}
        started: list[float] = []

        def watch(telemetry) -> None:
            telemetry.position_watchers.append(self.monitor.join(vehicle, flight.name, telemetry.event))
            telemetry.position_watchers.append(lambda state, v=vehicle: self.clock.heard(v, state.t_s))

        async def release() -> None:
            self.clock.start()   # op time 0: the first vehicle ready to take off
            await self.clock.until(flight.start_s)
            started.append(self.clock.now())
            self.tell(f"vehicle {vehicle}: {flight.name} takes off at operation time {started[0]:.1f} s")

        # On its pad only shortly before its start: a vehicle parked at a home from the
        # operation's start sat under another taking off from the same home.
        if flight.start_s > PAD_LEAD_S and self.clock_starter:
            await self.clock.started.wait()
            await self.clock.until(flight.start_s - PAD_LEAD_S)
        async with contextlib.AsyncExitStack() as stack:
            try:
                url = await stack.enter_async_context(sitl(
                    where, home=home, speedup=self.speedup, instance=instance, vehicle=self.vehicle_profile,
                    autopilot=self.autopilot, log_path=simulator_log(out), map_path=self.map_path, gcs=self.gcs,
                    stream_share=1.0 / len(self.backends)))   # this process takes in every vehicle's telemetry
            except RuntimeError as exc:   # SitlError, BackendUnavailable: nothing flew
                self.tell(f"vehicle {vehicle}: {flight.name} not flown: {exc}")
                return FlownFlight(flight, vehicle, "error", f"SITL did not start: {exc}")
            if self.on_sitl is not None:
                self.on_sitl(vehicle, url)
            self.tell(f"vehicle {vehicle}: {flight.name} on {url}")
            progress = self.progress
            try:
                result = await fly_mission(
                    m, url=url, out=out, attachments=self.attachments, metadata=metadata, speedup=self.speedup,
                    progress=(lambda event: progress(flight, event)) if progress else None,
                    deadlines=self.deadlines, process_exit=url.process_exit, limits=self.limits,
                    trees=self.trees, body_radius_m=body_radius_m(where, self.vehicle_profile), telemetry_hook=watch,
                    before_arming=release, live=self.live.tap(f"/vehicle{vehicle}") if self.live else None)
            finally:
                self.monitor.leave(vehicle)
        # Off the event loop: the other vehicles' telemetry keeps flowing meanwhile.
        start_pct, landing_pct = await asyncio.to_thread(battery_levels, out)
        self.tell(f"vehicle {vehicle}: {flight.name} {result.status}" + (f" — {result.reason}" if result.reason else "")
                  + f"; battery {_pct(start_pct)} -> {_pct(landing_pct)} at landing; {out}")
        return FlownFlight(flight, vehicle, result.status, result.reason, out, str(url),
                           started[0] if started else None, self.clock.now(), result, start_pct, landing_pct)

    def tell_encounter(self, encounter: Encounter) -> None:
        s = encounter.first
        self.tell(f"loss of separation: vehicles {s.a.vehicle} ({s.a.flight}) and {s.b.vehicle} ({s.b.flight}) "
                  f"{s.horizontal_m:.1f} m apart horizontally, {s.vertical_m:.1f} m vertically, "
                  f"at operation time {s.op_s:.1f} s")


def _finish(mode: str, lanes: dict[int, list[OperationFlight]], flown: dict[int, list[FlownFlight]],
            monitor: SeparationMonitor, out_dir: Path, interrupted: str | None) -> OperationResult:
    """Every flight's outcome (those a stop or a harness bug cut short "aborted", with
    their recording if they had begun) and the summary file."""
    outcomes: list[FlownFlight] = []
    for vehicle, lane in lanes.items():
        outcomes += flown[vehicle]
        for flight in lane[len(flown[vehicle]):]:
            out = flight_file(out_dir, vehicle, flight)
            why = interrupted or "the harness failed (internal error)"
            outcomes.append(FlownFlight(flight, vehicle, "aborted", why, out if out.exists() else None))
    path = out_dir / SUMMARY_NAME
    result = OperationResult(mode, tuple(outcomes), monitor.report(), path, interrupted)
    summary = {"mode": mode, "passed": result.passed, "interrupted": interrupted, "failures": result.failures,
               "origin": {"lat_deg": monitor.origin.lat_deg, "lon_deg": monitor.origin.lon_deg,
                          "ground_amsl_m": monitor.origin.ground_amsl_m},
               "vehicles": list(lanes), "flights": [f.as_dict() for f in outcomes], "separation": result.separation}
    write_text(path, json.dumps(summary, indent=1))   # whole or not at all
    return result

def _with_map(map_path: Path | None, attachments: dict[str, bytes] | None) -> tuple[ProxyMap | None, dict]:
    """The map of `map_path` (OperationError naming it when unusable) and the
    attachments every recording gets."""
    attachments = dict(attachments or {})
    if map_path is None:
        return None, attachments
    try:
        text = Path(map_path).read_text()
        trees = loads_map(text, source=str(map_path))
    except (OSError, UnicodeDecodeError) as exc:
        raise OperationError(f"map {map_path}: cannot read: {exc}") from None
    except (ProxyError, ValueError) as exc:
        raise OperationError(f"map {exc}") from None
    attachments["map.json"] = text.encode()
    return trees, attachments


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


def _pct(value: float | None) -> str:
    return "?" if value is None else f"{value:.0f} %"
