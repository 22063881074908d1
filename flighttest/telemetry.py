"""Telemetry: the autopilot's MAVLink stream -> vehicle state + MCAP channels.

Raw messages come through MAVSDK's mavlink_direct plugin, so every sample keeps the
vehicle's own timestamp (`time_boot_ms`); messages without one (HEARTBEAT, STATUSTEXT,
BATTERY_STATUS, EXTENDED_SYS_STATE, MISSION_CURRENT) are stamped with the latest vehicle
time seen — after a silence (a lost link) they wait briefly for the first fresh
timestamp, so that what the vehicle says on reconnecting is not stamped with the time
the link was lost. Wall time is never recorded as `log_time`. Flight-mode names come
from MAVSDK's telemetry plugin, which decodes PX4's and ArduPilot's custom modes.

All raw messages arrive through one subscription, in the order the vehicle sent them,
and are handled in batches: MAVSDK's thread appends to an inbox and wakes the event
loop once per batch rather than once per message, which is what lets one harness
process keep up with many vehicles at once (a loop woken per message fell behind, the
kernel dropped datagrams, and unstamped messages processed late in their own queues
were stamped seconds late). Only the vehicle's own MAVLink system id is accepted:
another vehicle heard on the same link (two simulators sending to one port) is
recorded once as `foreign_system` and ignored. Holes in the vehicle time of the
high-rate channels (flighttest.gaps) are recorded as `telemetry_gap` events.
"""
from __future__ import annotations

import asyncio
import json
import math
import time
from collections import deque
from dataclasses import dataclass, field

import msgspec
# The callback form of the plugin (the asyncio wrapper's generator wakes the event loop
# once per message): its callback runs on MAVSDK's thread.
from mavsdk.plugins.mavlink_direct import MavlinkDirect
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.quaternion import QuaternionBase

from .connection import other_systems, watch_callback_overflow
from .gaps import Gap, GapDetector
from .recorder import Recorder
from .sim.config import GCS_TEXT

# Requested stream rates (Hz of vehicle time): ArduPilot streams nothing until asked;
# PX4 and the embedded simulator simply honour SET_MESSAGE_INTERVAL.
STREAM_RATES_HZ = {
    "set_rate_position": 10.0,
    "set_rate_position_velocity_ned": 10.0,
    "set_rate_attitude_euler": 10.0,
    "set_rate_battery": 2.0,
    "set_rate_landed_state": 2.0,
}

STRAGGLER_TIMEOUT_S = 15.0
STATUSTEXT_CHUNK = 50      # characters of text in one STATUSTEXT message
STALE_CLOCK_WALL_S = 0.5   # no timestamped message for this long: the vehicle clock is stale
LANDED_STATES = {0: "UNKNOWN", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKING_OFF", 4: "LANDING"}
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_AUTOPILOT_INVALID = 8
# MAVLink severity (0 emergency .. 7 debug) -> foxglove.Log level (1 debug .. 5 fatal).
LOG_LEVEL = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}
SIM_TRUTH_NAMES = {"POWER_W": "power_w", "THRUST_N": "thrust_n", "WIND_MS": "wind_ms"}
RAW_MESSAGES = ("HEARTBEAT", "SYSTEM_TIME", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                "ATTITUDE", "ATTITUDE_QUATERNION", "SYS_STATUS", "BATTERY_STATUS",
                "EXTENDED_SYS_STATE", "MISSION_CURRENT", "MISSION_ITEM_REACHED",
                "STATUSTEXT", "NAMED_VALUE_FLOAT", "HOME_POSITION",
                "CAMERA_TRIGGER", "CAMERA_IMAGE_CAPTURED", "CAMERA_CAPTURE_STATUS", "GPS_RAW_INT")
# A GPS's horizontal error from its dilution of precision when it reports no accuracy:
# HDOP times a user-equivalent range error of 5 m (a single-frequency receiver).
UERE_M = 5.0
# Camera messages come from the autopilot (CAMERA_TRIGGER) or from a camera component
# (id 100 and up): accepted from any component of the vehicle's system.
CAMERA_MESSAGES = frozenset(("CAMERA_TRIGGER", "CAMERA_IMAGE_CAPTURED", "CAMERA_CAPTURE_STATUS"))
# The recorded channels that stream several times a second: a hole in one is a gap.
GAP_CHANNELS = ("/vehicle/global_position", "/vehicle/local_position", "/vehicle/attitude",
                "/vehicle/battery", "/sim/truth")
IDLE_WAIT_S = 3600.0       # wall: the pump's wait when nothing is held back
MAX_BATCH = 500            # messages handled in one go before the event loop gets a turn


async def _wait_event(event: asyncio.Event, timeout_s: float) -> None:
    """Until `event` is set or `timeout_s` (wall) passes. Not asyncio.wait_for: on Python
    3.11 it swallows a cancellation that comes as the event is set (bpo-42130), and with
    telemetry changing many times a second a stop signal would then often go unheard."""
    waiter = asyncio.ensure_future(event.wait())
    try:
        await asyncio.wait({waiter}, timeout=timeout_s)
    finally:
        waiter.cancel()


@dataclass
class VehicleState:
    """What the ground station currently believes about the vehicle."""

    t_s: float = 0.0                    # vehicle clock: latest time_boot_ms seen
    armed: bool = False
    landed_state: str = "UNKNOWN"
    mode: str = "UNKNOWN"
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_amsl_m: float = math.nan
    alt_rel_m: float = math.nan
    battery_pct: float = math.nan
    mission_current: int = -1
    mission_total: int = 0
    reached: set[int] = field(default_factory=set)
    status_text: str = ""
    status_count: int = 0               # status texts received so far
    gcs_takeover: str = ""              # the last ground-station command the vehicle announced
    gcs_takeover_t_s: float = -math.inf  # and when (vehicle time)
    global_position_ok: bool = False
    home_position_ok: bool = False
    home: tuple[float, float, float] | None = None
    last_heard: float = field(default_factory=time.monotonic)  # wall (monotonic) clock
    heartbeats: int = 0

    # Autopilots that never send EXTENDED_SYS_STATE leave landed_state UNKNOWN: then
    # armed and above 1 m counts as in the air, disarmed near the ground as landed.
    @property
    def in_air(self) -> bool:
        if self.landed_state == "UNKNOWN":
            return self.armed and self.alt_rel_m > 1.0
        return self.landed_state in ("IN_AIR", "TAKING_OFF", "LANDING")

    @property
    def on_ground(self) -> bool:
        if self.landed_state == "UNKNOWN":
            return not self.armed and self.alt_rel_m < 1.0
        return self.landed_state == "ON_GROUND"

    def describe(self) -> str:
        """One line for error messages: the vehicle's last state and status text."""
        alt = "?" if math.isnan(self.alt_rel_m) else f"{self.alt_rel_m:.1f} m"
        battery = "?" if math.isnan(self.battery_pct) else f"{self.battery_pct:.0f} %"
        text = f'"{self.status_text}"' if self.status_text else "none"
        return (f"last state: mode {self.mode}, {'armed' if self.armed else 'disarmed'}, "
                f"{self.landed_state.lower()}, altitude {alt} above home, battery {battery}, "
                + (f"autopilot mission item {self.mission_current + 1} of {self.mission_total} (takeoff and commands "
                   "counted), " if self.mission_total else "no mission on the autopilot, ")
                + f"t={self.t_s:.1f} s; last status text: {text}")


_decode = msgspec.json.Decoder().decode


def _fields(text: str) -> dict:
    """A raw message's fields from MAVSDK's JSON: msgspec (several times faster: every
    message of every vehicle is decoded on the thread that also takes MAVSDK's
    callbacks), the standard library where the text is not strict JSON (NaN)."""
    try:
        return _decode(text)
    except msgspec.DecodeError:
        return json.loads(text)


class Telemetry:
    """Subscribes to one autopilot's streams while in use (`async with`), keeps
    `state` current, records every sample, and wakes `next_update()` waiters."""

    def __init__(self, system, recorder: Recorder, *, mavsdk=None):
        """`mavsdk` (the Mavsdk instance `system` came from): also watch for other
        systems appearing on the link, each recorded once as `foreign_system`."""
        self.state = VehicleState()
        self._recorder = recorder
        self._system = system
        self._mavsdk = mavsdk
        self._direct = MavlinkDirect(system._system)   # the binding's own System under the asyncio one
        self._subscriptions: list = []
        self.system_id: int | None = None    # the vehicle's MAVLink system id: the only one accepted
        self._foreign: set[int] = set()      # other system ids heard (and ignored)
        self._inbox: deque = deque()         # messages from MAVSDK's thread, in arrival order
        self._arrived = asyncio.Event()
        self._wake_pending = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._held: list[tuple] = []         # unstamped messages waiting for a fresh vehicle time
        self._held_since = 0.0
        self._gap_detector = GapDetector(GAP_CHANNELS)
        self.gaps: list[tuple[Gap, bool]] = []   # (gap, during a lost link)
        self._link_lost_at: list[float] = []     # vehicle times of the link_lost events
        self._telemetry = TelemetryAsync(system)
        self._tasks: list[asyncio.Task] = []
        self._changed = asyncio.Event()
        self._clock_wall = 0.0               # wall (monotonic) time of the latest timestamped message
        self._clock_ticked = asyncio.Event()
        self._autopilot_component: int | None = None
        self._preferred: set[str] = set()    # ATTITUDE over ATTITUDE_QUATERNION, BATTERY_STATUS over SYS_STATUS
        self._superseded: set[str] = set()   # the messages these make redundant: not even decoded
        self._truth: dict[str, float | None] = dict.fromkeys(SIM_TRUTH_NAMES.values())
        self._recorded_state: tuple | None = None
        self._last_json: dict[str, str] = {}
        self._stragglers: set[asyncio.Future] = set()
        self._unwatch_overflow = lambda: None
        self._held_text: tuple[int, str, int, float] | None = None  # (id, text, severity, t) of a full chunk
        self.position_watchers: list = []    # called with the state after each new position fix
        self._position_covariance: tuple[list[float], int] = ([0.0] * 9, 0)   # from GPS_RAW_INT

    async def __aenter__(self) -> "Telemetry":
        self._loop = asyncio.get_running_loop()
        self.system_id = await self._system.get_system_id()
        # One subscription per message used, all into the same inbox (MAVSDK hands them
        # on in arrival order): the others are never converted for Python at all.
        self._subscriptions = [self._direct.subscribe_message(name, self._on_mavsdk_message)
                               for name in RAW_MESSAGES]
        self._tasks.append(asyncio.create_task(self._pump_raw()))
        self._tasks.append(asyncio.create_task(self._pump_flight_mode()))
        self._tasks.append(asyncio.create_task(self._pump_health()))
        if self._mavsdk is not None:
            self._tasks.append(asyncio.create_task(self._watch_other_systems()))
        loop = self._loop
        self._unwatch_overflow = watch_callback_overflow(
            lambda line: loop.call_soon_threadsafe(self._callbacks_dropped, line))
        return self

    async def __aexit__(self, *exc) -> None:
        self._unwatch_overflow()
        for subscription in self._subscriptions:
            self._direct.unsubscribe_message(subscription)   # no callback runs after this
        self._subscriptions = []
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks.clear()
        if self._held_text:  # the last text was a full-length chunk: it was whole
            self._status_text(*self._held_text[1:])
        # A MAVSDK call runs on in its executor thread even when nobody waits for it any
        # more; let it end (MAVSDK times out its own calls) before MAVSDK is destroyed.
        if self._stragglers:
            await asyncio.wait(self._stragglers, timeout=STRAGGLER_TIMEOUT_S)

    def outlive(self, task: asyncio.Future) -> None:
        """Keep an abandoned MAVSDK call alive until the end of the connection
        (cancelling it would not stop its thread)."""
        if not task.done():
            task.add_done_callback(lambda t: t.cancelled() or t.exception())  # retrieved
            self._stragglers.add(task)

    async def request_rates(self, timeout_s: float = 3.0) -> list[str]:
        """Ask for the stream rates of STREAM_RATES_HZ; returns the requests that failed
        or did not answer within `timeout_s` (an autopilot may refuse some; the streams
        then keep their own rates)."""
        self._gap_detector.rates_changed()
        calls = {asyncio.ensure_future(getattr(self._telemetry, method)(hz)): f"{method}({hz})"
                 for method, hz in STREAM_RATES_HZ.items()}
        done, pending = await asyncio.wait(calls, timeout=timeout_s)
        self._gap_detector.rates_changed()  # answered or not, the new rates start about now
        failed = [f"{calls[t]}: {t.exception()}" for t in done if t.exception() is not None]
        for task in pending:
            failed.append(f"{calls[task]}: no answer")
            self.outlive(task)
        return failed

    async def next_update(self, timeout_s: float) -> None:
        """Wait until the state changes or `timeout_s` (wall) passes."""
        await _wait_event(self._changed, timeout_s)

    @property
    def recording_failure(self) -> str | None:
        """Why the recording stopped early (a full disk), None while it is written."""
        return self._recorder.failure

    def event(self, name: str, detail: str = "", **fields) -> None:
        """Record a step of the flight story on /flight/event at the current vehicle time
        (`fields`: an event's own extra fields, e.g. a telemetry_gap's channel)."""
        if name == "link_lost":
            self._link_lost_at.append(self.state.t_s)
        self._recorder.write("/flight/event", self.state.t_s, {"event": name, "detail": detail, **fields})

    def degradation(self) -> str | None:
        """Why the recording cannot be trusted whole, or None: the telemetry gaps that no
        lost link (a `link_lost` event within the gap) accounts for."""
        silent = [gap for gap, link_lost in self.gaps if not link_lost]
        if not silent:
            return None
        worst = max(silent, key=lambda gap: gap.length_s)
        return (f"telemetry gaps: {len(silent)} hole(s) in the recording with no lost link to "
                f"explain them; the longest: {worst.describe()}")

    def _notify(self) -> None:
        self._changed.set()
        self._changed = asyncio.Event()

    # -- streams ----------------------------------------------------------------------

    def _on_mavsdk_message(self, message, _user_data) -> None:
        """On MAVSDK's thread: queue the message; wake the loop unless a wake-up is
        already on its way (the batch it drains will hold this message too)."""
        self._inbox.append(message)
        if not self._wake_pending:
            self._wake_pending = True
            self._loop.call_soon_threadsafe(self._wake)

    def _wake(self) -> None:
        self._wake_pending = False
        self._arrived.set()

    async def _pump_raw(self) -> None:
        """Handle the inbox batch by batch, in arrival order."""
        while True:
            wait_s = IDLE_WAIT_S if not self._held else self._held_since + STALE_CLOCK_WALL_S - time.monotonic()
            if not self._inbox:
                await _wait_event(self._arrived, max(0.0, wait_s))
            self._arrived.clear()
            handled = ticked = False
            # What is there now, and no more: under a flood the loop still gets back to the
            # flight stories and the other vehicles' pumps between batches.
            for _ in range(min(len(self._inbox), MAX_BATCH)):
                took, stamped = self._take(self._inbox.popleft())
                handled |= took
                ticked |= stamped
            if self._held and time.monotonic() - self._held_since >= STALE_CLOCK_WALL_S:
                self._release_held()   # no fresh timestamp came: the last known time it is
                handled = True
            if ticked:
                self._clock_ticked.set()
                self._clock_ticked = asyncio.Event()
            if handled:
                self._notify()
            if self._inbox:
                await asyncio.sleep(0)   # the rest in the next batch, after the others' turn

    def _take(self, message) -> tuple[bool, bool]:
        """Handle one raw message; (whether it was the vehicle's and used, whether it
        carried a fresh vehicle time)."""
        name = message.message_name
        if name not in RAW_MESSAGES:
            return False, False
        if message.system_id != self.system_id:
            self._foreign_system(message.system_id)
            return False, False
        if name == "HEARTBEAT" and self._autopilot_component is None:
            if _fields(message.fields_json).get("autopilot") != MAV_AUTOPILOT_INVALID:
                self._autopilot_component = message.component_id
        if message.component_id != self._autopilot_component and name not in CAMERA_MESSAGES:
            return False, False  # cameras, gimbals, companions: not the autopilot
        now = time.monotonic()
        self.state.last_heard = now
        if name in self._superseded:
            return True, False  # a better message says the same (its handler would ignore it)
        handler = getattr(self, f"_on_{name.lower()}")
        text = message.fields_json
        if "time_boot_ms" not in text:
            if self._held or now - self._clock_wall > STALE_CLOCK_WALL_S:
                # The vehicle clock is stale (a silence): wait for a fresh timestamp.
                if not self._held:
                    self._held_since = now
                self._held.append((handler, text))
            else:
                handler(_fields(text))
            return True, False
        if text == self._last_json.get(name):
            return False, False  # the same stamped sample again (e.g. answering a rate request)
        self._last_json[name] = text
        handler(_fields(text))
        self._clock_wall = now
        self._release_held()
        return True, True

    def _release_held(self) -> None:
        held, self._held = self._held, []
        for handler, text in held:
            handler(_fields(text))

    async def _watch_other_systems(self) -> None:
        """MAVSDK keeps another vehicle's messages on a System of its own, so they never
        reach this flight's pump: it is noticed (and recorded) as a new system."""
        new_systems = self._mavsdk.on_new_system()
        try:
            while True:
                for system_id in await other_systems(self._mavsdk, self.system_id):
                    self._foreign_system(system_id)
                await new_systems.__anext__()
        finally:
            await new_systems.aclose()   # unsubscribes now, not whenever it is collected

    def _callbacks_dropped(self, line: str) -> None:
        """MAVSDK's queue to Python overflowed: samples (maybe a mode change or a command's
        answer) were lost on the way in. Recorded, so a review can tell a hole in the
        recording from the vehicle's silence; any hole it left is judged as a gap."""
        self.event("callbacks_dropped", f"MAVSDK (this ground-station process): {line}")

    def _foreign_system(self, system_id: int) -> None:
        if system_id not in self._foreign:   # once per intruder: its messages keep coming
            self._foreign.add(system_id)
            self.event("foreign_system", f"MAVLink system {system_id} heard on this link and ignored: "
                                         f"this flight's vehicle is system {self.system_id}",
                       system_id=system_id)

    def _write(self, topic: str, t_s: float, payload: dict) -> None:
        """Record a sample, and a telemetry_gap event when it ends a hole in its channel."""
        if self._recorder.write(topic, t_s, payload):
            gap = self._gap_detector.feed(topic, t_s)
            if gap is not None:
                self._telemetry_gap(gap)

    def _telemetry_gap(self, gap: Gap) -> None:
        # A hole that a recorded link loss spans is that loss: link_lost ... link_regained
        # already tell it. Only the holes nobody noticed become events of their own.
        link_lost = any(gap.from_s <= t <= gap.to_s for t in self._link_lost_at)
        self.gaps.append((gap, link_lost))
        if not link_lost:
            self.event("telemetry_gap", gap.describe(), channel=gap.channel, from_s=gap.from_s,
                       to_s=gap.to_s, length_s=gap.length_s, threshold_s=gap.threshold_s)

    async def _fresh_clock(self) -> None:
        """Return once the vehicle clock is current: at once while timestamped messages
        flow, else at the next one (at most STALE_CLOCK_WALL_S later)."""
        if time.monotonic() - self._clock_wall > STALE_CLOCK_WALL_S:
            await _wait_event(self._clock_ticked, STALE_CLOCK_WALL_S)

    async def _pump_flight_mode(self) -> None:
        async for mode in self._telemetry.subscribe_flight_mode():
            if mode.name != self.state.mode:
                await self._fresh_clock()
                self.state.mode = mode.name
                self._recorder.write("/vehicle/flight_mode", self.state.t_s, {"mode": mode.name})
                self._notify()

    async def _pump_health(self) -> None:
        async for health in self._telemetry.subscribe_health():
            self.state.global_position_ok = health.is_global_position_ok
            self.state.home_position_ok = health.is_home_position_ok
            self._notify()

    # -- one handler per raw message ---------------------------------------------------

    def _stamp(self, fields: dict) -> float:
        """The message's own vehicle time (time_boot_ms) if it has one; advances the
        vehicle clock. (time_usec is not used: some autopilots fill it with Unix time.)"""
        if "time_boot_ms" in fields:
            t_s = fields["time_boot_ms"] / 1000.0
            self.state.t_s = max(self.state.t_s, t_s)
            return t_s
        return self.state.t_s

    def _record_state(self) -> None:
        s = self.state
        key = (s.armed, s.in_air, s.landed_state)
        if key != self._recorded_state:
            self._recorded_state = key
            self._write("/vehicle/state", s.t_s, {
                "armed": s.armed, "in_air": s.in_air, "landed_state": s.landed_state})

    def _on_heartbeat(self, f: dict) -> None:
        self.state.heartbeats += 1
        self.state.armed = bool(f["base_mode"] & MAV_MODE_FLAG_SAFETY_ARMED)
        self._record_state()

    def _on_system_time(self, f: dict) -> None:
        self._stamp(f)

    def _on_global_position_int(self, f: dict) -> None:
        t = self._stamp(f)
        if f["lat"] == 0 and f["lon"] == 0:
            return  # no position yet: ArduPilot sends zeros until its EKF has an origin
        s = self.state
        s.lat_deg, s.lon_deg = f["lat"] / 1e7, f["lon"] / 1e7
        s.alt_amsl_m, s.alt_rel_m = f["alt"] / 1000.0, f["relative_alt"] / 1000.0
        self._write("/vehicle/global_position", t, {
            "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
            "alt_amsl_m": s.alt_amsl_m, "alt_rel_m": s.alt_rel_m})
        covariance, kind = self._position_covariance
        self._write("/vehicle/location_fix", t, {
            "frame_id": "wgs84", "latitude": s.lat_deg, "longitude": s.lon_deg,
            "altitude": s.alt_amsl_m, "position_covariance": covariance,
            "position_covariance_type": kind})
        for watch in self.position_watchers:
            watch(s)

    def _on_gps_raw_int(self, f: dict) -> None:
        """The receiver's accuracy, for the LocationFix covariance (ENU, m^2): its own
        h_acc / v_acc (mm) where it reports them (type 2, diagonal known), else from
        its dilution of precision (type 1, approximated), else unknown (type 0)."""
        h_acc, v_acc = f.get("h_acc") or 0, f.get("v_acc") or 0
        eph, epv = f.get("eph", 65535), f.get("epv", 65535)
        if f.get("fix_type", 0) < 2:
            self._position_covariance = ([0.0] * 9, 0)
        elif h_acc > 0 and v_acc > 0:
            h, v = (h_acc / 1000.0) ** 2, (v_acc / 1000.0) ** 2
            self._position_covariance = ([h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, v], 2)
        elif 0 < eph < 65535:
            h = (eph / 100.0 * UERE_M) ** 2
            v = (epv / 100.0 * UERE_M) ** 2 if 0 < epv < 65535 else 4.0 * h
            self._position_covariance = ([h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, v], 1)

    def _on_local_position_ned(self, f: dict) -> None:
        self._write("/vehicle/local_position", self._stamp(f), {
            "north_m": f["x"], "east_m": f["y"], "down_m": f["z"],
            "vn_ms": f["vx"], "ve_ms": f["vy"], "vd_ms": f["vz"]})

    def _write_attitude(self, t: float, roll, pitch, yaw, q) -> None:
        self._write("/vehicle/attitude", t, {
            "roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch),
            "yaw_deg": math.degrees(yaw), "qw": q[0], "qx": q[1], "qy": q[2], "qz": q[3]})

    def _on_attitude(self, f: dict) -> None:
        self._preferred.add("ATTITUDE")
        self._superseded.add("ATTITUDE_QUATERNION")
        q = [float(v) for v in QuaternionBase([f["roll"], f["pitch"], f["yaw"]]).q]  # (w, x, y, z), ZYX Euler
        self._write_attitude(self._stamp(f), f["roll"], f["pitch"], f["yaw"], q)

    def _on_attitude_quaternion(self, f: dict) -> None:
        t = self._stamp(f)
        if "ATTITUDE" not in self._preferred:
            q = (f["q1"], f["q2"], f["q3"], f["q4"])
            self._write_attitude(t, *(float(a) for a in QuaternionBase(list(q)).euler), q)

    def _write_battery(self, voltage_v: float, current_a: float | None, remaining: int,
                       consumed_wh: float | None) -> None:
        if voltage_v <= 0 and remaining < 0:
            return  # no reading yet (ArduPilot before its battery monitor's first sample)
        pct = float(remaining) if remaining >= 0 else math.nan
        self.state.battery_pct = pct
        self._write("/vehicle/battery", self.state.t_s, {
            "voltage_v": voltage_v, "current_a": current_a, "remaining_pct": pct,
            "consumed_wh": consumed_wh})

    def _on_battery_status(self, f: dict) -> None:
        self._preferred.add("BATTERY_STATUS")
        self._superseded.add("SYS_STATUS")
        cells = [mv for mv in f.get("voltages", []) + f.get("voltages_ext", [])
                 if 0 < mv < 65535]
        current = f["current_battery"] / 100.0 if f["current_battery"] >= 0 else None
        energy = f.get("energy_consumed", -1)
        self._write_battery(sum(cells) / 1000.0, current, f["battery_remaining"],
                            energy / 36.0 if energy >= 0 else None)  # hJ -> Wh

    def _on_sys_status(self, f: dict) -> None:
        if "BATTERY_STATUS" in self._preferred:
            return
        current = f["current_battery"] / 100.0 if f["current_battery"] >= 0 else None
        self._write_battery(f["voltage_battery"] / 1000.0, current, f["battery_remaining"], None)

    def _on_extended_sys_state(self, f: dict) -> None:
        self.state.landed_state = LANDED_STATES.get(f["landed_state"], "UNKNOWN")
        self._record_state()

    def _on_mission_current(self, f: dict) -> None:
        if f["seq"] != self.state.mission_current:
            self.state.mission_current = f["seq"]
            self._write("/mission/progress", self.state.t_s, {
                "current": f["seq"], "total": self.state.mission_total})

    def _on_mission_item_reached(self, f: dict) -> None:
        self.state.reached.add(f["seq"])

    def _on_statustext(self, f: dict) -> None:
        # A text longer than STATUSTEXT_CHUNK characters comes in chunks sharing an id
        # (chunk_seq 0, 1, ...); a shorter chunk ends it. PX4 sends no empty end chunk, so
        # a full-length chunk may be a whole text: it waits for the next status text.
        msg_id, text = f.get("id", 0), f["text"]
        held = self._held_text
        self._held_text = None
        if held and msg_id == held[0] and f.get("chunk_seq", 0) > 0:
            text = held[1] + text
        elif held:
            self._status_text(*held[1:])
        if msg_id and len(f["text"]) >= STATUSTEXT_CHUNK:
            self._held_text = (msg_id, text, f["severity"], self.state.t_s)
        else:
            self._status_text(text, f["severity"], self.state.t_s)

    def _status_text(self, text: str, severity: int, t_s: float) -> None:
        text = text.strip()  # PX4 pads some texts with tabs or spaces
        self.state.status_text = text
        self.state.status_count += 1
        self._write("/vehicle/status_text", t_s, {
            "level": LOG_LEVEL.get(severity, 0), "message": text,
            "name": "autopilot", "file": "", "line": 0})
        if text.startswith(GCS_TEXT):   # the embedded simulator: a ground station took the flight over
            self.state.gcs_takeover, self.state.gcs_takeover_t_s = text[len(GCS_TEXT):], t_s
            self.event("gcs_command", self.state.gcs_takeover)

    def _on_named_value_float(self, f: dict) -> None:
        key = SIM_TRUTH_NAMES.get(f["name"])
        if key is None:
            return
        self._truth[key] = f["value"]
        if key == "power_w":  # one SimTruth sample per power sample, with the latest others
            self._write("/sim/truth", self._stamp(f), dict(self._truth))

    def _on_camera_trigger(self, f: dict) -> None:
        s = self.state   # no pose in the message: the vehicle's, as last heard
        self._recorder.write("/camera/capture", s.t_s, {
            "source": "CAMERA_TRIGGER", "image_index": f["seq"], "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
            "alt_amsl_m": s.alt_amsl_m, "alt_rel_m": s.alt_rel_m, "qw": None, "qx": None, "qy": None, "qz": None})

    def _on_camera_image_captured(self, f: dict) -> None:
        if f["capture_result"] != 1:
            self.event("camera", f"image {f['image_index']} failed (capture_result {f['capture_result']})")
            return
        q = [float(v) for v in f["q"]]
        if not any(q):   # all zeros: the camera does not know its attitude
            q = [math.nan] * 4
        self._recorder.write("/camera/capture", self._stamp(f), {
            "source": "CAMERA_IMAGE_CAPTURED", "image_index": f["image_index"], "lat_deg": f["lat"] / 1e7,
            "lon_deg": f["lon"] / 1e7, "alt_amsl_m": f["alt"] / 1000.0, "alt_rel_m": f["relative_alt"] / 1000.0,
            "qw": q[0], "qx": q[1], "qy": q[2], "qz": q[3]})

    def _on_camera_capture_status(self, f: dict) -> None:
        self._recorder.write("/camera/status", self._stamp(f), {
            "video_on": f["video_status"] == 1, "image_count": f.get("image_count", 0),
            "recording_time_s": f["recording_time_ms"] / 1000.0})

    def _on_home_position(self, f: dict) -> None:
        self.state.home = (f["latitude"] / 1e7, f["longitude"] / 1e7, f["altitude"] / 1000.0)
