"""MAVLink 2 over UDP between the simulated autopilot and a ground station (MAVSDK).

The simulator binds its own UDP port first and then talks to exactly one ground
station: the one listening on 127.0.0.1:<port> (as PX4 SITL's API link pushes; MAVSDK
`udpin://`), or, with port 0, the first one that sends to the simulator's port (MAVSDK
`udpout://`, no port probed and handed over, so no race for it). Datagrams from anyone
else are ignored: a second harness that reaches this port cannot steer or read another
harness's vehicle. Outgoing messages are packed into datagrams of up to
`MAX_DATAGRAM_BYTES` (flushed after every batch of physics steps and after every
inbound datagram): a small datagram costs the receiver's socket buffer as much as a
full one, so packing lets a busy ground station's default buffer hold tens of times more
messages before the kernel drops any. It presents itself as its
persona says (`flighttest.sim.persona`: PX4 — HEARTBEAT autopilot MAV_AUTOPILOT_PX4,
PX4 custom modes, streams from boot — or ArduCopter — MAV_AUTOPILOT_ARDUPILOTMEGA, Copter
modes, streams off until SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM or the stream-rate
parameters ask, mission item 0 = home), streams telemetry at rates set in vehicle time,
answers commands, parameters and the mission protocol.

Stream rates are vehicle-time rates, so at a speed-up the wall-clock send rate grows;
above the stream budget (`SimConfig.stream_budget_hz`) the periodic streams are thinned
so that MAVSDK and a Python ground station keep up: the others first, by one common
factor, so that global position and the simulator's truth (each POWER_W, one /sim/truth
sample) keep their rates (>= 10 Hz of vehicle time: coverage as flown and the energy
integral do not depend on the speed-up); only where those two alone would take more than
(1 - OTHERS_SHARE) of the budget are they thinned too.
"""
from __future__ import annotations

import math
import select
import socket
import struct
import sys
import time
from collections import deque
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.quaternion import QuaternionBase

from .autopilot import (
    DO_CHANGE_SPEED, MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED, SEVERITY_CRITICAL, MissionItem,
)
from .arducopter import STREAM_GROUPS
from .camera import CAMERA_COMMANDS, Still
from .config import STREAM_BUDGET_HZ
from .energy import GRAVITY
from .persona import PX4, Persona

MAX_DATAGRAM_BYTES = 1400           # under an Ethernet MTU, as PX4 packs its UDP links
SOCKET_BUFFER_BYTES = 1 << 20       # asked for both ways (the kernel caps it at rmem_max/wmem_max)
HEARTBEAT_MAX_WALL_HZ = 20.0
GCS_SILENCE_WALL_S = 2.5       # MAVSDK heartbeats at 1 Hz of wall time: this much silence is a loss
LISTENER_TIMEOUT_WALL_S = 5.0  # nothing at all heard for this long: stream heartbeats only
MISSION_RETRY_WALL_S = 0.5
# PARAM_VALUEs per wall second of a whole-list transfer: an autopilot paces its list by the
# link's bandwidth (PX4 a few per MAVLink loop), and MAVSDK, handed 1800 at once, drops
# the telemetry callbacks queued behind them.
PARAM_LIST_RATE_HZ = 20000.0
FENCE = mavlink.MAV_MISSION_TYPE_FENCE

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS
           | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
GPS_DEPENDENT = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL

# Default stream rates in vehicle-time Hz (PX4's "onboard/normal" link profile, roughly).
DEFAULT_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink.MAVLINK_MSG_ID_ALTITUDE: 4.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_WIND_COV: 1.0,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,  # POWER_W, THRUST_N, WIND_MS: simulator truth
}
PROTECTED = (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)
OTHERS_SHARE = 0.2   # of the budget the other streams keep when the protected ones alone would take it all
TRUTH_NAMES = 3
STREAMED_BY_NAME = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): group
                    for group, (_, names) in STREAM_GROUPS.items() for name in names}


def rates_from_stream_params(param) -> dict[int, float]:
    """ArduPilot's boot-time stream rates: each message at its group's rate (the larger
    of MAV1_<GROUP> and SR0_<GROUP>, Hz); messages of no group stream only when asked."""
    rates = {msg: 0.0 for msg in DEFAULT_RATES_HZ}
    for msg, group in STREAMED_BY_NAME.items():
        rates[msg] = max(param(f"MAV1_{group}"), param(f"SR0_{group}"))
    return rates


@dataclass(frozen=True)
class Thinning:
    """Factors (>= 1) by which stream intervals are stretched: `protected` for global
    position and the truth's POWER_W, `others` for every other stream (and the truth's
    THRUST_N and WIND_MS, which ride with POWER_W when their own schedule allows)."""

    protected: float = 1.0
    others: float = 1.0

    def of(self, msg_id: int) -> float:
        return self.protected if msg_id in PROTECTED else self.others


def stream_thinning(rates_hz: dict[int, float], speedup: float, budget_hz: float = STREAM_BUDGET_HZ) -> Thinning:
    """The Thinning that keeps the wall send rate under `budget_hz` (NAMED_VALUE_FLOAT
    counts once per name), thinning the other streams first (module docstring)."""
    nvf = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
    wall_p = speedup * sum(rates_hz.get(m, 0.0) for m in PROTECTED)
    wall_o = speedup * (sum(r for m, r in rates_hz.items() if m not in PROTECTED)
                        + rates_hz.get(nvf, 0.0) * (TRUTH_NAMES - 1))
    if wall_p + wall_o <= budget_hz:
        return Thinning()
    if wall_p <= budget_hz * (1 - OTHERS_SHARE):
        return Thinning(1.0, max(1.0, wall_o / (budget_hz - wall_p)))
    return Thinning(wall_p / (budget_hz * (1 - OTHERS_SHARE)), max(1.0, wall_o / (budget_hz * OTHERS_SHARE)))


# Commands whose altitude (z) must be a number; NAV_LAND's is ignored (it lands where it is).
POSITIONED_COMMANDS = (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
                       mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_TAKEOFF)


def item_problem(m) -> tuple[int, str] | None:
    """What makes an uploaded mission item unflyable (MAV_MISSION_RESULT, the field and
    value, short enough for one STATUSTEXT), or None:
    non-finite coordinates or altitude, coordinates off the globe. NaN in param1-4 means
    "the autopilot's default" in MAVLink and passes."""
    scale = 1.0 if m.get_type() == "MISSION_ITEM" else 1e-7
    lat, lon = m.x * scale, m.y * scale
    if not math.isfinite(lat) or not -90.0 <= lat <= 90.0:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"latitude {lat!r}"
    if not math.isfinite(lon) or not -180.0 <= lon <= 180.0:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"longitude {lon!r}"
    if m.command in POSITIONED_COMMANDS and not math.isfinite(m.z):
        return mavlink.MAV_MISSION_INVALID_PARAM7, f"altitude {m.z!r}"
    return None


def _int(value: float, default: int = 0) -> int:
    """A command parameter as an integer; MAVSDK leaves unused parameters NaN."""
    return round(value) if math.isfinite(value) else default


def _int_bits_as_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def _float_bits_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


class MavlinkLink:
    """The simulator's side of the link: owns the socket, the stream schedule and the
    mission/parameter transfers."""

    def __init__(self, autopilot, *, gcs_port: int, speedup: float, persona: Persona = PX4,
                 system_id: int = 1, bind_port: int = 0, stream_budget_hz: float = STREAM_BUDGET_HZ,
                 gcs_host: str = "127.0.0.1", rates_hz: dict[int, float] | None = None):
        """`gcs_port`: where the ground station listens (0: whoever sends first), on
        `gcs_host`; `bind_port`: this side's port (0: any free one). Binding fails
        (OSError) on a port already taken: no SO_REUSEADDR, so two simulators never share
        one. `rates_hz`: the streams from boot (default: the persona's)."""
        self.ap = autopilot
        self.persona = persona
        self._text_id = 0          # id of the last chunked status text
        self.speedup = speedup
        self.stream_budget_hz = stream_budget_hz
        self.system_id = system_id
        self.peer: tuple[str, int] | None = (gcs_host, gcs_port) if gcs_port else None
        self._answering_callers = not gcs_port
        self.foreign_datagrams = 0      # from anyone but the peer: ignored
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for option in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            self.sock.setsockopt(socket.SOL_SOCKET, option, SOCKET_BUFFER_BYTES)
        try:
            self.sock.bind(("127.0.0.1", bind_port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self._out = bytearray()         # messages waiting to go out in one datagram
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.mav.robust_parsing = True
        # The camera manager speaks as a component of its own, as a real one does.
        self.camera_mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=mavlink.MAV_COMP_ID_CAMERA)
        self.rates_hz = dict(rates_hz if rates_hz is not None else DEFAULT_RATES_HZ) if persona.streams_from_boot \
            else rates_from_stream_params(autopilot.param)
        self._home_sent = persona.streams_from_boot   # ArduPilot announces home once, unasked
        self.next_due: dict[int, float] = {msg: 0.0 for msg in self.rates_hz}
        self.next_heartbeat_s = 0.0
        self.last_inbound_wall: float | None = None     # last datagram the autopilot accepted
        self.last_datagram_wall: float | None = None    # last datagram at all (even during link_loss)
        self.epoch_unix_us = int(time.time() * 1e6)
        self.sent = 0
        self._upload: dict | None = None
        self._param_queue: deque[str] = deque()   # names of a PARAM_REQUEST_LIST still to send
        self._param_clock = 0.0
        self._last_mode = (autopilot.custom_mode, autopilot.armed)
        self._last_landed = autopilot.landed_state
        self._thinning = stream_thinning(self.rates_hz, speedup, stream_budget_hz)
        self._truth_rest_due = 0.0

    @property
    def uid(self) -> int:
        """AUTOPILOT_VERSION's uid: distinct per running instance (system id and port)."""
        return (self.system_id << 16) | self.local_port

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.flush()
        self.sock.close()

    # ------------------------------------------------------------ transport
    def send(self, message, *, camera: bool = False) -> None:
        """Queue `message` for the peer (it goes out at the next flush, or when the
        datagram being packed is full); `camera`: from the camera's component."""
        if self.ap.downlink_cut or self.peer is None:
            return   # link_loss (out of radio range), or nobody has called yet
        data = message.pack(self.camera_mav if camera else self.mav)
        if len(self._out) + len(data) > MAX_DATAGRAM_BYTES:
            self.flush()
        self._out += data
        self.sent += 1

    def flush(self) -> None:
        """Send the packed messages as one datagram."""
        if not self._out:
            return
        try:
            self.sock.sendto(self._out, self.peer)
        except OSError:
            pass   # nobody listening yet (ICMP port unreachable), a full buffer: like a radio, keep going
        self._out.clear()

    def poll(self, timeout_s: float) -> None:
        """Wait up to `timeout_s` (wall) for datagrams and handle all that arrived."""
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if ready:
            self.receive()

    def receive(self) -> None:
        """Handle every datagram waiting on the socket."""
        while True:
            try:
                data, sender = self.sock.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                break
            except OSError:
                break
            if sender != self.peer and self._answering_callers and not self._peer_alive():
                self.peer = sender   # the first ground station to call (or one after it is gone)
            elif sender != self.peer:
                self._foreign(sender)
                continue
            self.last_datagram_wall = time.monotonic()
            if self.ap.uplink_cut:
                continue
            self.last_inbound_wall = self.last_datagram_wall
            for message in self.mav.parse_buffer(data) or ():
                try:
                    self.handle(message)
                except Exception as exc:   # a malformed message must not bring the vehicle down
                    print(f"flighttest.sim: ignored {message.get_type()}: {exc!r}", file=sys.stderr)
            self.flush()   # answers go out at once

    def _peer_alive(self) -> bool:
        """Whether the peer has sent anything within LISTENER_TIMEOUT_WALL_S (MAVSDK
        heartbeats every second; a link_loss fault does not silence it here)."""
        return (self.last_datagram_wall is not None
                and time.monotonic() - self.last_datagram_wall < LISTENER_TIMEOUT_WALL_S)

    def _foreign(self, sender: tuple[str, int]) -> None:
        self.foreign_datagrams += 1
        if self.foreign_datagrams == 1:   # once: a log line per datagram would flood the log
            print(f"flighttest.sim: ignoring datagrams from {sender[0]}:{sender[1]}: this vehicle "
                  f"answers {self.peer[0]}:{self.peer[1]} only", file=sys.stderr)

    # ------------------------------------------------------------ periodic
    @property
    def time_boot_ms(self) -> int:
        return int(self.ap.time_s * 1000.0)

    @property
    def time_usec(self) -> int:
        return int(self.ap.time_s * 1e6)

    def after_step(self, events=None) -> None:
        """Called after every physics step: the step's events (default: the autopilot's,
        then cleared; with several links the runner takes them once and hands each link
        the same), heartbeats and due streams."""
        now_wall = time.monotonic()
        if self.last_inbound_wall is not None and now_wall - self.last_inbound_wall < GCS_SILENCE_WALL_S:
            self.ap.heard_gcs()
        t = self.ap.time_s
        if events is None:
            events = list(self.ap.events)
            self.ap.events.clear()
        for event in events:
            if event.kind == "text":
                self._send_text(event)
            elif event.kind == "reached":
                self.send(mavlink.MAVLink_mission_item_reached_message(event.seq))
                self.send(self.build(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT))
            elif event.kind == "position":
                self.send(self.build(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))
        self._camera_messages()
        mode = (self.ap.custom_mode, self.ap.armed)
        changed = mode != self._last_mode
        if t >= self.next_heartbeat_s or changed:
            # Mode and arming changes go out at once, as PX4 does.
            self._last_mode = mode
            self.send(self.heartbeat())
            self.next_heartbeat_s = t + max(1.0, self.speedup / HEARTBEAT_MAX_WALL_HZ)
            if changed:
                self.send(self.build(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE))
        if self.ap.landed_state != self._last_landed:
            # A landed-state change goes out at once too: thinned at a speed-up, the 2 Hz
            # stream put takeoff and touchdown up to 2 s of vehicle time late (at 40x the
            # fidelity takeoff phase came out 13 % short), so the flight window would
            # depend on the speed-up.
            self._last_landed = self.ap.landed_state
            self.send(self.build(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE))
        listening = self.listening(now_wall)
        if listening and not self._home_sent:
            self._home_sent = True
            self.send(self.build(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
        for msg_id, due in self.next_due.items():
            # Nobody there (not connected yet, or the harness died): spare the CPU the
            # streams would cost; heartbeats still announce the vehicle.
            if t >= due and listening:
                rate = self.rates_hz[msg_id]
                if rate <= 0.0:
                    continue
                self.next_due[msg_id] = max(due + self._thinning.of(msg_id) / rate, t)
                if msg_id == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
                    self.send(mavlink.MAVLink_named_value_float_message(
                        self.time_boot_ms, b"POWER_W", self.ap.power_w))
                    if t >= self._truth_rest_due:   # THRUST_N and WIND_MS at the others' thinning
                        self._truth_rest_due = max(self._truth_rest_due + self._thinning.others / rate, t)
                        self.send(mavlink.MAVLink_named_value_float_message(
                            self.time_boot_ms, b"THRUST_N", self.ap.state.thrust_n))
                        self.send(mavlink.MAVLink_named_value_float_message(
                            self.time_boot_ms, b"WIND_MS", math.hypot(*self.ap.air)))
                else:
                    self.send(self.build(msg_id))
        self._retry_upload(now_wall)
        self._pump_params(now_wall)

    def listening(self, now_wall: float) -> bool:
        """Whether anyone has been heard lately: streams go out only then."""
        return self.last_datagram_wall is not None and now_wall - self.last_datagram_wall < LISTENER_TIMEOUT_WALL_S

    def _camera_messages(self) -> None:
        """What a camera manager says after this step: per still CAMERA_TRIGGER (the
        autopilot's) and CAMERA_IMAGE_CAPTURED (the camera's, geotagged, with the
        gimbal's attitude in NED); per video start or stop CAMERA_CAPTURE_STATUS."""
        camera = self.ap.camera
        camera.follow(self.ap.time_s, self.ap.state)
        for change in camera.drain():
            boot_ms = int(change.time_s * 1000.0)
            if isinstance(change, Still):
                lat, lon, amsl = self.ap.frame.to_geodetic(*change.position)
                q = [float(v) for v in QuaternionBase([0.0, math.radians(change.pitch_deg), change.yaw]).q]
                self.send(mavlink.MAVLink_camera_trigger_message(int(change.time_s * 1e6), change.index))
                self.send(mavlink.MAVLink_camera_image_captured_message(
                    boot_ms, self.epoch_unix_us + int(change.time_s * 1e6), 1, round(lat * 1e7), round(lon * 1e7),
                    round(amsl * 1000), round((change.position[2] - self.ap.home[2]) * 1000), q, change.index, 1,
                    f"IMG_{change.index:05d}.jpg".encode()), camera=True)
            else:
                self.send(mavlink.MAVLink_camera_capture_status_message(
                    boot_ms, 0, int(change.recording), 0.0, 0, 1e6, change.image_count), camera=True)

    def heartbeat(self):
        ap, persona = self.ap, self.persona
        base = persona.base_mode
        if persona is PX4 and ap.mode.value[0] == 4:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif persona is not PX4 and ap.in_mission_mode:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.wrecked or ap.link_lost or not ap.gps_ok:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            persona.mav_type, persona.mav_autopilot, base, ap.custom_mode, status, 3)

    def build(self, msg_id: int):
        """The current value of one telemetry message."""
        ap, s = self.ap, self.ap.state
        east, north, up = ap.estimated_position
        lat, lon, amsl = ap.frame.to_geodetic(east, north, up)
        rel_up = s.up - ap.home[2]
        heading_deg = math.degrees(s.yaw) % 360.0
        if msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return mavlink.MAVLink_global_position_int_message(
                self.time_boot_ms, round(lat * 1e7), round(lon * 1e7), round(amsl * 1000),
                round(rel_up * 1000), round(s.v_north * 100), round(s.v_east * 100),
                round(-s.v_up * 100), round(heading_deg * 100) % 36000)
        if msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mavlink.MAVLink_local_position_ned_message(
                self.time_boot_ms, north, east, -up, s.v_north, s.v_east, -s.v_up)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return mavlink.MAVLink_attitude_message(
                self.time_boot_ms, s.roll, s.pitch, s.yaw, 0.0, 0.0, s.yaw_rate)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = [float(v) for v in QuaternionBase([s.roll, s.pitch, s.yaw]).q]  # (w, x, y, z), ZYX Euler
            return mavlink.MAVLink_attitude_quaternion_message(
                self.time_boot_ms, *q, 0.0, 0.0, s.yaw_rate, (0.0, 0.0, 0.0, 0.0))
        if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            health = SENSORS
            if not ap.gps_ok:
                health &= ~GPS_DEPENDENT
            if ap.motor_failed:
                health &= ~mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            if ap.battery.state_of_charge <= ap.battery_levels()[0]:
                health &= ~mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
            if ap.arming_problem() is not None:
                health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
            b = ap.battery
            return mavlink.MAVLink_sys_status_message(
                SENSORS, SENSORS, health, 250, round(b.voltage_v * 1000), round(b.current_a * 100),
                self._remaining_percent(), 0, 0, 0, 0, 0, 0)
        if msg_id == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
            if not ap.gps_ok:   # receiver lost: no fix, no position
                return mavlink.MAVLink_gps_raw_int_message(
                    self.time_usec, mavlink.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 0, 65535, 0)
            return mavlink.MAVLink_gps_raw_int_message(
                self.time_usec, mavlink.GPS_FIX_TYPE_3D_FIX, round(lat * 1e7), round(lon * 1e7),
                round(amsl * 1000), 70, 100,
                round(s.ground_speed * 100), round(math.degrees(math.atan2(s.v_east, s.v_north)) % 360 * 100),
                16, round(amsl * 1000), 500, 800, 150, 0, 0)
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            h_lat, h_lon, h_amsl = ap.frame.to_geodetic(*ap.home)
            return mavlink.MAVLink_home_position_message(
                round(h_lat * 1e7), round(h_lon * 1e7), round(h_amsl * 1000),
                ap.home[1], ap.home[0], -ap.home[2], (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, self.time_usec)
        if msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_MC, ap.landed_state)
        if msg_id == mavlink.MAVLINK_MSG_ID_BATTERY_STATUS:
            b = ap.battery
            cells = ap.profile.battery_cells
            cell_mv = round(b.voltage_v / cells * 1000)
            voltages = tuple([cell_mv] * cells + [65535] * (10 - cells))
            consumed_mah = round(b.consumed_j / max(b.voltage_v, 1.0) / 3.6)
            seconds_left = round((b.capacity_wh * 3600 - b.consumed_j) / max(ap.power_w, 1.0))
            return mavlink.MAVLink_battery_status_message(
                0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500, voltages,
                round(b.current_a * 100), consumed_mah, round(b.consumed_j / 100), self._remaining_percent(),
                seconds_left, self._charge_state(), (0, 0, 0, 0), 0, 0)
        if msg_id == mavlink.MAVLINK_MSG_ID_VFR_HUD:
            throttle = round(100 * s.thrust_n / (ap.profile.max_thrust_to_weight * ap.profile.mass_kg * GRAVITY))
            return mavlink.MAVLink_vfr_hud_message(
                s.ground_speed, s.ground_speed, round(heading_deg) % 360, throttle, amsl, s.v_up)
        if msg_id == mavlink.MAVLINK_MSG_ID_ALTITUDE:
            return mavlink.MAVLink_altitude_message(
                self.time_usec, amsl, amsl, s.up, rel_up, s.up, s.up)
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_CURRENT:
            mission_mode = 1 if ap.in_mission_mode else 0
            return mavlink.MAVLink_mission_current_message(
                ap.mission_seq, len(ap.mission), ap.mission_state, mission_mode)
        if msg_id == mavlink.MAVLINK_MSG_ID_WIND_COV:
            gust = ap.config.wind.gust_ms
            return mavlink.MAVLink_wind_cov_message(
                self.time_usec, ap.air[1], ap.air[0], 0.0, gust * gust, 0.0, amsl, 0.5 + gust, 0.5)
        if msg_id == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME:
            return mavlink.MAVLink_system_time_message(self.epoch_unix_us + self.time_usec, self.time_boot_ms)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            persona = self.persona
            (major, minor, patch), version_type = getattr(self.ap, "firmware_version",
                                                          (persona.version, persona.version_type))
            sw = (major << 24) | (minor << 16) | (patch << 8) | version_type
            if persona is PX4:
                return mavlink.MAVLink_autopilot_version_message(
                    persona.capabilities, sw, sw, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8, 0x26ac, 0x0011,
                    self.uid, bytes(18))
            return mavlink.MAVLink_autopilot_version_message(
                persona.capabilities, sw, 0, 0, 0, b"embedded", b"\0" * 8, b"\0" * 8, 0, 0,
                self.uid, bytes(18))
        raise KeyError(msg_id)

    def _remaining_percent(self) -> int:
        return max(0, min(100, round(self.ap.reported_state_of_charge() * 100)))

    def _charge_state(self) -> int:
        soc = self.ap.battery.state_of_charge
        low, critical, emergency = self.ap.battery_levels()
        if soc <= emergency:
            return mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
        if soc <= critical:
            return mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
        if soc <= low:
            return mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        return mavlink.MAV_BATTERY_CHARGE_STATE_OK

    # ------------------------------------------------------------ inbound
    def handle(self, m) -> None:
        kind = m.get_type()
        target = getattr(m, "target_system", 0)
        if target not in (0, self.system_id):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(m)
        elif kind == "TIMESYNC" and m.tc1 == 0:
            self.send(mavlink.MAVLink_timesync_message(int(self.ap.time_s * 1e9), m.ts1))
        elif kind.startswith("PARAM_"):
            self._param(m)
        elif kind.startswith("MISSION_"):
            self._mission(m)
        elif kind == "SET_MODE":
            self._set_mode_message(m)
        elif kind == "REQUEST_DATA_STREAM":
            self._request_data_stream(m)

    def _set_mode_message(self, m) -> None:
        """SET_MODE (the message, not the command): custom_mode as the HEARTBEAT has it."""
        if self.persona is PX4:
            mode = self.persona.mode_for_command((m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF)
        else:
            mode = self.persona.mode_for_command(m.custom_mode, 0)
        if mode is not None:
            self.ap.command_set_mode(mode)

    def _request_data_stream(self, m) -> None:
        """REQUEST_DATA_STREAM (ArduPilot's stream groups; id 0: all of them)."""
        for group, (stream_id, _) in STREAM_GROUPS.items():
            if m.req_stream_id in (0, stream_id) and stream_id:
                rate = float(m.req_message_rate) if m.start_stop else 0.0
                for msg, of in STREAMED_BY_NAME.items():
                    if of == group:
                        self.rates_hz[msg] = min(50.0, rate)
                        self.next_due[msg] = self.ap.time_s
        self._thinning = stream_thinning(self.rates_hz, self.speedup, self.stream_budget_hz)

    def _ack(self, m, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _command(self, m) -> None:
        ap = self.ap
        c = m.command
        p = (m.param1, m.param2, m.param3, m.param4)
        if m.get_type() == "COMMAND_INT":
            p5, p6, p7 = m.x * 1e-7, m.y * 1e-7, m.z
        else:
            p5, p6, p7 = m.param5, m.param6, m.param7
        result = MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = ap.command_arm(p[0] >= 0.5, force=_int(p[1]) == 21196)
        elif c == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = ap.command_takeoff(p7)
        elif c == mavlink.MAV_CMD_DO_SET_MODE:
            mode = self.persona.mode_for_command(_int(p[1]), _int(p[2]))
            result = ap.command_set_mode(mode) if mode is not None else MAV_RESULT_DENIED
        elif c == mavlink.MAV_CMD_MISSION_START:
            result = ap.command_mission_start(_int(p[0]))
        elif c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = ap.command_return()
        elif c == mavlink.MAV_CMD_NAV_LAND:
            result = ap.command_land()
        elif c == mavlink.MAV_CMD_DO_REPOSITION:
            result = ap.command_reposition(p5, p6, p7)
        elif c == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            result = ap.command_hold()
        elif c == DO_CHANGE_SPEED:
            result = ap.command_change_speed(p[1])
        elif c == mavlink.MAV_CMD_DO_SET_HOME:
            result = ap.command_set_home(p[0] >= 0.5, p5, p6, p7)
            if result == MAV_RESULT_ACCEPTED and self.persona is not PX4:
                self._ack(m, result)
                self.send(self.build(mavlink.MAVLINK_MSG_ID_HOME_POSITION))   # ArduPilot tells at once
                return
        elif c == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            result = MAV_RESULT_ACCEPTED if ap.set_mission_current(_int(p[0])) else MAV_RESULT_DENIED
        elif c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(_int(p[0]), p[1])
        elif c in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                   mavlink.MAV_CMD_GET_HOME_POSITION):
            msg_id = {mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                      mavlink.MAV_CMD_GET_HOME_POSITION: mavlink.MAVLINK_MSG_ID_HOME_POSITION}.get(c, _int(p[0]))
            try:
                reply = self.build(msg_id)
            except KeyError:
                result = MAV_RESULT_UNSUPPORTED
            else:
                self._ack(m, MAV_RESULT_ACCEPTED)
                self.send(reply)
                return
        elif c in CAMERA_COMMANDS:   # a camera or gimbal command outside a mission: acted on at once
            ap.camera.run_item(c, (*p, p5, p6, p7), ap.time_s, ap.state)
        elif c == mavlink.MAV_CMD_INJECT_FAILURE:
            unit = {mavlink.FAILURE_UNIT_SENSOR_GPS: "gps_loss", mavlink.FAILURE_UNIT_SYSTEM_MOTOR: "motor_failure",
                    mavlink.FAILURE_UNIT_SYSTEM_BATTERY: "battery_low"}.get(_int(p[0]))
            if unit is None:
                result = MAV_RESULT_UNSUPPORTED
            else:
                result = ap.command_inject_failure(unit, present=_int(p[1]) != mavlink.FAILURE_TYPE_OK)
        else:
            result = MAV_RESULT_UNSUPPORTED
        self._ack(m, result)
        if self.persona is not PX4:
            self._flush_texts()    # ArduPilot says why ("Arm: ...") right after its ack

    def _flush_texts(self) -> None:
        """Send the status texts the autopilot has said so far, ahead of the next step."""
        texts = [e for e in self.ap.events if e.kind == "text"]
        self.ap.events[:] = [e for e in self.ap.events if e.kind != "text"]
        for event in texts:
            self._send_text(event)

    def _send_text(self, event) -> None:
        """One STATUSTEXT, or for a text longer than its 50 bytes, numbered chunks of
        one id as MAVLink 2 allows (PX4 does the same); the last chunk is short or
        NUL-padded, which tells the receiver the text ends there."""
        data = event.text.encode()[:250]
        if len(data) <= 50:
            self.send(mavlink.MAVLink_statustext_message(event.severity, data, 0, 0))
            return
        self._text_id = self._text_id % 65535 + 1
        for seq, start in enumerate(range(0, len(data) + 1, 50)):
            self.send(mavlink.MAVLink_statustext_message(event.severity, data[start:start + 50],
                                                         self._text_id, seq))

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in DEFAULT_RATES_HZ:
            return MAV_RESULT_UNSUPPORTED if msg_id != mavlink.MAVLINK_MSG_ID_HEARTBEAT else MAV_RESULT_ACCEPTED
        if interval_us < 0:
            self.rates_hz[msg_id] = 0.0
        elif interval_us == 0 or not math.isfinite(interval_us):
            default = DEFAULT_RATES_HZ if self.persona.streams_from_boot else \
                rates_from_stream_params(self.ap.param)
            self.rates_hz[msg_id] = default[msg_id]
        else:
            self.rates_hz[msg_id] = min(50.0, 1e6 / interval_us)
        self.next_due[msg_id] = self.ap.time_s
        self._thinning = stream_thinning(self.rates_hz, self.speedup, self.stream_budget_hz)
        return MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------ parameters
    def _param_value(self, name: str, as_name: str | None = None) -> None:
        """PARAM_VALUE of `name` (called `as_name`: a later release's name for it)."""
        index = self._param_index()
        param = self.ap.params[name]
        value = param.value
        if as_name is not None:
            value = self.ap.get_param(as_name)
        elif param.is_int and self.persona.params_bytewise:
            value = _int_bits_as_float(param.value)
        kind = param.mav_type if as_name is None else mavlink.MAV_PARAM_TYPE_REAL32   # ArduPilot: INT8/16 too
        self.send(mavlink.MAVLink_param_value_message(
            (as_name or name).encode(), value, kind, len(index), index[name]))

    def _pump_params(self, now_wall: float) -> None:
        """Send the list's next PARAM_VALUEs, PARAM_LIST_RATE_HZ of them per wall second."""
        if not self._param_queue:
            return
        due = int((now_wall - self._param_clock) * PARAM_LIST_RATE_HZ)
        if due <= 0:
            return
        for _ in range(min(due, len(self._param_queue))):
            self._param_value(self._param_queue.popleft())
        self._param_clock += due / PARAM_LIST_RATE_HZ
        self.flush()

    def _param_index(self) -> dict[str, int]:
        """Each parameter's index (the table's order, fixed from boot), as param_index says."""
        if len(getattr(self, "_index", ())) != len(self.ap.params):
            self._index = {name: i for i, name in enumerate(self.ap.params)}
        return self._index

    def _param(self, m) -> None:
        kind = m.get_type()
        names = list(self.ap.params)
        if kind == "PARAM_REQUEST_LIST":   # sent paced, from the next steps on (_pump_params)
            self._param_queue = deque(names)
            self._param_clock = time.monotonic() - 1.0 / PARAM_LIST_RATE_HZ
            self._pump_params(time.monotonic())
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id if m.param_index < 0 else (names[m.param_index] if m.param_index < len(names) else "")
            if name in self.ap.params:
                self._param_value(name)
            elif self.ap.get_param(name) is not None:
                self._param_value(self.ap.set_param(name, self.ap.get_param(name)), as_name=name)
        elif kind == "PARAM_SET" and self.ap.get_param(m.param_id) is not None and not math.isfinite(m.param_value):
            self._param_value(m.param_id)   # refused: the value stays, and says so
        elif kind == "PARAM_SET" and self.ap.get_param(m.param_id) is not None:
            if m.param_type == mavlink.MAV_PARAM_TYPE_REAL32 or not self.persona.params_bytewise:
                value = float(m.param_value)
            else:
                value = float(_float_bits_as_int(m.param_value))
            name = self.ap.set_param(m.param_id, value)
            self._param_value(name, as_name=None if name == m.param_id else m.param_id)

    # ------------------------------------------------------------ missions
    def _mission(self, m) -> None:
        kind = m.get_type()
        mission_type = getattr(m, "mission_type", 0)
        src = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "MISSION_COUNT":
            self._upload = {"type": mission_type, "count": m.count, "items": [], "src": src,
                            "asked_wall": 0.0, "tries": 0}
            if m.count == 0:
                self._finish_upload()
            else:
                self._request_next()
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._upload is not None:
            up = self._upload
            if m.seq != len(up["items"]):
                self._request_next()
                return
            problem = item_problem(m)
            if problem is not None:
                # Refused as an autopilot does, rather than flying (or dying on) a NaN.
                result, text = problem
                self._upload = None
                self.ap.say(f"Mission rejected: item {m.seq} {text}", SEVERITY_CRITICAL)
                self.send(mavlink.MAVLink_mission_ack_message(*up["src"], result, mission_type))
                return
            if kind == "MISSION_ITEM":
                x, y = round(m.x * 1e7), round(m.y * 1e7)
            else:
                x, y = m.x, m.y
            up["items"].append(MissionItem(m.seq, m.frame, m.command, m.current, m.autocontinue,
                                           m.param1, m.param2, m.param3, m.param4, x, y, m.z, mission_type))
            if len(up["items"]) == up["count"]:
                self._finish_upload()
            else:
                self._request_next()
        elif kind == "MISSION_REQUEST_LIST":
            count = {0: len(self.ap.mission), FENCE: len(self.ap.fence_items)}.get(mission_type, 0)
            self.send(mavlink.MAVLink_mission_count_message(*src, count, mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and mission_type == FENCE \
                and 0 <= m.seq < len(self.ap.fence_items):
            i = self.ap.fence_items[m.seq]
            self.send(mavlink.MAVLink_mission_item_int_message(
                *src, i.seq, i.frame, i.command, 0, i.autocontinue, i.param1, i.param2, i.param3, i.param4,
                i.x, i.y, i.z, FENCE))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mission_type == 0 and 0 <= m.seq < len(self.ap.mission):
                i = self.ap.mission[m.seq]
                if m.seq == 0 and self.persona.home_is_item0:   # item 0 is where home is now
                    h_lat, h_lon, h_amsl = self.ap.frame.to_geodetic(*self.ap.home)
                    i = MissionItem(0, 0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                                    round(h_lat * 1e7), round(h_lon * 1e7), h_amsl)
                self.send(mavlink.MAVLink_mission_item_int_message(
                    *src, i.seq, i.frame, i.command, int(i.seq == self.ap.mission_seq), i.autocontinue,
                    i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z, 0))
            else:
                self.send(mavlink.MAVLink_mission_ack_message(
                    *src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type))
        elif kind == "MISSION_CLEAR_ALL":
            if mission_type in (0, mavlink.MAV_MISSION_TYPE_ALL):
                self.ap.set_mission(())
            if mission_type in (FENCE, mavlink.MAV_MISSION_TYPE_ALL):
                self.ap.set_fence(())
            self.send(mavlink.MAVLink_mission_ack_message(*src, mavlink.MAV_MISSION_ACCEPTED, mission_type))
        elif kind == "MISSION_SET_CURRENT":
            if self.ap.set_mission_current(m.seq):
                self.send(self.build(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT))

    def _request_next(self) -> None:
        up = self._upload
        up["asked_wall"] = time.monotonic()
        self.send(mavlink.MAVLink_mission_request_int_message(*up["src"], len(up["items"]), up["type"]))

    def _finish_upload(self) -> None:
        up, self._upload = self._upload, None
        if up["type"] == 0:
            self.ap.set_mission(tuple(up["items"]))
        elif up["type"] == FENCE:
            problem = self.ap.set_fence(tuple(up["items"]))
            if problem is not None:   # refused whole, as PX4 and ArduPilot refuse a malformed fence
                self.ap.say(f"Geofence rejected: {problem}", SEVERITY_CRITICAL)
                self.send(mavlink.MAVLink_mission_ack_message(*up["src"], mavlink.MAV_MISSION_ERROR, FENCE))
                return
        self.send(mavlink.MAVLink_mission_ack_message(*up["src"], mavlink.MAV_MISSION_ACCEPTED, up["type"]))
        if up["type"] == 0:
            self.send(self.build(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT))

    def _retry_upload(self, now_wall: float) -> None:
        up = self._upload
        if up is None or now_wall - up["asked_wall"] < MISSION_RETRY_WALL_S:
            return
        up["tries"] += 1
        if up["tries"] > 5:
            self._upload = None
            return
        self._request_next()
