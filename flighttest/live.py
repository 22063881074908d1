"""Watching a flight while it flies (issue 25.2-3): every message the recorder writes is
also offered to a live sink, which may be slow, stalled or gone without costing the
recording anything.

A sink is a `publish(topic, schema, log_ns, data)` function run on a thread of its own
behind a bounded queue (`LiveFeed`): the recorder's `offer` never blocks; when the queue
is full the message is dropped for the viewer only and counted. Sinks:

- `foxglove`: the Foxglove SDK's WebSocket server (ws://127.0.0.1:8765 by default),
  every recorded topic as a channel with the MCAP's own JSON schema, the 3D scene included;
- `rerun`: a Rerun viewer (spawned, or at a gRPC URL), fed the flight's track, attitude
  and battery as `review` names them (logs.review's entity paths).
"""
from __future__ import annotations

import json
import queue
import threading
from dataclasses import dataclass
from typing import Callable, Protocol

QUEUE_MESSAGES = 4096          # about 10 s of a flight's messages at 40x
FOXGLOVE_DEFAULT = ("127.0.0.1", 8765)
LIVE_KINDS = ("foxglove", "rerun")


class LiveError(ValueError):
    """A --live value that names no sink, or a sink that cannot start."""


Publish = Callable[[str, dict, int, bytes], None]   # (topic, schema, log_ns, JSON data)


class LiveSink(Protocol):
    def offer(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None: ...
    def snapshot(self) -> "LiveStats": ...


@dataclass(frozen=True)
class LiveStats:
    sink: str
    offered: int
    dropped: int
    error: str = ""

    def describe(self) -> str:
        text = f"{self.sink}: {self.offered - self.dropped} of {self.offered} messages live, {self.dropped} dropped"
        return text + (f" ({self.error})" if self.error else "")

    def record(self) -> dict[str, str]:
        """The recording's `live` metadata record."""
        return {"sink": self.sink, "offered": str(self.offered), "dropped": str(self.dropped), "error": self.error}


class LiveFeed:
    """A bounded queue in front of `publish`, drained by a daemon thread; `tap(prefix)`
    is one flight's way in (its own counts, its topics under `prefix` for a stream of
    several vehicles). A publish that raises stops the feed (the error is kept for the
    summary); the recording goes on."""

    def __init__(self, name: str, publish: Publish, *, capacity: int = QUEUE_MESSAGES, on_close=None):
        self.name = name
        self._publish = publish
        self._on_close = on_close
        self._queue: queue.Queue = queue.Queue(maxsize=capacity)
        self.error = ""
        self.failed_after_queue = 0   # taken from the queue but not delivered (the viewer broke)
        self._thread = threading.Thread(target=self._drain, name=f"live-{name}", daemon=True)
        self._thread.start()

    def tap(self, prefix: str = "") -> "LiveTap":
        return LiveTap(self, prefix)

    def put(self, item) -> bool:
        if self.error:
            return False
        try:
            self._queue.put_nowait(item)
            return True
        except queue.Full:   # the viewer is behind: it loses this one, the recording does not
            return False

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._publish(*item)
            except Exception as exc:   # a broken viewer must not take the flight down
                self.error = self.error or f"{type(exc).__name__}: {exc}"
                self.failed_after_queue += 1

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the feed once what is queued went out (at most `timeout_s`)."""
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)
        if self._on_close is not None:
            self._on_close()


class LiveTap:
    """One flight's messages into a LiveFeed (what a Recorder is given as `live`)."""

    def __init__(self, feed: LiveFeed, prefix: str = ""):
        self.feed, self.prefix = feed, prefix
        self.offered = self.dropped = 0

    def offer(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        self.offered += 1
        if not self.feed.put((self.prefix + topic, schema, log_ns, data)):
            self.dropped += 1

    def snapshot(self) -> LiveStats:
        return LiveStats(self.feed.name, self.offered, self.dropped, self.feed.error)


def parse_live(text: str) -> tuple[str, str]:
    """"foxglove", "foxglove=ws://HOST:PORT", "rerun", "rerun=URL" -> (kind, address)."""
    kind, _, address = text.partition("=")
    kind = kind.strip().lower()
    if kind not in LIVE_KINDS:
        raise LiveError(f"--live {text!r}: one of {', '.join(LIVE_KINDS)} (optionally =ADDRESS)")
    if kind == "foxglove" and address:
        _foxglove_address(address)
    return kind, address.strip()


def _foxglove_address(address: str) -> tuple[str, int]:
    value = address[len("ws://"):] if address.startswith("ws://") else address
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise LiveError(f"--live foxglove={address}: not ws://HOST:PORT (e.g. ws://127.0.0.1:8765)")
    return host, int(port)


class FoxglovePublisher:
    """The Foxglove SDK's WebSocket server and one channel per topic, made when the
    topic's first message comes (the MCAP's schema, JSON encoding)."""

    def __init__(self, address: str = ""):
        import foxglove   # only for --live foxglove

        self._foxglove = foxglove
        host, port = _foxglove_address(address) if address else FOXGLOVE_DEFAULT
        try:
            self.server = foxglove.start_server(name="flighttest", host=host, port=port)
        except Exception as exc:   # the port is taken, the host is not ours
            raise LiveError(f"--live foxglove: cannot serve on ws://{host}:{port}: {exc}") from None
        self.url = f"ws://{host}:{self.server.port}"
        self._channels: dict[str, object] = {}

    def __call__(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            fg = self._foxglove
            channel = fg.Channel(topic, message_encoding="json",
                                 schema=fg.Schema(name=schema.get("title", topic), encoding="jsonschema",
                                                  data=json.dumps(schema).encode()))
            self._channels[topic] = channel
        channel.log(data, log_time=log_ns)

    def stop(self) -> None:
        self.server.stop()


class RerunPublisher:
    """A Rerun viewer fed as the flight flies, with `review`'s entity names: the vehicle
    and its track on the map view (geo/NAME/...) and in the local frame about the first
    fix (world/NAME/...), and altitude and battery series (series/QUANTITY/NAME), on the
    vehicle_time timeline."""

    TRACK_EVERY = 10   # the growing track is re-sent every this many fixes

    def __init__(self, address: str = "", name: str = "flight"):
        import rerun as rr   # only for --live rerun

        self._rr = rr
        self.name = name
        self.rec = rr.RecordingStream("flighttest", recording_id=None)
        try:
            if address:
                self.rec.connect_grpc(address)
            else:
                self.rec.spawn()
        except Exception as exc:   # no viewer to start, a URL nobody serves
            raise LiveError(f"--live rerun{'=' + address if address else ''}: {exc}") from None
        self.url = address or "a spawned viewer"
        self._origin = None
        self._track: dict[str, list] = {}

    def __call__(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        rr, rec = self._rr, self.rec
        channel = next((c for c in ("/vehicle/global_position", "/vehicle/battery") if topic.endswith(c)), None)
        if channel is None:
            return
        name = topic[:-len(channel)].strip("/").replace("/", "_") or self.name   # a vehicle's prefix
        body = json.loads(data)
        rec.set_time("vehicle_time", duration=float(body["t"]))
        if channel == "/vehicle/battery":
            if body.get("remaining_pct") is not None:
                rec.log(f"series/battery/{name}", rr.Scalars(float(body["remaining_pct"])))
            return
        lat, lon, amsl = body.get("lat_deg"), body.get("lon_deg"), body.get("alt_amsl_m")
        if lat is None or lon is None or amsl is None:
            return
        from planner.geometry.geodesy import point_to_enu
        from planner.geometry.proxy import GeoOrigin

        if self._origin is None:
            self._origin = GeoOrigin(lat, lon, amsl - (body.get("alt_rel_m") or 0.0))
        xyz = [float(v) for v in point_to_enu(self._origin, lat, lon, amsl)]
        rec.log(f"geo/{name}/vehicle", rr.GeoPoints(lat_lon=[[lat, lon]], radii=rr.Radius.ui_points(6.0)))
        rec.log(f"world/{name}/vehicle", rr.Points3D([xyz], radii=[0.6]))
        rec.log(f"series/altitude/{name}", rr.Scalars(float(amsl)))
        track = self._track.setdefault(name, [])
        track.append(xyz)
        if len(track) % self.TRACK_EVERY == 1:
            rec.log(f"world/{name}/flown", rr.LineStrips3D([track], radii=[0.1]))

    def stop(self) -> None:
        self.rec.flush()


def open_live(spec: str, *, name: str = "flight") -> tuple[LiveFeed, str]:
    """The feed for a --live value, and where to watch it."""
    kind, address = parse_live(spec)
    publisher = FoxglovePublisher(address) if kind == "foxglove" else RerunPublisher(address, name)
    return LiveFeed(kind, publisher, on_close=publisher.stop), publisher.url
