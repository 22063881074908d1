"""`--live rerun` (issue 25.2): a Rerun viewer fed as the flight flies with what `review`
draws of it — review's entity names, review's frame (the map's origin, else the launch
point), drawn with review's own functions (logs.review) from the flight's own records.

When a flight begins (flighttest.live's `begin`, given the flight's attachments and
metadata: mission.plan, map.json, targets.json, the `flight` record), or at its first
fix where there is no map to give the frame: the map (world/map, geo/map), the target
names (world/targets), the planned route and zones (world/NAME/planned, fence, nofly),
the plots' colour and legend, and review's layout. Then, message by message, on the
vehicle_time timeline: the vehicle (world/NAME/vehicle, geo/NAME/vehicle), its track
(world/NAME/flown, geo/NAME/track, sent again every TRACK_EVERY fixes as it grows), the
camera's footprint (world/NAME/footprint), the altitude, speed, distance and battery
series, and the events and status texts (log/NAME).

NAME is review's name for the flight (its algorithm, else its mission's name) in a
stream of one flight; in a stream of several (fly-operation, run) the flight's topic
prefix (vehicle1, t000-vwsgaplus). Not live, as they need the whole flight: the DRI
per target, coverage as flown, where a failed flight stopped, the mission_time timeline.

flighttest.live does not import this package: the console script adds this sink to its
SINKS.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr

from flighttest.live import LiveError
from planner.geometry.geodesy import point_to_enu
from planner.geometry.proxy import GeoOrigin, ProxyMap

from .dri import target_centre
from .errors import LogError
from .flightlog import FlightLog, channel_of, flight_log
from .planned import planned_path, planned_zones
from .report import flight_texts
from .review import (APP_ID, PALETTE, blueprint, entity_name, footprints, log_map, log_route, log_series_lines,
                     log_target_names, same_map, spawn_viewer)
from .terrain_frame import ground_z

TEXT_TOPICS = ("/flight/event", "/vehicle/status_text")
STOP_TIMEOUT_S = 5.0
DRAWN = ("/vehicle/global_position", "/vehicle/local_position", "/vehicle/attitude", "/vehicle/battery",
         "/vehicle/state", *TEXT_TOPICS)


@dataclass
class _Flight:
    """One flight of the stream, as far as it has flown."""

    name: str
    colour: tuple[int, int, int]
    log: FlightLog                 # its records only: mission, map, targets, camera
    origin: GeoOrigin | None       # review's frame; None until the first fix where there is no map
    drawn: bool = False            # its static parts are in the viewer
    track: list = field(default_factory=list)       # (x, y, z) in the frame
    lat_lon: list = field(default_factory=list)
    rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))   # the latest attitude, radians
    local: tuple[float, np.ndarray] | None = None   # the latest local fix (t, ENU about home)
    fix_t: float = 0.0             # vehicle time of the latest fix
    distance_m: float = 0.0
    in_air: bool = False


class RerunPublisher:
    """A flighttest.live publisher: a Rerun recording stream to a viewer at `address`
    (a rerun+http:// URL), or to one spawned."""

    TRACK_EVERY = 10   # the growing track is sent again every this many fixes

    def __init__(self, address: str = ""):
        self.rec = rr.RecordingStream(APP_ID, recording_id=None)
        try:
            if not address:
                spawn_viewer(self.rec)
            self.rec.connect_grpc(address or None)
        except LogError:   # review's words name its own --save
            raise LiveError("--live rerun: cannot spawn a Rerun viewer here (no display, or no viewer to start); "
                            "give a running viewer's URL: --live rerun=rerun+http://HOST:PORT/proxy") from None
        except Exception as exc:   # a URL that is not one
            raise LiveError(f"--live rerun{'=' + address if address else ''}: {exc}") from None
        self.url = address or "a spawned viewer"
        self._flights: dict[str, _Flight] = {}
        self._map: ProxyMap | None = None      # the map drawn under world/map (review: the first flight's)
        self._targets_drawn = False

    def begin(self, prefix: str, records: dict) -> None:
        attachments = {k: v for k, v in records.items() if isinstance(v, bytes)}
        metadata = {k: v for k, v in records.items() if isinstance(v, dict)}
        log = flight_log(Path(prefix.strip("/") or "flight"), {}, metadata, attachments)
        known = self._flights.get(prefix)   # a vehicle's next sortie keeps its name and colour
        name = known.name if known else entity_name(prefix.strip("/").replace("/", "_") or log.label)
        colour = known.colour if known else PALETTE[len(self._flights) % len(PALETTE)]
        flight = self._flights[prefix] = _Flight(name, colour, log, log.proxy.origin if log.proxy else None)
        self.rec.send_blueprint(blueprint([f.name for f in self._flights.values()]))
        if flight.origin is not None:
            self._statics(flight)

    def _statics(self, flight: _Flight) -> None:
        """What review draws of a flight before it flies, in its frame."""
        rec, log = self.rec, flight.log
        if log.proxy is not None:
            if self._map is None:
                self._map = log.proxy
                log_map(rec, log.proxy)
            elif not same_map(log.proxy, self._map):   # flown over another map
                log_map(rec, log.proxy, f"world/{flight.name}/map", f"geo/{flight.name}/map")
        if log.targets and not self._targets_drawn:
            self._targets_drawn = True
            log_target_names(rec, [target_centre(t, flight.origin, log.proxy is not None) for t in log.targets],
                             [t.name for t in log.targets])
        try:
            log_route(rec, flight.name, planned_path(log, flight.origin), planned_zones(log, flight.origin),
                      flight.colour)
        except LogError:
            pass   # an unreadable mission.plan: review warns; live there is no route to draw
        log_series_lines(rec, flight.name, flight.colour, log.label)
        flight.drawn = True

    def __call__(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        channel = next((c for c in DRAWN if topic.endswith(c)), None)
        flight = self._flights.get(topic[:-len(channel)]) if channel else None
        if flight is None:
            return
        body = json.loads(data)
        rec, name = self.rec, flight.name
        t = float(body["t"])
        rec.set_time("vehicle_time", duration=t)
        if channel in TEXT_TOPICS:
            # review's wording and levels (logs.report.flight_texts), one message at a time
            for _, level, text in flight_texts(FlightLog(flight.log.path, {channel: channel_of(channel, [(log_ns, data)])},
                                                         {}, {})):
                rec.log(f"log/{name}", rr.TextLog(text, level=level.upper()))
        elif channel == "/vehicle/battery":
            if _number(body.get("remaining_pct")):
                rec.log(f"series/battery/{name}", rr.Scalars(float(body["remaining_pct"])))
        elif channel == "/vehicle/state":
            flight.in_air = bool(body.get("in_air"))
        elif channel == "/vehicle/attitude":
            rpy = [body.get(k) for k in ("roll_deg", "pitch_deg", "yaw_deg")]
            if all(_number(v) for v in rpy):
                flight.rpy = np.radians(rpy)
        elif channel == "/vehicle/local_position":
            self._local(flight, t, body)
        else:
            self._fix(flight, body)

    def _local(self, flight: _Flight, t: float, body: dict) -> None:
        """Speed and distance as review has them: from the autopilot's local position
        (smoother than GPS), the distance counted while in the air."""
        ned = [body.get(k) for k in ("north_m", "east_m", "down_m")]
        if not all(_number(v) for v in ned):
            return
        here = np.array([ned[1], ned[0], -ned[2]])
        if flight.local is not None and t > flight.local[0]:
            step = float(np.linalg.norm(here - flight.local[1]))
            if flight.in_air:
                flight.distance_m += step
            self.rec.log(f"series/speed/{flight.name}", rr.Scalars(step / (t - flight.local[0])))
            self.rec.log(f"series/distance/{flight.name}", rr.Scalars(flight.distance_m))
        flight.local = (t, here)

    def _fix(self, flight: _Flight, body: dict) -> None:
        lat, lon, amsl = body.get("lat_deg"), body.get("lon_deg"), body.get("alt_amsl_m")
        if not (_number(lat) and _number(lon) and _number(amsl)):
            return
        if flight.origin is None:   # no map: review's frame is the launch point (logs.track.home_origin)
            rel = body.get("alt_rel_m")
            flight.origin = GeoOrigin(lat, lon, amsl - (rel if _number(rel) else 0.0))
        if not flight.drawn:
            self._statics(flight)
        rec, name = self.rec, flight.name
        xyz = np.array(point_to_enu(flight.origin, lat, lon, amsl), dtype=float)
        rec.log(f"world/{name}/vehicle", rr.Points3D([xyz], radii=[0.6]))
        rec.log(f"geo/{name}/vehicle", rr.GeoPoints(lat_lon=[[lat, lon]]))
        rec.log(f"series/altitude/{name}", rr.Scalars(float(amsl)))
        camera, proxy = flight.log.camera, flight.log.proxy
        if camera is not None:
            ground = ground_z(proxy, xyz[None, :2]) if proxy is not None else 0.0
            rec.log(f"world/{name}/footprint", rr.LineStrips3D(list(footprints(camera, xyz[None], flight.rpy[None], ground))))
        flight.track.append(xyz)
        flight.lat_lon.append((lat, lon))
        flight.fix_t = float(body["t"])
        if len(flight.track) % self.TRACK_EVERY == 1:
            self._track(flight)

    def _track(self, flight: _Flight) -> None:
        self.rec.log(f"world/{flight.name}/flown", rr.LineStrips3D([flight.track], colors=[flight.colour], radii=[0.1]))
        self.rec.log(f"geo/{flight.name}/track", rr.GeoLineStrings(lat_lon=[flight.lat_lon], colors=[flight.colour]))

    def stop(self) -> None:
        for flight in self._flights.values():   # the whole track, its last fixes too
            if flight.track:
                self.rec.set_time("vehicle_time", duration=flight.fix_t)
                self._track(flight)
        try:   # a viewer that is not there would hold the command for ever
            self.rec.flush(timeout_sec=STOP_TIMEOUT_S)
        except Exception as exc:
            raise LiveError(f"the viewer did not take the data within {STOP_TIMEOUT_S:g} s ({exc})") from None
        finally:
            self.rec.disconnect()


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
