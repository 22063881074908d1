"""PX4 ULog (`.ulg`) into a FlightLog, with pyulog.

Vehicle time is the log's own: every uORB sample's `timestamp` (µs since boot). The
flight window comes from PX4's land detector (vehicle_land_detected.landed), arming from
vehicle_status.arming_state, modes from its nav_state; the UTC of vehicle time zero from
the GPS receiver's time_utc_usec at its samples (none without a GPS fix).
"""
from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from planner.vehicle.paramfile import ParamValue

from ..errors import LogError
from ..flight_record import PARAMS_ATTACHMENT, FlightLog
from .common import (PX4_NAV_STATES, channel, euler_deg, event_channel, flight_log, gps_quality,
                     merge_events, mode_channel, params_record, state_channel)

MAGIC = b"ULog\x01\x12\x35"
TOPICS = ("vehicle_global_position", "vehicle_gps_position", "sensor_gps", "home_position", "vehicle_local_position",
          "vehicle_attitude", "battery_status", "vehicle_status", "vehicle_land_detected", "mission_result",
          "camera_capture", "camera_trigger", "geofence_result")
# geofence_result.geofence_action (PX4's GF_ACTION): what the vehicle does on a breach.
FENCE_ACTIONS = {0: "none", 1: "warning", 2: "hold", 3: "return", 4: "terminate", 5: "land"}
ARMED = (2, 3)   # arming_state ARMED (and PX4 <= 1.8's ARMED_ERROR)
# ULog log levels are syslog's ('0' emergency .. '7' debug) -> foxglove.Log levels.
_LEVELS = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}


def _data(ulog, name: str, multi_id: int = 0) -> dict[str, np.ndarray] | None:
    for d in ulog.data_list:
        if d.name == name and d.multi_id == multi_id and len(d.data.get("timestamp", ())):
            return d.data
    return None


def _field(data: dict, *names: str, scale: float = 1.0) -> np.ndarray | None:
    for name in names:
        if name in data:
            return data[name].astype(float) * scale
    return None


def firmware(info: dict) -> str:
    """PX4's version: ver_sw_release (0xAABBCCTT: major, minor, patch, type) and the git hash."""
    release = info.get("ver_sw_release")
    text = ""
    if isinstance(release, int) and release:
        kind = release & 0xFF
        text = f"v{release >> 24}.{(release >> 16) & 0xFF}.{(release >> 8) & 0xFF}"
        text += "" if kind >= 0xFF else "-dev" if kind < 64 else "-alpha" if kind < 128 else \
            "-beta" if kind < 192 else "-rc"
    sw = str(info.get("ver_sw", ""))[:8]
    return " ".join(p for p in (text, f"({sw})" if sw else "") if p) or "unknown"


class ULogReader:
    name = "ulog"
    description = "PX4 ULog"

    def matches(self, head: bytes) -> bool:
        return head.startswith(MAGIC)

    def read(self, path: Path) -> FlightLog:
        from pyulog import ULog

        size = path.stat().st_size
        noise = io.StringIO()   # pyulog prints what it skips; it becomes one warning
        try:
            with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
                ulog = ULog(str(path), list(TOPICS))   # only what we read: a full log is ~100 topics
        except Exception as exc:   # pyulog raises what its parser met: struct, index, value errors
            raise LogError(f"{path}: PX4 ULog unreadable after its header ({type(exc).__name__}: {exc}); "
                           f"{size} bytes in the file") from None
        warnings: list[str] = []
        complete = True
        if getattr(ulog, "file_corruption", False) or "corrupt" in noise.getvalue().lower():
            complete = False
            warnings.append(f"ULog is damaged: pyulog skipped corrupt data; read up to vehicle time "
                            f"{ulog.last_timestamp / 1e6:.1f} s")
        info = dict(ulog.msg_info_dict)
        chans: dict = {}

        home = _data(ulog, "home_position")
        gps = _data(ulog, "vehicle_gps_position") or _data(ulog, "sensor_gps")
        gpos = _data(ulog, "vehicle_global_position")
        if gpos is not None:
            t, lat, lon, alt = gpos["timestamp"] / 1e6, gpos["lat"], gpos["lon"], gpos["alt"].astype(float)
        elif gps is not None:
            ok = gps["fix_type"] >= 3
            t = gps["timestamp"][ok] / 1e6
            lat = _field(gps, "latitude_deg") if "latitude_deg" in gps else _field(gps, "lat", scale=1e-7)
            lon = _field(gps, "longitude_deg") if "longitude_deg" in gps else _field(gps, "lon", scale=1e-7)
            alt = _field(gps, "altitude_msl_m") if "altitude_msl_m" in gps else _field(gps, "alt", scale=1e-3)
            lat, lon, alt = lat[ok], lon[ok], alt[ok]
            warnings.append("global position from the GPS receiver (no vehicle_global_position in log)")
        else:
            t = lat = lon = alt = np.zeros(0)
        if len(t):
            home_alt = float(home["alt"][0]) if home is not None and "alt" in home else float(alt[0])
            chans["/vehicle/global_position"] = channel("/vehicle/global_position", t, lat_deg=lat, lon_deg=lon,
                                                        alt_amsl_m=alt, alt_rel_m=alt - home_alt)

        lp = _data(ulog, "vehicle_local_position")
        if lp is not None:
            off = [float(home[k][0]) if home is not None and k in home else 0.0 for k in ("x", "y", "z")]
            chans["/vehicle/local_position"] = channel(
                "/vehicle/local_position", lp["timestamp"] / 1e6, north_m=lp["x"] - off[0], east_m=lp["y"] - off[1],
                down_m=lp["z"] - off[2], vn_ms=lp["vx"], ve_ms=lp["vy"], vd_ms=lp["vz"])

        att = _data(ulog, "vehicle_attitude")
        if att is not None and "q[0]" in att:
            q = [att[f"q[{i}]"].astype(float) for i in range(4)]
            roll, pitch, yaw = euler_deg(*q)
            chans["/vehicle/attitude"] = channel("/vehicle/attitude", att["timestamp"] / 1e6, roll_deg=roll,
                                                 pitch_deg=pitch, yaw_deg=yaw, qw=q[0], qx=q[1], qy=q[2], qz=q[3])

        bat = _data(ulog, "battery_status")
        if bat is not None:
            volts = _field(bat, "voltage_v", "voltage_filtered_v")
            amps = _field(bat, "current_a")
            amps = np.where(amps < 0, np.nan, amps)           # -1: no current sensor
            pct = _field(bat, "remaining")
            pct = np.where(pct < 0, np.nan, 100.0 * pct)
            chans["/vehicle/battery"] = channel("/vehicle/battery", bat["timestamp"] / 1e6, voltage_v=volts,
                                                current_a=amps, remaining_pct=pct)
            if not np.isfinite(amps).any() or not np.nanmax(amps, initial=0.0) > 0:
                warnings.append("battery current: not in log (no current sensor): no Wh or energy")

        status = _data(ulog, "vehicle_status")
        land = _data(ulog, "vehicle_land_detected")
        events = []
        if status is not None:
            st = status["timestamp"] / 1e6
            armed = np.isin(status["arming_state"], ARMED)
            if land is None:
                warnings.append("no land detector (vehicle_land_detected) in log: the flight window is taken "
                                "from the height above the point of arming")
            state, ev = state_channel(st, armed, *(() if land is None else
                                                   (land["timestamp"] / 1e6, land["landed"].astype(bool))))
            chans["/vehicle/state"], events = state, [ev]
            modes = [PX4_NAV_STATES.get(int(n), f"NAV_STATE_{int(n)}") for n in status["nav_state"]]
            chans["/vehicle/flight_mode"] = mode_channel(st, modes)
            if "failsafe" in status:
                fs = status["failsafe"].astype(bool)
                rise = np.flatnonzero(fs & ~np.concatenate([[False], fs[:-1]]))
                events.append(event_channel(st[rise], ["failsafe"] * len(rise),
                                            [f"PX4 failsafe in {modes[i]}" for i in rise]))
        events.append(self._fence_breaches(ulog))
        chans["/flight/event"] = merge_events(*events)

        mission = _data(ulog, "mission_result")
        if mission is not None and "seq_current" in mission:
            total = _field(mission, "seq_total") if "seq_total" in mission else np.full(len(mission["timestamp"]), np.nan)
            chans["/mission/progress"] = channel("/mission/progress", mission["timestamp"] / 1e6,
                                                 current=mission["seq_current"], total=total)

        chans["/camera/capture"] = self._captures(ulog, chans.get("/vehicle/global_position"))

        msgs = list(ulog.logged_messages) + [m for ms in getattr(ulog, "logged_messages_tagged", {}).values()
                                              for m in ms]
        if msgs:
            levels = [_LEVELS.get(m.log_level - 48 if m.log_level >= 48 else m.log_level, 2) for m in msgs]
            text = np.array([m.message.replace("\x1b[32m", "").replace("\x1b[0m", "").rstrip("\t")
                             for m in msgs], dtype=object)
            chans["/vehicle/status_text"] = channel("/vehicle/status_text", [m.timestamp / 1e6 for m in msgs],
                                                    level=levels, message=text, name=np.full(len(msgs), "px4", dtype=object))

        zero_ns = None
        if gps is not None and "time_utc_usec" in gps and (gps["time_utc_usec"] > 0).any():
            ok = gps["time_utc_usec"] > 0
            zero_ns = int(np.median(gps["time_utc_usec"][ok].astype(np.int64) - gps["timestamp"][ok].astype(np.int64))) * 1000
        else:
            warnings.append("no UTC in log (no GPS time): log_time counts from boot")
        if gps is not None and "fix_type" in gps:
            sats = gps.get("satellites_used")
            hdop = gps.get("hdop", gps.get("eph"))
            fix = gps_quality(gps["timestamp"] / 1e6, gps["fix_type"], sats, hdop, chans.get("/vehicle/state"))
        else:
            fix = "not in log"

        numeric = (int, float, np.integer, np.floating)   # a damaged file can hold bytes there
        params = {k: ParamValue(float(v), is_int=isinstance(v, (int, np.integer)))
                  for k, v in ulog.initial_parameters.items() if isinstance(v, numeric)}
        for _, name, value in getattr(ulog, "changed_parameters", ()):
            if isinstance(value, numeric):
                params[name] = ParamValue(float(value), is_int=isinstance(value, (int, np.integer)))
        version = firmware(info)
        text, record = params_record(params, "ulog", "px4", version)
        flight = {"backend": "log", "source": "ulog", "autopilot": "px4", "vehicle": str(info.get("ver_hw", "")),
                  "firmware": version, "sys_name": str(info.get("sys_name", "")), "mission_name": path.stem,
                  "log_file": path.name, "gps_fix": fix}
        return flight_log(path, chans, flight, attachments={PARAMS_ATTACHMENT: text}, metadata={"params": record},
                          warnings=warnings, complete=complete, utc_at_zero_ns=zero_ns)


    @staticmethod
    def _fence_breaches(ulog):
        """/flight/event geofence_breach where geofence_result says a fence was crossed
        (each rising edge of its *_triggered flags), naming the fence and PX4's action."""
        fence = _data(ulog, "geofence_result")
        if fence is None:
            return None
        flags = [k for k in fence if k.endswith("_triggered")]
        if not flags:
            return None
        hit = np.any([fence[k] > 0 for k in flags], axis=0)
        rise = np.flatnonzero(hit & ~np.concatenate([[False], hit[:-1]]))
        t = fence["timestamp"] / 1e6
        details = []
        for i in rise:
            names = {"custom_fence": "the uploaded fence", "max_dist": "the maximum distance",
                     "max_alt": "the maximum altitude"}
            which = ", ".join(names.get(k.removeprefix("geofence_").removesuffix("_triggered"), k)
                              for k in flags if fence[k][i] > 0)
            action = FENCE_ACTIONS.get(int(fence["geofence_action"][i]), "?") if "geofence_action" in fence else "?"
            details.append(f"PX4 geofence: {which} crossed (action: {action})")
        return event_channel(t[rise], ["geofence_breach"] * len(rise), details)

    @staticmethod
    def _captures(ulog, gp):
        """camera_capture (a camera's geotagged stills, its attitude in NED), else
        camera_trigger (the autopilot's trigger, at the vehicle's position then)."""
        cap = _data(ulog, "camera_capture")
        if cap is not None and "lat" in cap:
            ok = cap["result"] == 1 if "result" in cap else np.ones(len(cap["timestamp"]), dtype=bool)
            q = [cap[f"q[{i}]"][ok] if f"q[{i}]" in cap else np.full(ok.sum(), np.nan) for i in range(4)]
            alt = cap["alt"][ok].astype(float)
            rel = cap["ground_distance"][ok] if "ground_distance" in cap else np.full(ok.sum(), np.nan)
            return channel("/camera/capture", cap["timestamp"][ok] / 1e6,
                           source=np.full(ok.sum(), "CAMERA_IMAGE_CAPTURED", dtype=object),
                           image_index=cap["seq"][ok], lat_deg=cap["lat"][ok], lon_deg=cap["lon"][ok],
                           alt_amsl_m=alt, alt_rel_m=rel, qw=q[0], qx=q[1], qy=q[2], qz=q[3])
        trig = _data(ulog, "camera_trigger")
        if trig is None or gp is None:
            return None
        t = trig["timestamp"] / 1e6
        at = lambda col: np.interp(t, gp.t, gp[col])   # noqa: E731 - the vehicle's position then
        nan = np.full(len(t), np.nan)
        return channel("/camera/capture", t, source=np.full(len(t), "CAMERA_TRIGGER", dtype=object),
                       image_index=trig["seq"], lat_deg=at("lat_deg"), lon_deg=at("lon_deg"),
                       alt_amsl_m=at("alt_amsl_m"), alt_rel_m=at("alt_rel_m"), qw=nan, qx=nan, qy=nan, qz=nan)


READER = ULogReader()
