"""Synthetic flights with known answers, written as real MCAP files per
docs/mcap-format.md (the same records flighttest's recorder writes).

A flight is a polyline in the map's local ENU frame flown at given speeds: the vehicle
sits on the ground for `ground_s`, flies the segments, and sits again for `ground_s`.
Battery draw is a constant power while in the air, so every metric has a closed form.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import Writer

from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import Mission, Waypoint

MEADOWBROOK = GeoOrigin(47.5177, -121.8062, 126.9)
MASS_KG = 1.5
G = 9.80665


@dataclass(frozen=True, eq=False)
class SyntheticFlight:
    t: np.ndarray  # (n,) vehicle time, s
    xyz: np.ndarray  # (n, 3) local ENU, m (z above the map's ground)
    in_air: np.ndarray  # (n,) bool
    yaw_deg: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    takeoff_s: float
    landing_s: float
    power_w: float
    capacity_wh: float
    voltage_v: float = 16.0

    @property
    def air_time_s(self) -> float:
        return self.landing_s - self.takeoff_s


def path_flight(points, speeds, *, holds: dict[int, float] | None = None,
                rate_hz: float = 10.0, ground_s: float = 5.0, power_w: float = 135.0,
                capacity_wh: float = 59.0, yaw_deg: float = 0.0, roll_deg: float = 0.0,
                pitch_deg: float = 0.0) -> SyntheticFlight:
    """Fly `points` ((k, 3) ENU, the first and last on the ground) at `speeds` (k-1 m/s),
    holding `holds[i]` seconds at point i."""
    points = np.asarray(points, dtype=float)
    speeds = np.broadcast_to(np.asarray(speeds, dtype=float), (len(points) - 1,))
    seg_t = np.linalg.norm(np.diff(points, axis=0), axis=1) / speeds
    for i, hold in sorted((holds or {}).items(), reverse=True):
        points = np.insert(points, i, points[i], axis=0)
        seg_t = np.insert(seg_t, i, hold)
    knots_t = ground_s + np.concatenate([[0.0], np.cumsum(seg_t)])
    end = knots_t[-1] + ground_s
    t = np.union1d(np.arange(0.0, end + 1e-9, 1.0 / rate_hz), knots_t)
    xyz = np.column_stack([np.interp(t, knots_t, points[:, i]) for i in range(3)])
    in_air = (t >= knots_t[0]) & (t < knots_t[-1])
    n = len(t)
    return SyntheticFlight(t, xyz, in_air, np.full(n, yaw_deg), np.full(n, roll_deg),
                           np.full(n, pitch_deg), float(knots_t[0]), float(knots_t[-1]),
                           power_w, capacity_wh)


def leg_flight(**kw) -> SyntheticFlight:
    """Climb 20 m at 2 m/s, a straight 100 m leg east at 5 m/s, descend 20 m at 2 m/s:
    140 m in 40 s."""
    pts = [(0, 0, 0), (0, 0, 20), (100, 0, 20), (100, 0, 0)]
    return path_flight(pts, [2.0, 5.0, 2.0], **kw)


def climb_flight(**kw) -> SyntheticFlight:
    """Climb 60 m at 3 m/s and come straight down at 3 m/s: 120 m in 40 s."""
    return path_flight([(0, 0, 0), (0, 0, 60), (0, 0, 0)], [3.0, 3.0], **kw)


def hover_flight(hover_s: float = 60.0, **kw) -> SyntheticFlight:
    """Climb 10 m at 2 m/s, hover `hover_s`, descend at 2 m/s: 20 m in 10 + hover_s s."""
    return path_flight([(0, 0, 0), (0, 0, 10), (0, 0, 0)], [2.0, 2.0], holds={1: hover_s}, **kw)


def local_mission(origin: GeoOrigin, enu, *, name: str, takeoff_alt_agl: float, algorithm: str = "test",
                  acceptance_m: float = 2.0, cruise_speed_ms: float = 5.0) -> Mission:
    """A Mission flying local ENU `enu` points (m, z above ground) from a launch at `origin`."""
    enu = np.asarray(enu, dtype=float).reshape(-1, 3)
    lla = enu_to_geodetic(origin, enu)
    waypoints = tuple(Waypoint(x=e[0], y=e[1], z=e[2], lat_deg=g[0], lon_deg=g[1], alt_amsl_m=g[2],
                               acceptance_m=acceptance_m) for e, g in zip(enu, lla))
    return Mission(name=name, algorithm=algorithm, launch_lat_deg=origin.lat_deg, launch_lon_deg=origin.lon_deg,
                   launch_amsl_m=origin.ground_amsl_m, takeoff_alt_agl=takeoff_alt_agl, waypoints=waypoints,
                   cruise_speed_ms=cruise_speed_ms)


def _schema(name: str) -> bytes:
    return json.dumps({"title": name, "type": "object"}).encode()


def flight_messages(flight: SyntheticFlight, origin: GeoOrigin = MEADOWBROOK, *,
                    truth: bool = True, battery_hz: float = 1.0) -> list[tuple[str, float, dict]]:
    """(topic, vehicle time s, payload without `t`) of every message, in time order."""
    home = flight.xyz[0]
    lla = enu_to_geodetic(origin, flight.xyz)
    home_amsl = float(lla[0, 2])
    vel = np.gradient(flight.xyz, flight.t, axis=0)
    msgs: list[tuple[str, float, dict]] = []
    for i, t in enumerate(flight.t):
        x, y, z = flight.xyz[i]
        msgs.append(("/vehicle/global_position", t, {
            "lat_deg": lla[i, 0], "lon_deg": lla[i, 1], "alt_amsl_m": lla[i, 2],
            "alt_rel_m": lla[i, 2] - home_amsl}))
        msgs.append(("/vehicle/local_position", t, {
            "north_m": y - home[1], "east_m": x - home[0], "down_m": -(z - home[2]),
            "vn_ms": vel[i, 1], "ve_ms": vel[i, 0], "vd_ms": -vel[i, 2]}))
        msgs.append(("/vehicle/attitude", t, {
            "roll_deg": flight.roll_deg[i], "pitch_deg": flight.pitch_deg[i],
            "yaw_deg": flight.yaw_deg[i], "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0}))
    # Battery: constant power in the air; remaining falls linearly with energy drawn.
    tb = np.arange(0.0, flight.t[-1] + 1e-9, 1.0 / battery_hz)
    air = np.clip(tb, flight.takeoff_s, flight.landing_s) - flight.takeoff_s
    used_wh = flight.power_w * air / 3600.0
    for t, wh in zip(tb, used_wh):
        airborne = flight.takeoff_s <= t < flight.landing_s
        msgs.append(("/vehicle/battery", t, {
            "voltage_v": flight.voltage_v,
            "current_a": flight.power_w / flight.voltage_v if airborne else 0.0,
            "remaining_pct": 100.0 - 100.0 * wh / flight.capacity_wh, "consumed_wh": wh}))
        if truth:
            msgs.append(("/sim/truth", t, {"power_w": flight.power_w if airborne else 0.0,
                                           "thrust_n": MASS_KG * G if airborne else 0.0,
                                           "wind_ms": 0.0}))
    # State at 1 Hz and at each change, as the recorder does.
    change = np.flatnonzero(np.diff(flight.in_air.astype(int))) + 1
    for i in sorted(set(np.flatnonzero(np.isclose(flight.t % 1.0, 0.0))) | set(change)):
        air_i = bool(flight.in_air[i])
        msgs.append(("/vehicle/state", flight.t[i], {
            "armed": bool(flight.takeoff_s - 1 <= flight.t[i] <= flight.landing_s + 1),
            "in_air": air_i, "landed_state": "IN_AIR" if air_i else "ON_GROUND"}))
    for t, mode in ((flight.takeoff_s, "TAKEOFF"), (flight.takeoff_s + 1, "MISSION"),
                    (flight.landing_s - 1, "LAND")):
        msgs.append(("/vehicle/flight_mode", t, {"mode": mode}))
    for t, event in ((0.0, "connected"), (flight.takeoff_s - 1, "armed"),
                     (flight.takeoff_s, "takeoff"), (flight.landing_s, "landed")):
        msgs.append(("/flight/event", t, {"event": event, "detail": ""}))
    msgs.append(("/mission/progress", flight.takeoff_s + 1, {"current": 0, "total": 2}))
    msgs.append(("/vehicle/status_text", 0.0, {
        "timestamp": {"sec": 0, "nsec": 0}, "level": 2, "message": "synthetic", "name": "",
        "file": "", "line": 0}))
    msgs.sort(key=lambda m: m[1])
    return msgs


def write_flight(path: Path, flight: SyntheticFlight, *, origin: GeoOrigin = MEADOWBROOK,
                 algorithm: str = "vwsga+", camera: dict | None = None,
                 attachments: dict[str, bytes] | None = None, truth: bool = True,
                 battery_hz: float = 1.0, chunk_size: int = 16 * 1024,
                 drop: tuple[str, ...] = (), finish: bool = True,
                 outcome: dict | None = None) -> Path:
    """Write `flight` as a flighttest MCAP recording (`outcome`: the recorded outcome,
    completed by default). `drop` leaves topics out;
    finish=False leaves the file as a killed recorder would: chunks flushed, no summary
    or footer."""
    path = Path(path)
    msgs = flight_messages(flight, origin, truth=truth, battery_hz=battery_hz)

    schema_names = {
        "/vehicle/global_position": "flighttest.GlobalPosition",
        "/vehicle/local_position": "flighttest.LocalPositionNed",
        "/vehicle/attitude": "flighttest.Attitude", "/vehicle/battery": "flighttest.Battery",
        "/vehicle/flight_mode": "flighttest.FlightMode", "/vehicle/state": "flighttest.VehicleState",
        "/mission/progress": "flighttest.MissionProgress", "/vehicle/status_text": "foxglove.Log",
        "/sim/truth": "flighttest.SimTruth", "/flight/event": "flighttest.FlightEvent"}
    f = path.open("wb")
    w = Writer(f, chunk_size=chunk_size)
    w.start(profile="", library="tests.flight_fixtures")
    flight_meta = {"backend": "embedded", "url": "", "autopilot": "px4", "speedup": "1",
                   "vehicle_profile": "test", "mission_name": f"{algorithm}-test",
                   "algorithm": algorithm, "flighttest_version": "0", "mavsdk_version": "4.1.0",
                   "started_utc": "2026-01-01T00:00:00Z"}
    if camera is not None:
        flight_meta["camera"] = json.dumps(camera)
    w.add_metadata("flight", flight_meta)
    for name, data in (attachments or {}).items():
        w.add_attachment(0, 0, name, "application/json", data)
    ids = {}
    for topic, name in schema_names.items():
        if (topic == "/sim/truth" and not truth) or topic in drop:
            continue
        ids[topic] = w.register_channel(topic, "json", w.register_schema(name, "jsonschema", _schema(name)))
    wall0 = 1_767_225_600 * 10**9
    for topic, t, payload in msgs:
        if topic not in ids:
            continue
        ns = int(round(t * 1e9))
        w.add_message(ids[topic], log_time=ns, publish_time=wall0 + ns,
                      data=json.dumps({"t": float(t), **payload}).encode())
    if finish:
        w.add_metadata("outcome", outcome or {"status": "completed", "reason": ""})
        w.finish()
    else:
        w.flush()
    f.close()
    return path


def record_flight(path: Path, flight: SyntheticFlight, *, origin: GeoOrigin = MEADOWBROOK,
                  algorithm: str = "vwsga+", camera: dict | None = None,
                  attachments: dict[str, bytes] | None = None) -> Path:
    """Write `flight` through flighttest's own Recorder (the producer side of the
    contract), for compatibility tests."""
    from flighttest.recorder import Recorder

    with Recorder(Path(path)) as rec:
        meta = {"backend": "embedded", "algorithm": algorithm, "mission_name": algorithm}
        if camera is not None:
            meta["camera"] = json.dumps(camera)
        rec.metadata("flight", meta)
        for name, data in (attachments or {}).items():
            rec.attach(name, data)
        for topic, t, payload in flight_messages(flight, origin):
            rec.write(topic, t, payload)
        rec.close(outcome={"status": "completed", "reason": ""})
    return Path(path)


def plan_json(origin: GeoOrigin, points, *, firmware: int = 12) -> bytes:
    """A QGroundControl .plan with NAV_WAYPOINTs at local ENU `points` (AMSL altitudes)."""
    lla = enu_to_geodetic(origin, np.asarray(points, dtype=float))
    items = [{"type": "SimpleItem", "command": 16, "frame": 0, "autoContinue": True,
              "doJumpId": i + 1, "params": [0, 0, 0, None, la, lo, alt], "Altitude": alt,
              "AltitudeMode": 2, "AMSLAltAboveTerrain": None}
             for i, (la, lo, alt) in enumerate(lla)]
    plan = {"fileType": "Plan", "version": 1, "groundStation": "tests",
            "mission": {"version": 2, "firmwareType": firmware, "vehicleType": 2,
                        "cruiseSpeed": 5, "hoverSpeed": 5,
                        "plannedHomePosition": [origin.lat_deg, origin.lon_deg, origin.ground_amsl_m],
                        "items": items},
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2}}
    return json.dumps(plan).encode()


def small_study(directory: Path, *, failed: str | None = None) -> list[Path]:
    """Four flights over one map (a tree hiding target G, target A in the open), two per
    FOV group: a 40 m "lawn" and a 30 m "vwsga+" pass over A with a 5 s hover. `failed`
    names a file (e.g. "vwsgaplus_46.mcap") recorded as a flight that failed mid-air."""
    from logs.targets import Target, dumps_targets
    from planner.geometry.proxy import Polyhedron, ProxyMap
    from planner.maps.mapfile import dumps_map
    from planner.vehicle.camera import THERMAL_46, VISUAL_85

    def square(cx, cy, half, z):
        return np.array([[cx - half, cy - half, z], [cx + half, cy - half, z],
                         [cx + half, cy + half, z], [cx - half, cy + half, z]], dtype=float)

    boundary = np.array([[-60, -60], [60, -60], [60, 60], [-60, 60]], dtype=float)
    tree = Polyhedron(square(10, 5, 3, 0), square(10, 5, 1, 15), "tree-1")
    proxy = ProxyMap(boundary, (tree,), MEADOWBROOK, epsilon=0.5, name="study")
    targets = [Target("A", 0.0, 0.0, 1.0, 1.0, kind="person"),
               Target("G", 10.0, 5.0, 1.0, 1.0, kind="person", occlusion="heavy")]
    paths = []
    for algorithm, camera, alt in (("lawn", THERMAL_46, 40), ("vwsga+", THERMAL_46, 30),
                                   ("lawn", VISUAL_85, 40), ("vwsga+", VISUAL_85, 30)):
        route = [(-50, 0, alt), (0, 0, alt)]
        attachments = {"map.json": dumps_map(proxy).encode(),
                       "targets.json": dumps_targets(targets).encode(),
                       "mission.plan": plan_json(MEADOWBROOK, route)}
        flight = path_flight([(-50, 0, 0), *route, (-50, 0, alt), (-50, 0, 0)],
                             [3, 5, 5, 3], holds={2: 5.0})
        name = f"{algorithm}_{camera.fov_deg:g}.mcap".replace("+", "plus")
        outcome = ({"status": "failed", "reason": "no telemetry for 0.2 s: the simulator stopped responding"}
                   if name == failed else None)
        paths.append(write_flight(directory / name, flight, algorithm=algorithm,
                                  camera=vars(camera), attachments=attachments, outcome=outcome))
    return paths


def mission_recording(path: Path, mission) -> Path:
    """An MCAP holding only `mission` as its mission.plan attachment (what readers of a
    recorded mission's meta need)."""
    from mcap.writer import Writer

    from planner.mission.missionfile import plan_document
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_attachment(create_time=0, log_time=0, name="mission.plan", media_type="application/json",
                              data=json.dumps(plan_document(mission)).encode())
        writer.finish()
    return Path(path)


# Notes this ground-station process makes about itself (MAVSDK's queue overflowed under
# load), which can fall between any two steps of a flight without being one.
PROCESS_NOTES = frozenset({"callbacks_dropped"})


def flight_events(recording) -> list[dict]:
    """A recording's /flight/event messages, the flight's own story only."""
    return [e for e in recording.topic("/flight/event") if e["event"] not in PROCESS_NOTES]
