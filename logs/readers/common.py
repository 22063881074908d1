"""What every autopilot-log reader shares: columns into channels, the vehicle state and
its events from the log's own arming and land detector, flight-mode names, the mission
as a QGroundControl .plan, the parameters per the shared contract, GPS fix quality, and
the FlightLog itself."""
from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from planner.vehicle.paramfile import ParamValue, format_qgc_params

from ..errors import LogError
from ..flight_record import KNOWN_TOPICS, Channel, FlightLog, plan_camera

# PX4 vehicle_status.nav_state -> MAVSDK FlightMode names (what our recordings carry).
PX4_NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "MISSION", 4: "HOLD", 5: "RETURN_TO_LAUNCH",
                  10: "ACRO", 12: "LAND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STABILIZED",
                  17: "TAKEOFF", 18: "LAND", 19: "FOLLOW_ME", 20: "LAND", 21: "ORBIT", 22: "TAKEOFF"}
# ArduPilot's custom modes, as MAVSDK names them where it does (flighttest/adapter.py's
# mode_names, reversed); other modes keep ArduPilot's name.
ARDUCOPTER_MODES = {0: "STABILIZED", 1: "ACRO", 2: "ALTCTL", 3: "MISSION", 4: "OFFBOARD", 5: "HOLD",
                    6: "RETURN_TO_LAUNCH", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
                    15: "AUTOTUNE", 16: "POSCTL", 17: "BRAKE", 18: "THROW", 20: "GUIDED_NOGPS",
                    21: "SMART_RTL", 23: "FOLLOW", 24: "ZIGZAG", 27: "AUTO_RTL"}
ARDUPLANE_MODES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZED", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB",
                   7: "CRUISE", 8: "AUTOTUNE", 10: "MISSION", 11: "RETURN_TO_LAUNCH", 12: "HOLD",
                   13: "TAKEOFF", 15: "OFFBOARD", 17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER",
                   20: "QLAND", 21: "QRTL", 22: "QAUTOTUNE", 23: "QACRO", 24: "THERMAL"}


def ardupilot_mode(vehicle: str, number: int) -> str:
    modes = ARDUPLANE_MODES if "plane" in vehicle.lower() else ARDUCOPTER_MODES
    return modes.get(int(number), f"MODE_{int(number)}")


def channel(topic: str, t, **columns) -> Channel:
    """A channel from a time column and value columns, sorted by time (stable)."""
    t = np.asarray(t, dtype=float)
    order = np.argsort(t, kind="stable")
    cols = {}
    for name, values in columns.items():
        arr = np.asarray(values)
        if arr.dtype.kind in "iuf":
            arr = arr.astype(float)
        cols[name] = arr[order]
    return Channel(topic, "", t[order], cols)


def on_change(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Indices where `values` differs from the sample before (the first always)."""
    values = np.asarray(values)
    if not len(values):
        return np.zeros(0, dtype=int)
    return np.flatnonzero(np.concatenate([[True], values[1:] != values[:-1]]))


def held(at: np.ndarray, t: np.ndarray, values, before):
    """`values` (at sorted times `t`) sample-and-hold at times `at`; `before` ahead of
    the first sample."""
    vals = np.asarray(values)
    if not len(vals):
        return np.full(len(at), before)
    idx = np.searchsorted(t, at, side="right") - 1
    out = vals[np.clip(idx, 0, None)].copy()
    out[idx < 0] = before
    return out


def state_channel(armed_t, armed, landed_t=None, landed=None) -> tuple[Channel | None, Channel | None]:
    """/vehicle/state from the log's arming state and (when it has one) its land
    detector, sampled at every change of either; and /flight/event armed, takeoff,
    landed, disarmed at those changes. A log without a land detector gets no in_air
    column: the flight window then comes from the events or the height (logs.track)."""
    armed_t, armed = np.asarray(armed_t, dtype=float), np.asarray(armed, dtype=bool)
    have_land = landed_t is not None and len(landed_t)
    times = [armed_t] + ([np.asarray(landed_t, dtype=float)] if have_land else [])
    at = np.unique(np.concatenate(times)) if any(len(x) for x in times) else np.zeros(0)
    if not len(at):
        return None, None
    a = held(at, armed_t, armed, False).astype(bool)
    cols = {"armed": a}
    events_t, events = [], []
    for i in on_change(at, a)[1 if not a[0] else 0:]:
        events_t.append(at[i]), events.append("armed" if a[i] else "disarmed")
    if have_land:
        ground = held(at, np.asarray(landed_t, dtype=float), np.asarray(landed, dtype=bool), True).astype(bool)
        cols["in_air"] = ~ground
        cols["landed_state"] = np.where(ground, "ON_GROUND", "IN_AIR").astype(object)
        for i in on_change(at, ground)[1 if ground[0] else 0:]:
            events_t.append(at[i]), events.append("landed" if ground[i] else "takeoff")
    else:
        cols["landed_state"] = np.full(len(at), "UNKNOWN", dtype=object)
    keep = on_change(at, np.char.add(a.astype(str), cols["landed_state"].astype(str)))   # a sample per change
    state = channel("/vehicle/state", at[keep], **{k: v[keep] for k, v in cols.items()})
    ev = event_channel(events_t, events, [""] * len(events)) if events else None
    return state, ev


def event_channel(t: Sequence[float], names: Sequence[str], details: Sequence[str]) -> Channel:
    return channel("/flight/event", list(t), event=np.array(list(names), dtype=object),
                   detail=np.array(list(details), dtype=object))


def merge_events(*chans: Channel | None) -> Channel | None:
    chans = [c for c in chans if c is not None and len(c)]
    if not chans:
        return None
    return event_channel(np.concatenate([c.t for c in chans]), np.concatenate([c["event"] for c in chans]),
                         np.concatenate([c["detail"] for c in chans]))


def mode_channel(t, names) -> Channel | None:
    """/vehicle/flight_mode at every change of mode."""
    t, names = np.asarray(t, dtype=float), np.asarray(list(names), dtype=object)
    if not len(t):
        return None
    order = np.argsort(t, kind="stable")
    t, names = t[order], names[order]
    keep = on_change(t, names)
    return channel("/vehicle/flight_mode", t[keep], mode=names[keep])


def euler_deg(qw, qx, qy, qz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw (deg, ZYX) of body->NED quaternions."""
    qw, qx, qy, qz = (np.asarray(v, dtype=float) for v in (qw, qx, qy, qz))
    roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1, 1))
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def quaternion(roll_deg, pitch_deg, yaw_deg) -> tuple[np.ndarray, ...]:
    """qw, qx, qy, qz of ZYX Euler angles (deg)."""
    r, p, y = (np.radians(np.asarray(v, dtype=float)) / 2 for v in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def plan_document(items: Iterable[tuple[int, int, Sequence[float]]], home: tuple[float, float, float],
                  *, firmware_type: int, vehicle_type: int = 2) -> bytes:
    """The mission held in a log as a QGroundControl .plan (attachment mission.plan):
    `items` (command, frame, 7 params: p1-p4, lat, lon, alt) in upload order, without
    ArduPilot's home item 0."""
    entries = [{"type": "SimpleItem", "command": int(cmd), "frame": int(frame), "autoContinue": True,
                "doJumpId": k + 1, "params": [None if isinstance(v, float) and math.isnan(v) else float(v)
                                              for v in params]}
               for k, (cmd, frame, params) in enumerate(items)]
    doc = {"fileType": "Plan", "version": 1, "groundStation": "flighttest convert",
           "mission": {"version": 2, "firmwareType": firmware_type, "vehicleType": vehicle_type,
                       "plannedHomePosition": [float(v) for v in home], "items": entries},
           "geoFence": {"version": 2, "polygons": [], "circles": []},
           "rallyPoints": {"version": 2, "points": []}}
    return json.dumps(doc, indent=1).encode()


def params_record(params: Mapping[str, ParamValue], source: str, autopilot: str, version: str,
                  vehicle_id: int = 1, component_id: int = 1) -> tuple[bytes, dict[str, str]]:
    """The parameters per the shared contract: attachment `autopilot.params` (QGC text)
    and the metadata record `params`."""
    text = format_qgc_params(params, system_id=vehicle_id, component_id=component_id,
                             header=[f"{autopilot} {version}, from the {source} log".strip()])
    return text.encode(), {"count": str(len(params)), "source": source, "autopilot": autopilot,
                           "version": version}


def gps_quality(t, fix_type, satellites, hdop, in_air: Channel | None) -> str:
    """GPS fix quality over the flight (the log's in-air state; the whole log without
    one): the worst fix type, the fewest satellites and the largest HDOP."""
    t = np.asarray(t, dtype=float)
    if not len(t):
        return "not in log"
    mask = np.ones(len(t), dtype=bool)
    where = "over the log"
    if in_air is not None and "in_air" in in_air and in_air["in_air"].any():
        mask = held(t, in_air.t, in_air["in_air"], False).astype(bool)
        where = "in the air"
        if not mask.any():
            mask, where = np.ones(len(t), dtype=bool), "over the log"
    names = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS", 5: "RTK float", 6: "RTK fixed"}
    fix = np.asarray(fix_type, dtype=float)[mask]
    parts = [f"worst {names.get(int(np.nanmin(fix)), str(int(np.nanmin(fix))))}"]
    sats = np.asarray(satellites, dtype=float)[mask] if satellites is not None else np.zeros(0)
    if np.isfinite(sats).any():
        parts.append(f"min {int(np.nanmin(sats))} satellites")
    dop = np.asarray(hdop, dtype=float)[mask] if hdop is not None else np.zeros(0)
    if np.isfinite(dop).any():
        parts.append(f"HDOP max {np.nanmax(dop):.2f}")
    below = int((fix < 3).sum())
    if below:
        parts.append(f"{below} of {len(fix)} fixes below 3D")
    return f"{', '.join(parts)} ({where})"


def flight_log(path: Path, channels: Mapping[str, Channel | None], flight: dict[str, str], *,
               attachments: Mapping[str, bytes] | None = None, metadata: Mapping[str, dict] | None = None,
               warnings: list[str] | None = None, complete: bool = True,
               utc_at_zero_ns: int | None = None) -> FlightLog:
    """The FlightLog of an autopilot's log; LogError when it holds none of our topics.
    `utc_at_zero_ns` (None: the log has no UTC) becomes the `clock` record and the
    flight's `started_utc` (its first sample)."""
    chans = {k: v for k, v in channels.items() if v is not None and len(v)}
    metadata = {**(metadata or {}), "clock": {"log_time": "utc", "utc_at_vehicle_zero_ns": str(utc_at_zero_ns or 0)}}
    if utc_at_zero_ns is not None and chans:
        first = min(float(ch.t[0]) for ch in chans.values())
        flight = {**flight, "started_utc": datetime.fromtimestamp(utc_at_zero_ns / 1e9 + first,
                                                                 tz=timezone.utc).isoformat()}
    warnings = list(warnings or [])
    if not any(topic in chans for topic in KNOWN_TOPICS):
        raise LogError(f"{path}: a {flight.get('source', '')} log without any position, attitude, battery or "
                       "state message: nothing to report")
    for needed in ("/vehicle/global_position", "/vehicle/battery", "/vehicle/state"):
        if needed not in chans:
            warnings.append(f"channel {needed}: not in log")
    attachments = dict(attachments or {})
    meta = {"flight": {k: str(v) for k, v in flight.items()}, **{k: dict(v) for k, v in (metadata or {}).items()}}
    camera = plan_camera(attachments.get("mission.plan"), warnings)
    log = FlightLog(path, chans, meta, attachments, warnings, complete, camera=camera)
    meta.setdefault("outcome", log_outcome(log))
    return log


def log_outcome(log: FlightLog) -> dict[str, str]:
    """An autopilot's log records no outcome of ours: it is read off the flight, so that
    `report` marks a flight that never landed as our recordings mark a failed one."""
    from ..track import flight_window

    window = flight_window(log)
    if window is None:
        return {"status": "no flight", "reason": "never took off"}
    if not window.landed:
        return {"status": "failed", "reason": f"the log ends in the air (at t = {log.end_s or 0.0:.1f} s)"}
    return {"status": "completed", "reason": ""}

