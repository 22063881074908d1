"""A ground station's MAVLink telemetry log (`.tlog`: each packet after the recorder's
8-byte big-endian µs timestamp) into a FlightLog, with pymavlink.

Vehicle time is the autopilot's own `time_boot_ms` (GLOBAL_POSITION_INT, ATTITUDE, ...),
never the recorder's timestamp, so a tlog of a sped-up SITL flight still gives vehicle
time; a message without one (HEARTBEAT, SYS_STATUS, STATUSTEXT) takes the last one heard.
Only the autopilot's own system is read (the first HEARTBEAT of an autopilot). The UTC of
vehicle time zero is SYSTEM_TIME's (the autopilot's GPS clock), else the recorder's
clock at the first sample.
"""
from __future__ import annotations

import contextlib
import io
import struct
from collections import defaultdict
from pathlib import Path

import numpy as np

from planner.vehicle.paramfile import ParamValue

from ..errors import LogError
from ..flight_record import PARAMS_ATTACHMENT, FlightLog
from .common import (ardupilot_mode, channel, euler_deg, flight_log, gps_quality, merge_events,
                     mode_channel, params_record, plan_document, quaternion, state_channel)

AUTOPILOT_ARDUPILOT, AUTOPILOT_PX4, AUTOPILOT_INVALID, TYPE_GCS = 3, 12, 8, 6
PLANE_TYPES = {1, 16, 19, 20, 21, 22, 23, 24, 25}   # MAV_TYPE fixed wing and VTOLs
# PX4's custom_mode: main mode in bits 16-23, auto sub-mode in 24-31.
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
PX4_AUTO = {1: "READY", 2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RETURN_TO_LAUNCH", 6: "LAND", 8: "FOLLOW_ME",
            9: "LAND"}
LANDED_STATES = {1: "ON_GROUND", 2: "IN_AIR", 3: "TAKING_OFF", 4: "LANDING"}
_LEVELS = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}   # MAV_SEVERITY -> foxglove.Log
TELEMETRY = {"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION", "SYS_STATUS",
             "BATTERY_STATUS", "HEARTBEAT", "EXTENDED_SYS_STATE", "MISSION_CURRENT", "STATUSTEXT", "GPS_RAW_INT",
             "SYSTEM_TIME", "HOME_POSITION", "AUTOPILOT_VERSION", "PARAM_VALUE", "CAMERA_IMAGE_CAPTURED",
             "CAMERA_FEEDBACK"}
MISSION = {"MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_COUNT"}


def px4_mode(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return PX4_AUTO.get(sub, f"AUTO_{sub}")
    return PX4_MAIN.get(main, f"MODE_{main}")


def _plausible_time(head: bytes, at: int) -> bool:
    if len(head) < at + 9:
        return False
    (us,) = struct.unpack(">Q", head[at:at + 8])
    return 946684800e6 < us < 4102444800e6 and head[at + 8] in (0xFE, 0xFD)


class TlogReader:
    name = "tlog"
    description = "MAVLink telemetry log (.tlog)"

    def matches(self, head: bytes) -> bool:
        return _plausible_time(head, 0)

    def read(self, path: Path) -> FlightLog:
        from pymavlink import mavutil

        try:
            conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
        except Exception as exc:
            raise LogError(f"{path}: MAVLink tlog unreadable ({type(exc).__name__}: {exc})") from None
        rows: dict[str, list] = defaultdict(list)   # type -> [(t, wall_s, message)]
        mission: dict[int, object] = {}
        params: dict[str, tuple[float, int]] = {}
        system = None
        t_boot = None
        pending: list = []
        bad = 0
        count = 0
        noise = io.StringIO()   # pymavlink prints each bad header it skips
        while True:
            try:
                with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
                    m = conn.recv_match()
            except Exception:   # a packet mangled past what robust parsing skips
                bad += 1
                break
            if m is None:
                break
            kind = m.get_type()
            if kind == "BAD_DATA":
                bad += 1
                continue
            count += 1
            if kind in MISSION:     # uploaded by the ground station or downloaded from the vehicle
                if kind == "MISSION_COUNT":
                    mission["count"] = m.count
                else:
                    mission[m.seq] = m
                continue
            if system is None:
                if kind == "HEARTBEAT" and m.autopilot != AUTOPILOT_INVALID and m.type != TYPE_GCS:
                    system = (m.get_srcSystem(), m.get_srcComponent(), m.autopilot, m.type)
                else:
                    continue
            if m.get_srcSystem() != system[0] or kind not in TELEMETRY:
                continue
            if kind == "HEARTBEAT" and m.get_srcComponent() != system[1]:
                continue   # a camera or gimbal of the vehicle has its own heartbeat
            if kind == "PARAM_VALUE":
                params[m.param_id] = (m.param_value, m.param_type)
                continue
            boot = getattr(m, "time_boot_ms", None)
            if boot is not None and kind not in ("MISSION_CURRENT", "CAMERA_IMAGE_CAPTURED"):   # the autopilot's clock
                t_boot = boot / 1e3
            if t_boot is None:
                pending.append((kind, m))   # stamped with the first vehicle time heard, as the recorder does
                continue
            for k, early in pending:
                rows[k].append((t_boot, getattr(early, "_timestamp", 0.0), early))
            pending.clear()
            rows[kind].append((t_boot, getattr(m, "_timestamp", 0.0), m))
        if system is None:
            raise LogError(f"{path}: MAVLink tlog without an autopilot's HEARTBEAT ({count} messages read, "
                           f"{bad} unparsable)")
        sysid, compid, autopilot, mav_type = system
        px4 = autopilot == AUTOPILOT_PX4
        vehicle = "plane" if mav_type in PLANE_TYPES else "copter"
        warnings: list[str] = []
        complete = bad == 0
        end = max((r[-1][0] for r in rows.values() if r), default=0.0)
        if bad:
            warnings.append(f"tlog is damaged: {bad} unparsable stretch(es) skipped; read {count} messages up to "
                            f"vehicle time {end:.1f} s")

        def cols(kind, *names):
            rs = rows.get(kind, [])
            return np.array([r[0] for r in rs]), [np.array([getattr(r[2], n) for r in rs], dtype=float) for n in names]

        chans: dict = {}
        t, (lat, lon, alt, rel) = cols("GLOBAL_POSITION_INT", "lat", "lon", "alt", "relative_alt")
        if len(t):
            ok = ~((lat == 0) & (lon == 0))
            chans["/vehicle/global_position"] = channel("/vehicle/global_position", t[ok], lat_deg=lat[ok] / 1e7,
                                                        lon_deg=lon[ok] / 1e7, alt_amsl_m=alt[ok] / 1e3,
                                                        alt_rel_m=rel[ok] / 1e3)
        t, (x, y, z, vx, vy, vz) = cols("LOCAL_POSITION_NED", "x", "y", "z", "vx", "vy", "vz")
        if len(t):
            chans["/vehicle/local_position"] = channel("/vehicle/local_position", t, north_m=x, east_m=y, down_m=z,
                                                       vn_ms=vx, ve_ms=vy, vd_ms=vz)
        t, (r, p, yw) = cols("ATTITUDE", "roll", "pitch", "yaw")
        if len(t):
            r, p, yw = np.degrees(r), np.degrees(p), np.degrees(yw)
            qw, qx, qy, qz = quaternion(r, p, yw)
            chans["/vehicle/attitude"] = channel("/vehicle/attitude", t, roll_deg=r, pitch_deg=p, yaw_deg=yw,
                                                 qw=qw, qx=qx, qy=qy, qz=qz)
        else:
            t, (qw, qx, qy, qz) = cols("ATTITUDE_QUATERNION", "q1", "q2", "q3", "q4")
            if len(t):
                r, p, yw = euler_deg(qw, qx, qy, qz)
                chans["/vehicle/attitude"] = channel("/vehicle/attitude", t, roll_deg=r, pitch_deg=p, yaw_deg=yw,
                                                     qw=qw, qx=qx, qy=qy, qz=qz)
        chans["/vehicle/battery"] = self._battery(cols, warnings)
        chans["/camera/capture"] = self._captures(rows)

        t, (base, custom) = cols("HEARTBEAT", "base_mode", "custom_mode")
        events = []
        if len(t):
            armed = (base.astype(int) & 128) > 0
            et, (landed_state,) = cols("EXTENDED_SYS_STATE", "landed_state")
            known = landed_state > 0
            if not known.any():
                warnings.append("no land detector (EXTENDED_SYS_STATE) in the tlog: the flight window is taken "
                                "from the height above the point of arming")
            state, ev = state_channel(t, armed, *((et[known], landed_state[known] == 1) if known.any() else ()))
            if state is not None and known.any():
                # The autopilot's own landed state, where it says more than on ground / in air.
                idx = np.clip(np.searchsorted(et[known], state.t, "right") - 1, 0, None)
                named = np.array([LANDED_STATES.get(int(v), "UNKNOWN") for v in landed_state[known][idx]], dtype=object)
                named[np.searchsorted(et[known], state.t, "right") == 0] = "ON_GROUND"
                state.columns["landed_state"][:] = named
            chans["/vehicle/state"], events = state, [ev]
            names = [px4_mode(int(c)) if px4 else ardupilot_mode(vehicle, int(c)) for c in custom]
            chans["/vehicle/flight_mode"] = mode_channel(t, names)
        chans["/flight/event"] = merge_events(*events)

        texts = rows.get("STATUSTEXT", [])
        if texts:
            chans["/vehicle/status_text"] = channel(
                "/vehicle/status_text", [r[0] for r in texts], level=[_LEVELS.get(r[2].severity, 2) for r in texts],
                message=np.array([r[2].text for r in texts], dtype=object),
                name=np.full(len(texts), "px4" if px4 else "ardupilot", dtype=object))

        attachments: dict[str, bytes] = {}
        plan, n_items = self._mission(mission, px4, vehicle, rows.get("HOME_POSITION", []))
        if plan is not None:
            attachments["mission.plan"] = plan
        t, (seq,) = cols("MISSION_CURRENT", "seq")
        # The mission's size: MISSION_CURRENT.total (MAVLink 2's extension; 0 or 65535 unknown),
        # else the mission transfer's count.
        totals = np.array([float(getattr(r[2], "total", 0) or 0) for r in rows.get("MISSION_CURRENT", [])])
        totals = np.where((totals > 0) & (totals < 65535), totals, float(n_items))
        if len(t) and (totals > 0).any():
            chans["/mission/progress"] = channel("/mission/progress", t, current=seq, total=totals)

        zero_ns, clock = None, ""
        st, (unix_us, boot_ms) = cols("SYSTEM_TIME", "time_unix_usec", "time_boot_ms")
        ok = unix_us > 0
        if ok.any():
            zero_ns, clock = int(np.median(unix_us[ok] * 1e3 - boot_ms[ok] * 1e6)), "the autopilot's SYSTEM_TIME"
        else:
            first = min((rs[0] for rs in rows.values() if rs), key=lambda r: r[0], default=None)
            if first is not None:   # (vehicle time, recorder's wall clock, message) of the first sample
                zero_ns = int((first[1] - first[0]) * 1e9)
                clock = "the recorder's clock at the first sample"
                warnings.append("no SYSTEM_TIME with UTC in the tlog: log_time anchored on the recorder's clock")
        gt, (fix, sats, eph) = cols("GPS_RAW_INT", "fix_type", "satellites_visible", "eph")
        fix_text = gps_quality(gt, fix, np.where(sats == 255, np.nan, sats), np.where(eph >= 65535, np.nan, eph / 100),
                               chans.get("/vehicle/state")) if len(gt) else "not in log"

        version = self._version(rows, px4)
        typed = {}
        for name, (value, ptype) in params.items():
            if px4 and ptype in (1, 2, 3, 4, 5, 6):   # PX4 sends integers bytewise in the float's bytes
                value = struct.unpack("<i", struct.pack("<f", value))[0]
            typed[name] = ParamValue(float(value), is_int=int(ptype) not in (9, 10))   # MAV_PARAM_TYPE_REAL32 / REAL64
        text, record = params_record(typed, "tlog", "px4" if px4 else "ardupilot", version, sysid, compid)
        attachments[PARAMS_ATTACHMENT] = text
        flight = {"backend": "log", "source": "tlog", "autopilot": "px4" if px4 else "ardupilot",
                  "vehicle": vehicle, "mav_type": str(mav_type), "system_id": str(sysid), "firmware": version,
                  "mission_name": path.stem, "log_file": path.name, "gps_fix": fix_text, "utc_from": clock}
        return flight_log(path, chans, flight, attachments=attachments, metadata={"params": record},
                          warnings=warnings, complete=complete, utc_at_zero_ns=zero_ns)

    @staticmethod
    def _captures(rows):
        """CAMERA_IMAGE_CAPTURED (a camera's stills, from any component of the vehicle,
        the failed ones left out), else ArduPilot's CAMERA_FEEDBACK (its trigger)."""
        shots = [r for r in rows.get("CAMERA_IMAGE_CAPTURED", []) if r[2].capture_result == 1]
        if shots:
            ms = [r[2] for r in shots]
            return channel("/camera/capture", [r[0] for r in shots],   # a camera's own clock may differ
                           source=np.full(len(ms), "CAMERA_IMAGE_CAPTURED", dtype=object),
                           image_index=[m.image_index for m in ms], lat_deg=[m.lat / 1e7 for m in ms],
                           lon_deg=[m.lon / 1e7 for m in ms], alt_amsl_m=[m.alt / 1e3 for m in ms],
                           alt_rel_m=[m.relative_alt / 1e3 for m in ms], qw=[m.q[0] for m in ms],
                           qx=[m.q[1] for m in ms], qy=[m.q[2] for m in ms], qz=[m.q[3] for m in ms])
        feedback = rows.get("CAMERA_FEEDBACK", [])
        if not feedback:
            return None
        ms = [r[2] for r in feedback]
        nan = np.full(len(ms), np.nan)
        return channel("/camera/capture", [r[0] for r in feedback],
                       source=np.full(len(ms), "CAMERA_TRIGGER", dtype=object), image_index=[m.img_idx for m in ms],
                       lat_deg=[m.lat / 1e7 for m in ms], lon_deg=[m.lng / 1e7 for m in ms],
                       alt_amsl_m=[m.alt_msl for m in ms], alt_rel_m=[m.alt_rel for m in ms], qw=nan, qx=nan,
                       qy=nan, qz=nan)

    @staticmethod
    def _battery(cols, warnings):
        t, (mv, ca, pct) = cols("SYS_STATUS", "voltage_battery", "current_battery", "battery_remaining")
        if not len(t):
            warnings.append("battery: not in log (no SYS_STATUS)")
            return None
        volts = np.where(mv >= 65535, np.nan, mv / 1e3)
        amps = np.where(ca < 0, np.nan, ca / 100.0)
        pct = np.where(pct < 0, np.nan, pct)
        out = dict(voltage_v=volts, current_a=amps, remaining_pct=pct)
        if not np.isfinite(amps).any():
            warnings.append("battery current: not in log (no current sensor): no Wh or energy")
        bt, (hj,) = cols("BATTERY_STATUS", "energy_consumed")
        if len(bt) and (hj >= 0).any():
            out["consumed_wh"] = np.interp(t, bt[hj >= 0], hj[hj >= 0] * 100.0 / 3600.0)
        return channel("/vehicle/battery", t, **out)

    @staticmethod
    def _mission(mission: dict, px4: bool, vehicle: str, homes) -> tuple[bytes | None, int]:
        """The last complete mission transfer in the tlog as a .plan, and its item count
        as the autopilot numbers them (ArduPilot's includes home, item 0)."""
        count = mission.get("count")
        items = {k: v for k, v in mission.items() if k != "count"}
        if not items:
            return None, 0
        n = count if count else max(items) + 1
        seqs = sorted(k for k in items if k < n)

        def lla(m):
            scale = 1e7 if m.get_type() == "MISSION_ITEM_INT" else 1.0
            return m.x / scale, m.y / scale, m.z

        if not px4 and 0 in items:
            home = lla(items[0])
            seqs = [k for k in seqs if k > 0]
        elif homes:
            h = homes[-1][2]
            home = (h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1e3)
        else:
            home = lla(items[seqs[0]])
        entries = []
        for k in seqs:
            m = items[k]
            lat, lon, alt = lla(m)
            entries.append((m.command, m.frame, [m.param1, m.param2, m.param3, m.param4, lat, lon, alt]))
        return plan_document(entries, home, firmware_type=12 if px4 else 3,
                             vehicle_type=1 if vehicle == "plane" else 2), n

    @staticmethod
    def _version(rows, px4: bool) -> str:
        av = rows.get("AUTOPILOT_VERSION", [])
        if av:
            v = av[-1][2].flight_sw_version
            return f"v{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}"
        for _, _, m in rows.get("STATUSTEXT", []):
            if " V" in m.text and any(k in m.text for k in ("Ardu", "APM", "PX4")):
                return m.text
        return "unknown"


READER = TlogReader()
