"""ArduPilot DataFlash (`.bin`) into a FlightLog, with pymavlink's DFReader.

Vehicle time is the log's own: each message's TimeUS (µs since boot), or TimeMS in old
logs (ArduCopter <= 3.3, whose GPS carries boot time in `T` and GPS time of week in
TimeMS); messages without a time (EV, MSG, PARM in old logs) take the last one seen.
Arming and the land detector come from EV (ARMED 10, DISARMED 11, LAND_COMPLETE 18,
NOT_LANDED 28) or ARM; the battery from BAT, or CURR in old logs (centivolts and
centiamps, without the remaining %: that is ArduPilot's own rule, the used mAh against
BATT_CAPACITY); the mission from CMD; the UTC of vehicle time zero from GPS week and
time of week.
"""
from __future__ import annotations

import contextlib
import io
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from planner.vehicle.paramfile import ParamValue

from ..errors import LogError
from ..flight_record import PARAMS_ATTACHMENT, FlightLog
from .common import (ardupilot_mode, channel, event_channel, flight_log, gps_quality, merge_events, mode_channel,
                     params_record, plan_document, quaternion, state_channel)

MAGIC = b"\xa3\x95\x80"    # head bytes, then the first message: FMT (128)
WANTED = ["FMT", "PARM", "MSG", "MODE", "EV", "ARM", "ERR", "GPS", "POS", "ATT", "BAT", "CURR", "CMD", "MISE", "CAM",
          "XKF1", "NKF1", "EEKF1", "EKF1", "VER"]
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28
# ERR subsystems that are failsafes (AP_Logger's LogErrorSubsystem).
FAILSAFES = {5: "radio", 6: "battery", 7: "GPS", 8: "GCS", 9: "fence", 17: "EKF/inertial nav", 20: "ADS-B",
             23: "terrain", 26: "sensors", 27: "leak", 29: "vibration"}
ERR_NAMES = {1: "main", 2: "radio", 3: "compass", 4: "optical flow", 10: "flight mode", 11: "GPS",
             12: "crash check", 13: "flip", 14: "autotune", 15: "parachute", 16: "EKF check", 18: "barometer",
             19: "CPU", 21: "terrain", 22: "navigation", 24: "EKF primary", 25: "thrust loss", 28: "pilot input"}
GPS_EPOCH_UNIX_S = 315964800


def gps_to_unix_s(week: float, week_ms: float) -> float:
    """UTC (s since 1970) of a GPS week and time of week, less the leap seconds then."""
    gps_s = week * 604800 + week_ms / 1000.0
    unix = GPS_EPOCH_UNIX_S + gps_s
    leap = 18 if unix >= 1483228800 + 18 else 17 if unix >= 1435708800 + 17 else 16 if unix >= 1341100800 + 16 else 15
    return unix - leap


def _cut_message(path: Path, size: int, formats: dict) -> str | None:
    """Where the file ends inside a message (a log cut short), None when its last
    message is whole. (A log cut between two messages cannot be told from a whole one:
    DataFlash has no footer.)"""
    with path.open("rb") as f:
        f.seek(max(0, size - 1024))
        tail = f.read()
    base = size - len(tail)
    at = tail.rfind(b"\xa3\x95")
    while at >= 0:
        fmt = formats.get(tail[at + 2]) if at + 2 < len(tail) else None
        if fmt is not None:
            end = base + at + fmt.len
            return None if end <= size else f"the last message, {fmt.name} at byte {base + at}, is cut short " \
                                               f"({size - base - at} of its {fmt.len} bytes)"
        at = tail.rfind(b"\xa3\x95", 0, at)
    return None


class _Rows:
    """Messages of one type as columns, with their vehicle times."""

    def __init__(self):
        self.t: list[float] = []
        self.cols: dict[str, list] = defaultdict(list)

    def add(self, t: float, d: dict) -> None:
        self.t.append(t)
        for k, v in d.items():
            self.cols[k].append(v)

    def __len__(self) -> int:
        return len(self.t)

    def col(self, *names: str, scale: float = 1.0) -> np.ndarray | None:
        for name in names:
            if name in self.cols and len(self.cols[name]) == len(self.t):
                return np.asarray(self.cols[name], dtype=float) * scale
        return None

    def has(self, name: str) -> bool:
        return name in self.cols and len(self.cols[name]) == len(self.t)

    @property
    def times(self) -> np.ndarray:
        return np.asarray(self.t, dtype=float)


class DataFlashReader:
    name = "dataflash"
    description = "ArduPilot DataFlash log (.bin)"

    def matches(self, head: bytes) -> bool:
        return head.startswith(MAGIC)

    def read(self, path: Path) -> FlightLog:
        from pymavlink import DFReader

        noise = io.StringIO()
        rows: dict[str, _Rows] = defaultdict(_Rows)
        texts: list[tuple[float, str]] = []
        params: dict[str, ParamValue] = {}
        t_last = 0.0
        with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
            try:
                reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
            except Exception as exc:   # DFReader fails in its own ways on a foreign file
                raise LogError(f"{path}: DataFlash log unreadable ({type(exc).__name__}: {exc})") from None
            while True:
                try:
                    m = reader.recv_match(type=WANTED)
                except Exception as exc:   # a message cut or mangled past what DFReader skips
                    noise.write(f"stopped at byte {reader.offset}: {type(exc).__name__}: {exc}\n")
                    break
                if m is None:
                    break
                kind = m.get_type()
                d = m.to_dict()
                if kind == "GPS" and "T" in d:        # old GPS: TimeMS is GPS time of week
                    t = d["T"] / 1e3
                elif "TimeUS" in d:
                    t = d["TimeUS"] / 1e6
                elif "TimeMS" in d and kind != "GPS":
                    t = d["TimeMS"] / 1e3
                else:
                    t = t_last
                t_last = max(t_last, t) if kind != "GPS" or "T" in d or "TimeUS" in d else t_last
                if kind in ("GPS", "POS") and d.get("I", d.get("Instance", 0)) != 0:
                    continue   # a second receiver: the first is the vehicle's (ArduPilot 4.x logs both)
                if kind == "PARM":
                    params[str(d["Name"])] = ParamValue(float(d["Value"]))   # PARM carries no type
                elif kind == "MSG":
                    texts.append((t, str(d["Message"])))
                else:
                    rows[kind].add(t, d)
            offset, size = reader.offset, reader.data_len
            formats = {f.name: f for f in reader.formats.values()}
            reader_formats = dict(reader.formats)
        n = sum(map(len, rows.values())) + len(texts) + len(params)
        warnings: list[str] = []
        skipped = re.findall(r"Skipped (\d+) bad bytes", noise.getvalue())
        stopped = "stopped at byte" in noise.getvalue()
        cut = _cut_message(path, size, reader_formats)
        complete = not skipped and not stopped and cut is None
        if not n:
            raise LogError(f"{path}: DataFlash log with no readable message (read {offset} of {size} bytes)")
        if not complete:
            what = (f"{sum(map(int, skipped))} bad bytes skipped" if skipped else cut if cut is not None
                    else f"stopped at byte {offset} of {size}")
            warnings.append(f"DataFlash log is truncated or damaged ({what}); read {n} messages up to vehicle time "
                            f"{t_last:.1f} s — metrics cover only that part")

        version = next((s for _, s in texts if re.search(r"V\d+\.\d+", s)), "")
        vehicle = "plane" if re.search(r"Plane|QuadPlane", version) else "rover" if "Rover" in version else \
            "sub" if "Sub" in version else "copter"
        frame = next((s.split(":", 1)[1].strip() for _, s in texts if s.startswith("Frame:")), "")
        hardware = next((s.split()[0] for _, s in texts if re.match(r"(PX4v|fmuv|Pixhawk|CubeOrange|CubeBlack)", s)),
                        "")
        chans: dict = {}

        pos, gps = rows.get("POS"), rows.get("GPS")
        home_amsl = None
        cmd = rows.get("CMD")
        if cmd is not None and cmd.has("CNum"):
            homes = np.flatnonzero(cmd.col("CNum") == 0)
            home_amsl = float(cmd.col("Alt")[homes[-1]]) if len(homes) else None
        fixed = None
        if gps is not None and gps.has("Status"):
            fixed = gps.col("Status") >= 3
        if pos is not None and pos.has("Lat"):
            alt = pos.col("Alt")
            rel = pos.col("RelHomeAlt", "RelOriginAlt")
            base = home_amsl if home_amsl is not None else float(alt[0])
            chans["/vehicle/global_position"] = channel(
                "/vehicle/global_position", pos.times, lat_deg=pos.col("Lat"), lon_deg=pos.col("Lng"),
                alt_amsl_m=alt, alt_rel_m=rel if rel is not None else alt - base)
        elif gps is not None and fixed is not None and fixed.any():
            alt = gps.col("Alt")[fixed]
            rel = gps.col("RelAlt")
            base = home_amsl if home_amsl is not None else float(alt[0])
            chans["/vehicle/global_position"] = channel(
                "/vehicle/global_position", gps.times[fixed], lat_deg=gps.col("Lat")[fixed],
                lon_deg=gps.col("Lng")[fixed], alt_amsl_m=alt,
                alt_rel_m=rel[fixed] if rel is not None else alt - base)

        ekf = next((rows[k] for k in ("XKF1", "NKF1", "EKF1") if k in rows and rows[k].has("PN")), None)
        if ekf is not None:
            core = ekf.col("C")
            keep = core == 0 if core is not None else np.ones(len(ekf), dtype=bool)
            c = {k: ekf.col(k)[keep] for k in ("PN", "PE", "PD", "VN", "VE", "VD")}
            chans["/vehicle/local_position"] = channel(
                "/vehicle/local_position", ekf.times[keep], north_m=c["PN"], east_m=c["PE"], down_m=c["PD"],
                vn_ms=c["VN"], ve_ms=c["VE"], vd_ms=c["VD"])

        att = rows.get("ATT")
        if att is not None and att.has("Roll"):
            roll, pitch, yaw = att.col("Roll"), att.col("Pitch"), att.col("Yaw")
            qw, qx, qy, qz = quaternion(roll, pitch, yaw)
            chans["/vehicle/attitude"] = channel("/vehicle/attitude", att.times, roll_deg=roll, pitch_deg=pitch,
                                                 yaw_deg=yaw, qw=qw, qx=qx, qy=qy, qz=qz)

        chans["/vehicle/battery"] = self._battery(rows, formats, params, warnings)
        cam = rows.get("CAM")
        if cam is not None and cam.has("Lat"):
            # CAM: the autopilot's trigger, logged with the vehicle's position (no camera attitude).
            n = len(cam)
            index = cam.col("Img", "I") if cam.has("Img") else np.arange(n, dtype=float)
            rel = cam.col("RelAlt")
            nan = np.full(n, np.nan)
            chans["/camera/capture"] = channel(
                "/camera/capture", cam.times, source=np.full(n, "CAMERA_TRIGGER", dtype=object), image_index=index,
                lat_deg=cam.col("Lat"), lon_deg=cam.col("Lng"), alt_amsl_m=cam.col("Alt"),
                alt_rel_m=rel if rel is not None else nan, qw=nan, qx=nan, qy=nan, qz=nan)

        events = []
        armed_t, armed, land_t, landed = [], [], [], []
        ev = rows.get("EV")
        if ev is not None and ev.has("Id"):
            for t, i in zip(ev.times, ev.col("Id")):
                if i in (EV_ARMED, EV_DISARMED):
                    armed_t.append(t), armed.append(i == EV_ARMED)
                elif i in (EV_LAND_COMPLETE, EV_NOT_LANDED):
                    land_t.append(t), landed.append(i == EV_LAND_COMPLETE)
        arm = rows.get("ARM")
        if arm is not None and arm.has("ArmState") and not armed_t:
            armed_t, armed = list(arm.times), list(arm.col("ArmState") > 0)
        start = min((float(r.times[0]) for r in rows.values() if len(r)), default=0.0)
        if armed_t:
            # Before the first event the state was the other one: a log that starts at arming
            # (ArduCopter 4.x without LOG_DISARMED) holds only the DISARMED at its end.
            armed_t, armed = [start] + armed_t, [not armed[0]] + armed
            if land_t:
                land_t, landed = [start] + land_t, [not landed[0]] + landed
            else:
                warnings.append("no land detector events (EV LAND_COMPLETE / NOT_LANDED) in log: the flight "
                                "window is taken from the height above the point of arming")
            state, ev_ch = state_channel(armed_t, armed, *((land_t, landed) if land_t else ()))
            chans["/vehicle/state"] = state
            events.append(ev_ch)

        mode = rows.get("MODE")
        if mode is not None:
            numbers = mode.col("ModeNum", "Mode")
            chans["/vehicle/flight_mode"] = mode_channel(mode.times, [ardupilot_mode(vehicle, k) for k in numbers])
        err = rows.get("ERR")
        if err is not None and err.has("Subsys"):
            for t, sub, code in zip(err.times, err.col("Subsys"), err.col("ECode")):
                sub, code = int(sub), int(code)
                if sub in FAILSAFES:
                    detail = f"{FAILSAFES[sub]} failsafe " + ("cleared" if code == 0 else f"(code {code})")
                    texts.append((t, f"ERR: {detail}"))
                    if code:
                        events.append(event_channel([t], ["failsafe"], [detail]))
                else:
                    detail = f"{ERR_NAMES.get(sub, f'subsystem {sub}')} error " + \
                        ("cleared" if code == 0 else f"(code {code})")
                    texts.append((t, f"ERR: {detail}"))
                    if code:
                        events.append(event_channel([t], ["error"], [detail]))
        chans["/flight/event"] = merge_events(*events)
        if texts:
            texts.sort(key=lambda x: x[0])
            chans["/vehicle/status_text"] = channel(
                "/vehicle/status_text", [t for t, _ in texts],
                level=[3 if s.startswith("ERR:") else 2 for _, s in texts],
                message=np.array([s for _, s in texts], dtype=object),
                name=np.full(len(texts), "ardupilot", dtype=object))

        attachments: dict[str, bytes] = {}
        if cmd is not None and cmd.has("CNum") and (cmd.col("CNum") > 0).any():
            attachments["mission.plan"], progress = self._mission(cmd, rows.get("MISE"), chans.get(
                "/vehicle/flight_mode"), vehicle)
            if progress is not None:
                chans["/mission/progress"] = progress

        zero_ns = None
        week = gps.col("GWk", "Week") if gps is not None else None
        if gps is not None and week is not None and fixed is not None and fixed.any():
            week_ms = gps.col("GMS") if gps.has("GMS") else gps.col("TimeMS")
            unix = np.array([gps_to_unix_s(w, ms) for w, ms in zip(week[fixed], week_ms[fixed])])
            zero_ns = int(np.median(unix - gps.times[fixed]) * 1e9)
        else:
            warnings.append("no UTC in log (no GPS week and time with a fix): log_time counts from boot")
        fix = (gps_quality(gps.times, gps.col("Status"), gps.col("NSats"), gps.col("HDop"), chans.get("/vehicle/state"))
               if gps is not None and gps.has("Status") else "not in log")
        firmware = version or "unknown"
        text, record = params_record(params, "dataflash", "ardupilot", firmware)
        attachments[PARAMS_ATTACHMENT] = text
        flight = {"backend": "log", "source": "dataflash", "autopilot": "ardupilot", "vehicle": vehicle,
                  "frame": frame, "hardware": hardware, "firmware": firmware, "mission_name": path.stem,
                  "log_file": path.name, "gps_fix": fix}
        return flight_log(path, chans, flight, attachments=attachments, metadata={"params": record},
                          warnings=warnings, complete=complete, utc_at_zero_ns=zero_ns)

    @staticmethod
    def _battery(rows, formats, params, warnings):
        bat = rows.get("BAT")
        if bat is not None and bat.has("Volt"):
            inst = bat.col("Instance", "Inst")
            keep = inst == 0 if inst is not None else np.ones(len(bat), dtype=bool)
            amps = bat.col("Curr")[keep] if bat.has("Curr") else np.full(keep.sum(), np.nan)
            pct = bat.col("RemPct")
            wh = bat.col("EnrgTot")
            cols = dict(voltage_v=bat.col("Volt")[keep], current_a=amps,
                        remaining_pct=pct[keep] if pct is not None else np.full(keep.sum(), np.nan))
            if wh is not None:
                cols["consumed_wh"] = wh[keep]
            t, mah = bat.times[keep], bat.col("CurrTot")
            mah = mah[keep] if mah is not None else None
        elif "CURR" in rows and rows["CURR"].has("Volt"):
            curr = rows["CURR"]
            fmt = formats.get("CURR")
            chars = dict(zip(fmt.columns, fmt.format)) if fmt is not None else {}
            # Old CURR: Volt and Curr as plain int16 in centi-units (later logs: 'c', scaled by DFReader).
            v_scale = 0.01 if chars.get("Volt") in ("h", "H") else 1.0
            a_scale = 0.01 if chars.get("Curr") in ("h", "H") else 1.0
            t, amps, mah = curr.times, curr.col("Curr", scale=a_scale), curr.col("CurrTot")
            cols = dict(voltage_v=curr.col("Volt", scale=v_scale), current_a=amps, remaining_pct=np.full(len(t), np.nan))
            warnings.append("battery from CURR (an old ArduCopter log without BAT)")
        else:
            warnings.append("battery: not in log (no BAT or CURR messages)")
            return None
        no_sensor = not np.isfinite(amps).any() or np.nanmax(np.abs(amps), initial=0.0) == 0
        if no_sensor:
            cols["current_a"] = np.full(len(t), np.nan)
            warnings.append("battery current: not in log (no current sensor): no Wh or energy")
        capacity = params.get("BATT_CAPACITY")
        if not np.isfinite(cols["remaining_pct"]).any() and not no_sensor and mah is not None and capacity \
                and capacity.value > 0:
            cols["remaining_pct"] = np.clip(100.0 - 100.0 * mah / capacity.value, 0.0, 100.0)
            warnings.append(f"battery % from the used mAh over BATT_CAPACITY {capacity.value:g} mAh (ArduPilot's "
                            "own rule; the log has no remaining %)")
        return channel("/vehicle/battery", t, **cols)

    @staticmethod
    def _mission(cmd, mise, modes, vehicle):
        """The uploaded mission (the last CMD of every number; 0 is home) as a .plan, and
        the progress: MISE (an item started) where logged, else the CMDs written while
        the vehicle flew its mission (ArduPilot logs each item as it starts it)."""
        nums, t = cmd.col("CNum").astype(int), cmd.times
        frames = cmd.col("Frame")
        last = {}
        for i, k in enumerate(nums):
            last[k] = i
        home_i = last.get(0)
        home = (cmd.col("Lat")[home_i], cmd.col("Lng")[home_i], cmd.col("Alt")[home_i]) if home_i is not None \
            else (0.0, 0.0, 0.0)
        items = []
        for k in sorted(n for n in last if n > 0):
            i = last[k]
            command = int(cmd.col("CId")[i])
            frame = int(frames[i]) if frames is not None else (3 if command in (16, 17, 18, 19, 21, 22) else 2)
            params = [cmd.col(f"Prm{j}")[i] for j in range(1, 5)] + [cmd.col("Lat")[i], cmd.col("Lng")[i],
                                                                    cmd.col("Alt")[i]]
            items.append((command, frame, params))
        plan = plan_document(items, home, firmware_type=3, vehicle_type=1 if vehicle == "plane" else 2)
        total = int(cmd.col("CTot").max()) if cmd.has("CTot") else len(last)
        if mise is not None and mise.has("CNum"):
            pt, current = mise.times, mise.col("CNum")
        else:
            if modes is None:
                return plan, None
            in_mission = np.array([m == "MISSION" for m in
                                   np.asarray(modes["mode"])[np.clip(np.searchsorted(modes.t, t, "right") - 1, 0, None)]])
            pick = in_mission & (np.searchsorted(modes.t, t, "right") > 0) & (nums > 0)
            pt, current = t[pick], nums[pick]
        if not len(pt):
            return plan, None
        return plan, channel("/mission/progress", pt, current=current, total=np.full(len(pt), float(total)))


READER = DataFlashReader()
