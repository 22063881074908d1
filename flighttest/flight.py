"""The flight story: connect, wait until healthy, upload, arm, take off, fly the mission,
land, disarm — each step with a deadline in vehicle time — recorded to one MCAP file.

A step that does not happen ends the flight with an error naming the step, the vehicle's
last state and its last status text; the vehicle is then commanded to return or land
where that is safe. Flight failures never raise: the FlightResult says what happened.
A bug of the harness (any other exception) goes through the same make-safe path and is
raised afterwards; a cancellation (a stop signal, flighttest.interrupts) commands an
airborne vehicle home and is raised afterwards. Either way the recording is closed with
an outcome (failed: "internal error ..."; aborted: "interrupted by SIGTERM").

Telemetry silence is a lost link, not the end: it is recorded (`link_lost`) and the story
waits, because the vehicle flies its own data-link-loss failsafe out there; when
telemetry resumes (`link_regained`) the story goes on from what the vehicle now does
(a failsafe return is followed down to the landing). The flight is given up only when
the SITL's process is known to have ended (a liveness probe, at once) or the silence
outlasts `Deadlines.link_loss_grace_s`.
"""
from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.exceptions import MavsdkError

from planner.geometry.proxy import ProxyMap
from planner.mission.mission import Mission
from planner.vehicle.paramfile import ParamFileError, ParamValue

from .adapter import Adapter, adapter_for, set_custom_mode
from .connection import ConnectFailed, autopilot_name, connect, route_mavsdk_log
from .executor import roomy_default_executor
from .foxglove import FoxgloveView
from .geofence import FenceWatch, describe_fence, fence_items
from .interrupts import stop_signal_of
from .mission_check import MIN_SPEED_MS, FlightLimits, check_mission_flyable
from .mission_items import MissionItems, mission_items, plan_attachment
from .obstacles import DEFAULT_BODY_RADIUS_M, TrackWatch
from .param_sync import ParamRequest, firmware_version, read_all, record, set_all, skipped_note
from .phase import TURN_S, flight_phase, ground_m, leg_m, remaining
from .progress import ProgressEvent
from .recorder import Recorder
from .telemetry import STREAM_RATES_HZ, Telemetry, VehicleState

FLIGHTTEST_VERSION = "0.1.0"
RETURNING_MODES = ("RETURN_TO_LAUNCH", "LAND")
RETURN_GRACE_S = 2.0
TAKEOVER_LEAD_S = 2.0   # a ground-station command this long before a return started it
LINK_SILENCE_MIN_WALL_S = 1.0   # shorter gaps are a busy host, not a lost link
AWAKE_WALL_S = 0.5              # the link is judged only by a story loop that ran this recently
PROBE_AFTER_WALL_S = 0.2        # ask the liveness probe once telemetry pauses this long
UPLOAD_WALL_S_PER_ITEM = 0.1
# A step's deadline is vehicle time, but a command's round trip is wall time (MAVSDK
# resends an unanswered command after half a second): at a high speed-up a lost ack
# would eat the whole deadline. A step is failed on vehicle time only after this long.
COMMAND_WALL_GRACE_S = 2.0
# Wall seconds an abort gives the autopilot to take its command and show it: whoever sent
# the stop signal may not wait long (`docker stop` sends SIGKILL 10 s after SIGTERM).
ABANDON_WALL_S = 3.0
# What an autopilot given no usable speed flies at (PX4's MPC_XY_CRUISE default).
DEFAULT_CRUISE_SPEED_MS = 5.0


@dataclass(frozen=True)
class Deadlines:
    """How long each step may take, in seconds of vehicle time (except where noted)."""

    connect_s: float = 10.0         # wall: no vehicle clock before the first heartbeat
    healthy_s: float = 120.0
    upload_s: float = 30.0
    arm_s: float = 15.0
    takeoff_s: float = 60.0
    mission_s: float | None = None  # None: twice the geometric estimate + 2 min
    landing_s: float | None = None  # None: from the distance back to launch
    disarm_s: float = 30.0
    # Telemetry silence that counts as a lost link: vehicle seconds, measured on the wall
    # clock at the speed-up (link_lost_s / speedup) and never under LINK_SILENCE_MIN_WALL_S.
    link_lost_s: float = 3.0
    link_loss_grace_s: float = 30.0  # wall: how long a lost link may last before the flight is given up


PARAMS_WALL_S = 120.0   # wall seconds to read (or set) a vehicle's whole parameter list


async def read_parameters(system) -> tuple[dict[str, ParamValue], str, str]:
    """The vehicle's whole parameter list and a line saying so (or why there is none).
    Read before any telemetry subscription starts: MAVSDK, busy with a list of ~1800,
    drops the subscriptions' callbacks queued meanwhile."""
    try:
        params = await asyncio.wait_for(read_all(ParamAsync(system)), PARAMS_WALL_S)
    except Exception as exc:   # MAVSDK's ParamError, a timeout: the flight goes on without them
        return {}, f"the vehicle's parameters could not be read: {_refusal(exc)}", ""
    return params, f"{len(params)} parameters read", await firmware_version(system)


@dataclass(frozen=True)
class FlightResult:
    status: str             # "completed" | "degraded" (flown, but telemetry had gaps) | "failed" | "aborted"
    reason: str
    mcap_path: Path
    waypoints_reached: int
    waypoints_total: int
    vehicle_time_s: float
    wall_time_s: float
    autopilot: str


class FlightError(Exception):
    """A step of the story did not happen (recorded as an `error` event)."""

    def __init__(self, step: str, message: str):
        super().__init__(f"{step}: {message}")
        self.step = step


def estimate_speed_ms(mission: Mission) -> float:
    """The speed the estimates divide by: the mission's cruise speed, no slower than the
    pre-flight check allows; the autopilot's default where it is no speed at all (0,
    negative, NaN: missions that did not go through the check)."""
    speed = mission.cruise_speed_ms
    if not (math.isfinite(speed) and speed > 0):
        return DEFAULT_CRUISE_SPEED_MS
    return max(speed, MIN_SPEED_MS)


def estimate_mission_s(mission: Mission) -> float:
    """Vehicle seconds from the takeoff altitude through every waypoint at cruise speed,
    plus holds and a few seconds per waypoint for braking and turning."""
    here = (mission.launch_lat_deg, mission.launch_lon_deg,
            mission.launch_amsl_m + mission.takeoff_alt_agl)
    speed, total = estimate_speed_ms(mission), 0.0
    for wp in mission.waypoints:
        there = (wp.lat_deg, wp.lon_deg, wp.alt_amsl_m)
        total += leg_m(here, there) / speed + wp.hold_s + TURN_S
        here = there
    return total


def estimate_landing_s(mission: Mission) -> float:
    """Vehicle seconds from reaching the last waypoint (its hold, then back to launch or
    straight down) to landed. MISSION_ITEM_REACHED comes on arrival, before the hold."""
    if not mission.waypoints:
        return mission.takeoff_alt_agl / 0.5
    last = mission.waypoints[-1]
    height = max(last.alt_amsl_m - mission.launch_amsl_m, mission.takeoff_alt_agl)
    distance = 0.0 if mission.end == "land" else leg_m(
        (last.lat_deg, last.lon_deg, 0.0), (mission.launch_lat_deg, mission.launch_lon_deg, 0.0))
    return last.hold_s + distance / estimate_speed_ms(mission) + height / 0.5  # slow final descent


class _Story:
    """One flight, told step by step against one connected autopilot."""

    def __init__(self, system, telemetry: Telemetry, adapter: Adapter, items: MissionItems,
                 mission: Mission, deadlines: Deadlines, speedup: float,
                 progress: Callable[[ProgressEvent], None] | None,
                 process_exit: Callable[[], str | None] | None = None,
                 trees: TrackWatch | None = None):
        self.tel = telemetry
        self.state: VehicleState = telemetry.state
        self.adapter = adapter
        self.items = items
        self.mission = mission
        self.deadlines = deadlines
        self.speedup = speedup
        self.progress = progress
        self.action = ActionAsync(system)
        self.mission_raw = MissionRawAsync(system)
        self.param = ParamAsync(system)
        self.system = system
        self.finished = False
        self._last_progress = 0.0
        self._returning_since: float | None = None
        self.upload_detail = ""
        self.process_exit = process_exit
        self.silence_limit_s = max(LINK_SILENCE_MIN_WALL_S, deadlines.link_lost_s / speedup)
        self.link_lost_t_s: float | None = None  # while the link is down: vehicle time last heard,
        self.link_lost_wall = 0.0                  # and wall (monotonic) time last heard
        self.silent_wall_s = 0.0                   # wall seconds of lost links so far
        self._watched_wall = 0.0                   # when watch_link last ran (wall)
        self.step_under_way = "connected"
        self.trees = trees                         # the map's polyhedra, watched along the track
        self.fence = FenceWatch(mission) if mission.fence or mission.zones else None
        self.flown_m = 0.0                         # along the reported track, in the air
        self._last_fix: tuple[float, float, float] | None = None
        self._been_airborne = False
        self._violation_told = False
        self.making_safe = False
        self.before_arming: Callable[[], Awaitable[None]] | None = None
        self.param_request: ParamRequest | None = None   # what `fly --params` asks to set
        self.recorder: Recorder | None = None            # where the parameter set is recorded
        self.params_now: dict[str, ParamValue] = {}      # the vehicle's, as read and set
        self.params_detail = ""
        self.firmware = ""                               # AUTOPILOT_VERSION's, read with them
        telemetry.position_watchers.append(self._watch_track)

    # -- the story ------------------------------------------------------------------------

    async def run(self) -> None:
        d, s, m = self.deadlines, self.state, self.mission
        refused = await self.tel.request_rates()  # ArduPilot streams nothing until asked
        detail = self.adapter.autopilot + ("; stream rates refused: " + "; ".join(refused) if refused else "")
        await self.step("connected", d.healthy_s, until=lambda: s.t_s > 0, detail=detail)
        await self.step("healthy", d.healthy_s,
                        until=lambda: s.global_position_ok and s.home_position_ok)
        # The mission protocol takes wall time per item (a round trip each), which a
        # sped-up vehicle clock turns into more vehicle seconds.
        upload_s = d.upload_s + UPLOAD_WALL_S_PER_ITEM * self.items.total * self.speedup
        if self.recorder is not None:   # bad input (an unknown name...) stops the flight here
            await self.parameters()
        await self.step("uploaded", upload_s, action=self.upload(), detail=lambda: self.upload_detail)
        if self.recorder is not None and self.params_now:   # with what the upload set (an acceptance radius)
            record(self.recorder, self.params_now, source="mavlink", autopilot=self.adapter.autopilot,
                   version=self.firmware)
        if self.recorder is not None:
            self.tel.event("parameters", self.params_detail)
        if self.before_arming is not None:   # ready on the ground: an operation's start time
            await self.before_arming()
        await self.step("armed", d.arm_s, action=self.arm(), until=lambda: s.armed)
        airborne = lambda: s.in_air and (s.alt_rel_m >= 0.8 * m.takeoff_alt_agl
                                         or s.mission_current > self.items.takeoff_seq)
        in_mission = lambda: s.mode == "MISSION"
        if self.adapter.takeoff_before_mission:  # ArduCopter: GUIDED takeoff, then AUTO
            await self.step("takeoff", d.takeoff_s, action=self.guided_takeoff(), until=airborne)
            await self.step("mission_started", d.arm_s, action=self.mission_raw.start_mission(),
                            until=in_mission)
        else:  # PX4: the mission's own NAV_TAKEOFF
            await self.step("mission_started", d.arm_s, action=self.mission_raw.start_mission(),
                            until=in_mission)
            await self.step("takeoff", d.takeoff_s, until=airborne, abort_if=self.interrupted)
        mission_s = d.mission_s or 2.0 * estimate_mission_s(m) + 120.0
        await self.step("mission_finished", mission_s, until=self.all_waypoints_passed,
                        abort_if=self.interrupted)
        self.finished = True
        landing_s = d.landing_s or 2.0 * estimate_landing_s(m) + 120.0
        await self.step("landed", landing_s, until=lambda: s.on_ground)
        await self.step("disarmed", d.disarm_s, until=lambda: not s.armed)

    async def parameters(self) -> None:
        """Set those `param_request` asks for, checked against the vehicle's own list
        (`params_now`, read by read_parameters) first: ParamFileError, nothing set, for a
        bad one."""
        self.step_under_way = "parameters"
        wall_s = PARAMS_WALL_S
        if not self.params_now:   # read_parameters could not read them
            if self.param_request is not None:   # cannot check or set what was asked: not flown
                raise FlightError("parameters", self.params_detail)
            return
        if self.param_request is not None:
            wanted, skipped = self.param_request.check(self.params_now, self.adapter.autopilot)
            before = self.params_now
            self.params_now = await asyncio.wait_for(set_all(self.param, wanted, before), wall_s)
            changed = [n for n in wanted if before.get(n) != self.params_now[n]]
            self.params_detail += (f"; {self.param_request.where}: {len(wanted)} given, {len(changed)} changed"
                                   + skipped_note(skipped))

    async def upload(self) -> None:
        smallest = min((wp.acceptance_m for wp in self.mission.waypoints), default=1.0)
        notes = []
        for name, value in self.adapter.acceptance_settings(smallest):  # newest name first
            try:
                await self.param.set_param_float(name, value)
                notes = [f"set {name} = {value:g}"]
                if name in self.params_now:
                    self.params_now[name] = ParamValue(float(value), False)
                break
            except MavsdkError as exc:  # the flight still works, with the default radius
                notes.append(f"could not set {name}: {_refusal(exc)}")
        await self.mission_raw.upload_mission([item.to_mavsdk() for item in self.items.items])
        self.state.mission_total = self.items.total
        if self.mission.fence or self.mission.zones:  # after the mission: an autopilot may check it against them
            await self.mission_raw.upload_geofence(fence_items(self.mission))
            for name, value in self.adapter.fence_enable:
                await self.param.set_param_int(name, int(value))
                if name in self.params_now:
                    self.params_now[name] = ParamValue(float(int(value)), True)
            notes.append(describe_fence(self.mission))
        self.upload_detail = "; ".join(notes)

    async def arm(self) -> None:
        if self.adapter.arm_mode is not None:
            await set_custom_mode(self.system, *self.adapter.arm_mode)
        await self.action.arm()

    async def guided_takeoff(self) -> None:
        await self.action.set_takeoff_altitude(self.mission.takeoff_alt_agl)
        await self.action.takeoff()

    def waypoints_passed(self) -> int:
        if self.finished:
            return self.mission.n
        reached = sum(1 for seq in self.items.waypoint_seqs if seq in self.state.reached)
        return max(reached, self.items.waypoints_before(self.state.mission_current))

    def all_waypoints_passed(self) -> bool:
        return self.waypoints_passed() >= self.mission.n

    def interrupted(self) -> str | None:
        """Why the mission cannot go on, if the vehicle has given it up on its own.
        A return or land mode counts once it has lasted RETURN_GRACE_S of vehicle time:
        the mission's own final RTL switches mode a moment before progress reports it."""
        s = self.state
        if s.mode not in RETURNING_MODES:
            self._returning_since = None
        elif self._returning_since is None:
            self._returning_since = s.t_s
        elif s.t_s - self._returning_since >= RETURN_GRACE_S:
            if s.gcs_takeover_t_s >= self._returning_since - TAKEOVER_LEAD_S:   # announced by the
                # embedded simulator's ground-station link as it took the command
                return f"vehicle switched to {self.adapter.mode_label(s.mode)} ({s.gcs_takeover})"
            self.tel.event("failsafe", f"vehicle switched to {s.mode}")
            return f"vehicle switched to {self.adapter.mode_label(s.mode)} (failsafe)"
        if not s.armed:
            # Came down while the link was lost (the landed state may trail the heartbeat).
            if s.mode in RETURNING_MODES and s.alt_rel_m < 1.0:
                self.tel.event("failsafe", f"vehicle switched to {s.mode} and landed")
                return f"vehicle switched to {self.adapter.mode_label(s.mode)} (failsafe) and landed"
            return "vehicle disarmed in flight"
        return None

    def _watch_track(self, s: VehicleState) -> None:
        """Each position fix: the distance flown, and did the vehicle fly into a tree
        since the last one, or leave the geofence? Each first time is recorded as an event."""
        fix = (s.lat_deg, s.lon_deg, s.alt_amsl_m)
        if all(map(math.isfinite, fix)):
            if s.in_air:
                self._been_airborne = True
                if self._last_fix is not None:
                    self.flown_m += leg_m(self._last_fix, fix)
            self._last_fix = fix
        if self.trees is not None and self.trees.collision is None:
            hit = self.trees.advance(s.t_s, s.lat_deg, s.lon_deg, s.alt_amsl_m, airborne=s.in_air)
            if hit is not None:
                x, y, z = hit.map_xyz
                self.tel.event("collision", hit.describe(), polyhedron=hit.name, x_m=x, y_m=y, z_m=z)
        if self.fence is not None and self.fence.breach is None:
            breach = self.fence.advance(s.t_s, s.lat_deg, s.lon_deg, airborne=s.in_air)
            if breach is not None:
                self.tel.event("geofence_breach", breach.describe(), lat_deg=breach.lat_deg,
                               lon_deg=breach.lon_deg, outside_m=breach.outside_m)

    def violation(self) -> str | None:
        """Why the flight failed, once: the recording could not be written any more, or
        the vehicle flew into a tree or out of its fence.
        Once the flight has failed for another reason (making safe), a violation is only
        recorded: the vehicle is followed down all the same."""
        if self._violation_told or self.making_safe:
            return None
        if self.tel.recording_failure:   # the flight goes unrecorded from here: bring it home
            why = self.tel.recording_failure
        elif self.trees is not None and self.trees.collision is not None:
            why = f"collision: the vehicle {self.trees.collision.describe()}"
        elif self.fence is not None and self.fence.breach is not None:
            why = f"geofence breach: the vehicle {self.fence.breach.describe()}"
        else:
            return None
        self._violation_told = True
        return why

    # -- steps ----------------------------------------------------------------------------

    async def step(self, name: str, deadline_s: float, *, action: Awaitable | None = None,
                   until: Callable[[], bool] | None = None,
                   abort_if: Callable[[], str | None] | None = None,
                   detail: str | Callable[[], str] = "") -> None:
        """Run `action` (a MAVSDK call) and wait until `until()` holds, within `deadline_s`
        of vehicle time. Fails on `abort_if()`, on a dead SITL or a link lost for longer
        than its grace period (`watch_link`; the deadline pauses while the link is down),
        or when even the wall clock says the deadline has long passed (a vehicle clock
        that stalls)."""
        s = self.state
        self.step_under_way = name
        start_t = s.t_s if s.t_s > 0 else None
        wall_start, silent_before = time.monotonic(), self.silent_wall_s
        wall_limit = 3.0 * deadline_s / self.speedup + 15.0
        texts_before = s.status_count
        task = asyncio.ensure_future(action) if action is not None else None
        try:
            while True:
                if task is not None and task.done() and task.exception() is not None:
                    await self._explanation_since(texts_before)
                    raise FlightError(name, f"{_refusal(task.exception())}; {s.describe()}")
                if self.watch_link(name):  # no news: nothing to judge, the vehicle flies on its own
                    self.report("link_lost")
                    await self.tel.next_update(0.2)
                    continue
                reached = until is not None and until()
                # The vehicle's own state is the truth: armed is armed, its ack late or not.
                if (task is None or task.done() or reached) and (until is None or reached):
                    break
                why = self.violation() or (abort_if() if abort_if else None)
                if why:
                    raise FlightError(name, f"{why} after waypoint {self.waypoints_passed()} of "
                                            f"{self.mission.n}; {s.describe()}")
                if start_t is None and s.t_s > 0:
                    start_t = s.t_s
                waited = 0.0 if start_t is None else s.t_s - start_t
                wall_waited = time.monotonic() - wall_start - (self.silent_wall_s - silent_before)
                if (waited > deadline_s and wall_waited > COMMAND_WALL_GRACE_S) or wall_waited > wall_limit:
                    raise FlightError(name, f"did not happen within {deadline_s:.0f} s of "
                                            f"vehicle time; {s.describe()}")
                self.report(name)
                await self.tel.next_update(0.2)
        finally:
            if task is not None:
                self.tel.outlive(task)
        self.tel.event(name, detail() if callable(detail) else detail)
        self.report(name, force=True)

    def watch_link(self, step: str) -> bool:
        """Follow the telemetry link; True while it is down. Records `link_lost` after
        `silence_limit_s` of silence and `link_regained` once telemetry with a fresh
        vehicle time resumes; fails `step` when the SITL's process has ended or the link
        stays down longer than the grace period."""
        s, grace = self.state, self.deadlines.link_loss_grace_s
        now = time.monotonic()
        silence = now - s.last_heard
        # After a pause of this loop itself (a starved host, a long MAVSDK call) the
        # messages that came meanwhile may not be handled yet: judge on the next turn.
        awake, self._watched_wall = now - self._watched_wall < AWAKE_WALL_S, now
        ended = self.process_exit() if self.process_exit and silence > PROBE_AFTER_WALL_S else None
        if ended:
            self._link_lost(ended)
            raise FlightError(step, f"no telemetry for {silence:.1f} s: the simulator stopped "
                                    f"responding ({ended}); {s.describe()}")
        if silence > self.silence_limit_s and awake:
            self._link_lost(f"no telemetry for {silence:.1f} s")
        if self.link_lost_t_s is None:
            return False
        if silence <= self.silence_limit_s and s.t_s > self.link_lost_t_s:
            self.silent_wall_s += s.last_heard - self.link_lost_wall
            self.tel.event("link_regained", f"telemetry resumed after {s.t_s - self.link_lost_t_s:.1f} s "
                                            "of vehicle time without it")
            self.link_lost_t_s = None
            return False
        if now - self.link_lost_wall > grace:
            raise FlightError(step, f"link lost: no telemetry for {now - self.link_lost_wall:.0f} s (more "
                                    f"than the {grace:g} s link-loss grace period): the vehicle or "
                                    f"simulator stopped responding; {s.describe()}")
        return True

    def _link_lost(self, detail: str) -> None:
        if self.link_lost_t_s is None:
            self.link_lost_t_s, self.link_lost_wall = self.state.t_s, self.state.last_heard
            self.tel.event("link_lost", detail)

    async def _explanation_since(self, texts_before: int, wait_s: float = 1.0) -> None:
        """A refusal's reason comes as a status text that may trail the COMMAND_ACK:
        give it up to `wait_s` (wall) to arrive. (PX4 sends it before the ACK, but MAVSDK
        4.1 hands STATUSTEXT on about 0.4 s later than other messages.)"""
        give_up = time.monotonic() + wait_s
        while self.state.status_count == texts_before and time.monotonic() < give_up:
            await self.tel.next_update(give_up - time.monotonic())

    def report(self, step: str, *, force: bool = False) -> None:
        now = time.monotonic()
        if self.progress is None or (not force and now - self._last_progress < 0.25):
            return
        self._last_progress = now
        s, m = self.state, self.mission
        passed = self.waypoints_passed()
        here = (s.lat_deg, s.lon_deg, s.alt_amsl_m)
        home = (m.launch_lat_deg, m.launch_lon_deg)
        phase = flight_phase(armed=s.armed, in_air=s.in_air, landed_state=s.landed_state, mode=s.mode,
                             flown_before=self._been_airborne, waypoint=passed, total=m.n,
                             mission_started=passed > 0 or s.mission_current > self.items.takeoff_seq,
                             distance_home_m=ground_m(here[:2], home) if math.isfinite(here[0]) else math.inf) \
            if s.t_s > 0 else ""
        left = remaining(m, here=here, passed=passed, speed_ms=estimate_speed_ms(m)) if s.in_air else None
        self.progress(ProgressEvent(step=step, t_s=s.t_s, mode=self.adapter.mode_label(s.mode),
                                    waypoint=passed, total=m.n,
                                    battery_pct=s.battery_pct, alt_rel_m=s.alt_rel_m,
                                    armed=s.armed, status_text=s.status_text, phase=phase,
                                    flown_m=self.flown_m,
                                    remaining_m=left.distance_m if left else math.nan,
                                    remaining_s=left.time_s if left else math.nan))

    async def make_safe(self, error: FlightError) -> None:
        """After a failure: return (or land, without home, or when the return itself
        did not end) if airborne and still reachable, and follow the vehicle down so the
        recording ends on the ground; disarm on the ground."""
        s = self.state
        self.making_safe = True
        if self.link_lost_t_s is not None:
            return  # nobody to command; the autopilot's own link-loss failsafe applies
        try:
            if s.in_air and error.step == "landed":  # the return did not end: land here
                if s.mode != "LAND":
                    await self.action.land()
                    self.tel.event("failsafe", "commanded LAND")
            elif s.in_air:
                if s.mode not in RETURNING_MODES:
                    home_known = s.global_position_ok and s.home_position_ok
                    await (self.action.return_to_launch() if home_known else self.action.land())
                    self.tel.event("failsafe", "commanded " + ("RTL" if home_known else "LAND"))
                landing_s = self.deadlines.landing_s or 2.0 * estimate_landing_s(self.mission) + 120.0
                returning = [False]

                def taken_over() -> bool:
                    """The return began, then the autopilot's own failsafe held the vehicle
                    (PX4's geofence: Hold outside the fence, 4 s into the RTL)."""
                    returning[0] = returning[0] or s.mode in RETURNING_MODES
                    return returning[0] and s.in_air and s.mode == "HOLD"

                await self.step("landed", landing_s, until=lambda: s.on_ground or taken_over())
                if not s.on_ground:   # land where it is held: PX4 lands outside its fence
                    await self.action.land()
                    self.tel.event("failsafe", "commanded LAND: the return was taken over (mode HOLD)")
                    await self.step("landed", landing_s, until=lambda: s.on_ground)
                await self.step("disarmed", self.deadlines.disarm_s, until=lambda: not s.armed)
            elif s.armed:
                await self.action.disarm()
                self.tel.event("disarmed", "commanded after the failure")
        except Exception as exc:  # a MAVSDK refusal, a missed step, or a bug: the recording still closes
            self.tel.event("error", f"making safe: {exc}")

    async def abandon(self, by: str) -> None:
        """The flight was stopped from outside (`by`: a stop signal's name, "the user") and
        the ground station is going away: command an airborne vehicle home, or disarm one
        still on the ground, and give the autopilot ABANDON_WALL_S to take the command and
        show the return in telemetry (so the recording has it); the vehicle then flies its
        return and lands on its own."""
        s = self.state
        if s.in_air and s.mode not in RETURNING_MODES:
            action, done_when = "RTL", lambda: s.mode in RETURNING_MODES
            call = asyncio.ensure_future(self.action.return_to_launch())
        elif s.armed and not s.in_air:
            action, done_when = "disarm", lambda: not s.armed
            call = asyncio.ensure_future(self.action.disarm())
        else:
            return
        done, _ = await asyncio.wait({call}, timeout=ABANDON_WALL_S)
        if done and call.exception() is None:
            self.tel.event("failsafe" if action == "RTL" else "disarmed",
                           f"commanded {action}: flight aborted by {by}")
            await self._wall_wait(done_when, ABANDON_WALL_S)
        else:
            self.tel.outlive(call)
            problem = _refusal(call.exception()) if done else "no answer"
            self.tel.event("error", f"aborting: {action} not confirmed: {problem}")

    async def _wall_wait(self, condition: Callable[[], bool], wall_s: float) -> None:
        give_up = time.monotonic() + wall_s
        while not condition() and time.monotonic() < give_up:
            await self.tel.next_update(give_up - time.monotonic())


def _aborted_reason(cancelled: asyncio.CancelledError) -> str:
    name = stop_signal_of(cancelled)
    return f"interrupted by {name}" if name else "cancelled by the user"


def _refusal(exc: BaseException) -> str:
    """A MAVSDK error as "what failed: result" (its str() lists every parameter)."""
    result, origin = getattr(exc, "result", None), getattr(exc, "origin", None)
    if result is not None and origin:
        return f"{origin.rstrip('()')} failed: {result.name}"
    return f"{type(exc).__name__}: {exc}"


def _flight_metadata(mission: Mission, url: str, autopilot: str, speedup: float,
                     deadlines: Deadlines, extra: dict[str, str] | None) -> dict[str, str]:
    record = {
        "backend": "url", "url": url, "autopilot": autopilot, "speedup": f"{speedup:g}",
        "vehicle_profile": "", "mission_name": mission.name, "algorithm": mission.algorithm,
        "flighttest_version": FLIGHTTEST_VERSION, "mavsdk_version": mavsdk.__version__,
        "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "deadlines": json.dumps(asdict(deadlines)),
        "stream_rates_hz": json.dumps(STREAM_RATES_HZ),
    }
    record.update({k: str(v) for k, v in (extra or {}).items()})
    return record


async def fly_mission(mission: Mission, *, url: str, out: Path, autopilot: str | None = None,
                      attachments: dict[str, bytes] | None = None,
                      metadata: dict[str, str] | None = None, speedup: float = 1.0,
                      progress: Callable[[ProgressEvent], None] | None = None,
                      deadlines: Deadlines = Deadlines(),
                      process_exit: Callable[[], str | None] | None = None,
                      limits: FlightLimits | None = None, trees: ProxyMap | None = None,
                      body_radius_m: float = DEFAULT_BODY_RADIUS_M,
                      telemetry_hook: Callable[[Telemetry], None] | None = None,
                      before_arming: Callable[[], Awaitable[None]] | None = None,
                      params: ParamRequest | None = None, record_params: bool = True,
                      live=None) -> FlightResult:
    """Fly `mission` on the autopilot at `url` and record it to `out` (MCAP).

    The mission is checked first (flighttest.mission_check, against `limits`, by default
    those of `autopilot` or PX4): one the harness may not fly raises MissionError before
    anything connects or any file is written.
    `autopilot` ("px4" | "ardupilot") overrides the type the heartbeat reports.
    `speedup` only scales the wall-clock backstops; deadlines are in vehicle time.
    `process_exit` (a backend's liveness probe, `SitlUrl.process_exit`) returns None while
    the SITL's process runs and how it ended once it has: telemetry silence is then told
    from a lost link at once; without it a silence ends the flight after the grace period.
    `trees` (the mission's map): a reported position within `body_radius_m` of one of its
    polyhedra fails the flight as a collision (recorded as a `collision` event), whatever
    the autopilot — the embedded simulator given the same map also crashes the vehicle.
    `telemetry_hook` is called with the flight's Telemetry once it streams, before the
    story begins: an operation's separation monitor watches positions and records its
    events through it (flighttest.operation_flight).
    Before the upload the vehicle's parameters are read (all of them, MAVSDK's param
    plugin) and `params` (a parameter file, `fly --params`) set; one the vehicle does not
    have, of another type or out of range raises ParamFileError before anything flies.
    The full set is recorded (attachment `autopilot.params`, metadata `params`) unless
    `record_params` is False. `live` (a flighttest.live tap) is offered every recorded
    message for a viewer watching now; its counts are recorded (metadata `live`)."""
    check_mission_flyable(mission, limits or FlightLimits(autopilot=autopilot or "px4"))
    wall_start = time.monotonic()
    out = Path(out)
    roomy_default_executor()   # MAVSDK's calls queue for its threads otherwise
    route_mavsdk_log()
    recorder = Recorder(out, view=FoxgloveView(mission, trees), live=live)
    status, reason, detected = "failed", "", autopilot or "unknown"
    story: _Story | None = None
    try:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            # An embedded vehicle's url names its MAVLink system id: that vehicle alone is flown.
            system = await connect(sdk, url, timeout_s=deadlines.connect_s,
                                   system_id=getattr(url, "system_id", None))
            detected = autopilot or await autopilot_name(system)
            adapter = adapter_for(detected)
            items = mission_items(mission, adapter)
            recorder.metadata("flight", _flight_metadata(mission, url, detected,
                                                         speedup, deadlines, metadata))
            recorder.attach("mission.plan", plan_attachment(mission, adapter))
            for name, data in (attachments or {}).items():
                recorder.attach(name, data)
            read = await read_parameters(system) if (record_params or params is not None) else ({}, "", "")
            async with Telemetry(system, recorder, mavsdk=sdk) as telemetry:
                if telemetry_hook is not None:
                    telemetry_hook(telemetry)
                watch = TrackWatch(trees, radius_m=body_radius_m) if trees is not None else None
                story = _Story(system, telemetry, adapter, items, mission, deadlines, speedup, progress,
                               process_exit, watch)
                story.before_arming = before_arming
                story.param_request = params
                story.params_now, story.params_detail, story.firmware = read
                story.recorder = recorder if (record_params or params is not None) else None
                try:
                    try:
                        await story.run()
                        # Flown to the end, but a recording with holes nobody noticed is not
                        # a clean pass: "degraded" (fly exits 1, the completed criterion fails).
                        degraded = telemetry.degradation()
                        status, reason = ("degraded", degraded) if degraded else ("completed", "")
                    except FlightError as error:
                        reason = str(error)
                        telemetry.event("error", reason)
                        await story.make_safe(error)
                    except ParamFileError as error:   # bad input: nothing was flown
                        reason = f"parameters: {error}"
                        telemetry.event("error", reason)
                        raise
                    except Exception as exc:  # a bug of the harness: the vehicle is made safe all the same
                        reason = f"internal error in step {story.step_under_way}: {type(exc).__name__}: {exc}"
                        telemetry.event("error", reason)
                        story.progress = None  # the progress display may be what failed
                        await story.make_safe(FlightError(story.step_under_way, reason))
                        raise
                except asyncio.CancelledError as cancelled:  # also while making safe after a failure
                    status, reason = "aborted", _aborted_reason(cancelled) + (f" (after {reason})" if reason else "")
                    await story.abandon(by=stop_signal_of(cancelled) or "the user")
                    raise
                finally:
                    # The outcome reaches the disk before the teardown, which may wait for
                    # MAVSDK calls still under way (a stop signal's sender may not wait).
                    recorder.close(outcome={"status": status, "reason": reason})
    except ConnectFailed as exc:
        reason = f"connect: {exc}"
    except MavsdkError as exc:  # a MAVSDK call outside any step (plugin set-up)
        if not recorder.closed:
            reason = f"MAVSDK: {exc}"
    except asyncio.CancelledError as cancelled:
        if not recorder.closed:
            status, reason = "aborted", _aborted_reason(cancelled)
            if story is None:   # no autopilot had answered: say so rather than leave an empty file unexplained
                reason += f" while connecting to {url}: nothing was recorded"
        raise
    except Exception as exc:
        if not recorder.closed:
            reason = f"internal error: {type(exc).__name__}: {exc}"
        raise
    finally:
        recorder.close(outcome={"status": status, "reason": reason})
    state = story.state if story else None
    return FlightResult(
        status=status, reason=reason, mcap_path=out,
        waypoints_reached=story.waypoints_passed() if story else 0,
        waypoints_total=mission.n, vehicle_time_s=state.t_s if state else 0.0,
        wall_time_s=time.monotonic() - wall_start, autopilot=detected)
