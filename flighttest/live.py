"""Watching a flight while it flies (issue 25.2-3): every message the recorder writes is
also offered to a live sink, which may be slow, stalled or gone without costing the
recording anything.

A sink is a publisher, `publish(topic, schema, log_ns, data)`, run on a thread of its own
behind a bounded queue (`LiveFeed`): the recorder's `offer` never blocks; when the queue
is full the message is dropped for the viewer only and counted. A publisher may also have
`begin(prefix, records)`, called on that thread before a flight's first message with the
flight's attachments and metadata records so far (its mission, map, targets, camera:
what a viewer draws before anything flies), and `beyond()`, what it can say about what
happens to the messages after the feed (for the summary). Sinks:

- `foxglove`: the Foxglove SDK's WebSocket server (ws://127.0.0.1:8765 by default),
  every recorded topic as a channel with the MCAP's own JSON schema, the 3D scene included;
  a client that subscribes late still gets the scene, the mission and the vehicle's state;
- `rerun`: a Rerun viewer (spawned, or at a gRPC URL) fed what `review` draws, under its
  entity names (logs/live_review.py: it draws with logs.review, a package this one does
  not import, so the console-script layer adds it to SINKS).
"""
from __future__ import annotations

import json
import logging
import queue
import re
import threading
from dataclasses import dataclass, field
from typing import Callable, Protocol

QUEUE_MESSAGES = 4096          # about 10 s of a flight's messages at 40x
FOXGLOVE_DEFAULT = ("127.0.0.1", 8765)
FOXGLOVE_BACKLOG = 1024        # the SDK's own default, said in the summary
LIVE_KINDS = ("foxglove", "rerun")


class LiveError(ValueError):
    """A --live value that names no sink, or a sink that cannot start."""


Publish = Callable[[str, dict, int, bytes], None]   # (topic, schema, log_ns, JSON data)


class LiveSink(Protocol):
    """What a Recorder is given as `live`."""

    def offer(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None: ...
    def attach(self, name: str, data: bytes) -> None: ...
    def metadata(self, name: str, record: dict[str, str]) -> None: ...
    def snapshot(self) -> "LiveStats": ...


@dataclass(frozen=True)
class LiveStats:
    """One flight's (or a whole feed's) counts. `offered` and `dropped` are exact: the
    messages the recorder offered and those the feed's queue had no room for. `beyond`
    is the sink's own word on what happens after the feed, where it cannot count."""

    sink: str
    offered: int
    dropped: int
    error: str = ""
    beyond: str = ""

    def describe(self) -> str:
        text = (f"{self.sink}: {self.offered - self.dropped} of {self.offered} messages passed on, "
                f"{self.dropped} dropped in the feed")
        text += f"; {self.beyond}" if self.beyond else ""
        return text + (f" ({self.error})" if self.error else "")

    def record(self) -> dict[str, str]:
        """The recording's `live` metadata record."""
        return {"sink": self.sink, "offered": str(self.offered), "dropped": str(self.dropped), "error": self.error,
                "beyond": self.beyond}


class LiveFeed:
    """A bounded queue in front of a publisher, drained by a daemon thread; `tap(prefix)`
    is one flight's way in (its own counts, its topics under `prefix` for a stream of
    several vehicles). A publish that raises stops the feed (the error is kept for the
    summary); the recording goes on."""

    def __init__(self, name: str, publish: Publish, *, capacity: int = QUEUE_MESSAGES, on_close=None):
        self.name = name
        self._publish = publish
        self._begin = getattr(publish, "begin", None)
        self._on_close = on_close
        self._queue: queue.Queue = queue.Queue(maxsize=capacity)
        self.error = ""
        self.failed_after_queue = 0   # taken from the queue but not delivered (the viewer broke)
        self.taps: list[LiveTap] = []
        self._begun: set[int] = set()
        self._closing = threading.Event()     # drain what is queued, then stop
        self._abandoned = threading.Event()   # stop now: what is left is dropped
        self._lost = threading.Lock()         # the two threads count what is left
        self._thread = threading.Thread(target=self._drain, name=f"live-{name}", daemon=True)
        self._thread.start()

    def tap(self, prefix: str = "") -> "LiveTap":
        tap = LiveTap(self, prefix)
        self.taps.append(tap)
        return tap

    def put(self, item) -> bool:
        if self.error or self._abandoned.is_set():
            return False
        try:
            self._queue.put_nowait(item)
            return True
        except queue.Full:   # the viewer is behind: it loses this one, the recording does not
            return False

    def _drain(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                if self._closing.is_set():
                    return
                continue
            tap, topic, schema, log_ns, data = item
            if self._abandoned.is_set():
                with self._lost:
                    tap.dropped += 1
                return
            try:
                if self._begin is not None and id(tap) not in self._begun:
                    self._begun.add(id(tap))
                    # The records come before the flight's first message (flighttest.flight
                    # attaches them first), and are never dropped: they wait on the tap.
                    self._begin(tap.prefix, dict(tap.records))
                self._publish(tap.prefix + topic, schema, log_ns, data)
            except Exception as exc:   # a broken viewer must not take the flight down
                self.error = self.error or f"{type(exc).__name__}: {exc}"
                self.failed_after_queue += 1

    def beyond(self) -> str:
        beyond = getattr(self._publish, "beyond", None)
        return beyond() if beyond is not None else ""

    def snapshot(self) -> LiveStats:
        """Every flight's counts together (fly-operation and run: one stream)."""
        return LiveStats(self.name, sum(t.offered for t in self.taps), sum(t.dropped for t in self.taps),
                         self.error, self.beyond())

    def close(self, stall_s: float = 2.0) -> None:
        """Stop the feed once what is queued went out: wait while the viewer takes
        messages (a busy machine may leave thousands queued at landing), give up once it
        took none for `stall_s`; what it never got is counted as dropped."""
        self._closing.set()
        left = None
        while self._thread.is_alive():
            size = self._queue.qsize()
            if left is not None and size >= left:
                break
            left = size
            self._thread.join(stall_s)
        self._abandoned.set()
        with self._lost:
            while True:
                try:
                    self._queue.get_nowait()[0].dropped += 1
                except queue.Empty:
                    break
        if self._on_close is not None:
            try:
                self._on_close()
            except Exception as exc:   # the viewer is gone: the summary says so, the command ends
                self.error = self.error or f"{type(exc).__name__}: {exc}"


class LiveTap:
    """One flight's messages into a LiveFeed (what a Recorder is given as `live`), and its
    attachments and metadata records, kept here for the publisher's `begin` (a handful of
    small files per flight: no queue slot, so none is lost to a full queue)."""

    def __init__(self, feed: LiveFeed, prefix: str = ""):
        self.feed, self.prefix = feed, prefix
        self.offered = self.dropped = 0
        self.records: dict[str, bytes | dict[str, str]] = {}

    def offer(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        self.offered += 1
        if not self.feed.put((self, topic, schema, log_ns, data)):
            self.dropped += 1

    def attach(self, name: str, data: bytes) -> None:
        self.records[name] = data

    def metadata(self, name: str, record: dict[str, str]) -> None:
        self.records[name] = dict(record)

    def snapshot(self) -> LiveStats:
        return LiveStats(self.feed.name, self.offered, self.dropped, self.feed.error, self.feed.beyond())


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


# Written once at the start (flighttest.foxglove.FoxgloveView.statics) or only when they
# change: a client that subscribes later would never see them, so the last of each is
# sent again to it. /tf's last is kept per child frame (the map -> home transform is
# written once, home -> base_link at every fix).
LATCHED = ("/map/scene", "/mission/geojson", "/tf", "/vehicle/flight_mode", "/vehicle/state", "/mission/progress")
_OUTBOX_FULL = re.compile(r"outbox for client (\S+) full")


class _ServerLog(logging.Handler):
    """The Foxglove server's own log lines, kept from stderr; the one that says it dropped
    messages for a client ("outbox for client ADDR full") names that client. The SDK logs
    it at most once every 30 s (one throttle for all clients): the first always."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.behind: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        found = _OUTBOX_FULL.search(record.getMessage())
        if found and found.group(1) not in self.behind:
            self.behind.append(found.group(1))


_server_log: _ServerLog | None = None


def _listen_to_the_server_log() -> _ServerLog:
    """Once per process: the SDK takes its log level the first time only."""
    global _server_log
    if _server_log is not None:
        return _server_log
    handler = _server_log = _ServerLog()
    sdk = logging.getLogger("foxglove")
    sdk.addHandler(handler)
    sdk.setLevel(logging.INFO)
    sdk.propagate = False   # its INFO lines (clients coming and going) would tear the progress display
    import foxglove

    # set_log_level calls logging.basicConfig, which on an unconfigured root would send
    # every library's INFO lines to stderr; with a handler there for the call it does nothing.
    root, guard = logging.getLogger(), logging.NullHandler()
    root.addHandler(guard)
    try:
        foxglove.set_log_level(logging.INFO)   # the SDK forwards its log to Python's from now on
    finally:
        root.removeHandler(guard)
    return handler


@dataclass
class _Latched:
    """The last message of each LATCHED topic (and /tf child frame), and the channel to
    send it on again."""

    channel: object
    last: dict[str, tuple[bytes, int]] = field(default_factory=dict)


class FoxglovePublisher:
    """The Foxglove SDK's WebSocket server and one channel per topic, made when the
    topic's first message comes (the MCAP's schema, JSON encoding).

    The server is its own ServerListener: when a client subscribes to a LATCHED topic,
    the topic's last message goes out again. The SDK's Python Client carries no sink id,
    so it goes to every subscriber of that channel; each of these is a state (the scene
    replaces its entities by id), so a second copy changes nothing.

    The server keeps a bounded backlog per client (FOXGLOVE_BACKLOG messages) and drops
    its oldest when a client falls behind; it counts none of that and exposes no count.
    What can be known is said in `beyond()`: how many clients subscribed, and the
    clients the server's log said it dropped for."""

    def __init__(self, address: str = ""):
        import foxglove   # only for --live foxglove

        self._foxglove = foxglove
        self._log = _listen_to_the_server_log()
        self._behind_from = len(self._log.behind)   # another server's clients, earlier in this process
        host, port = _foxglove_address(address) if address else FOXGLOVE_DEFAULT
        self._lock = threading.Lock()   # on_subscribe runs on the server's thread, __call__ on the feed's
        self._channels: dict[str, object] = {}
        self._latched: dict[str, _Latched] = {}
        self._clients: set[int] = set()
        try:
            self.server = foxglove.start_server(name="flighttest", host=host, port=port, server_listener=self,
                                                message_backlog_size=FOXGLOVE_BACKLOG)
        except Exception as exc:   # the port is taken, the host is not ours
            raise LiveError(f"--live foxglove: cannot serve on ws://{host}:{port}: {exc}") from None
        self.url = f"ws://{host}:{self.server.port}"

    def __call__(self, topic: str, schema: dict, log_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            fg = self._foxglove
            channel = fg.Channel(topic, message_encoding="json",
                                 schema=fg.Schema(name=schema.get("title", topic), encoding="jsonschema",
                                                  data=json.dumps(schema).encode()))
            self._channels[topic] = channel
        if topic.endswith(LATCHED):
            key = json.loads(data).get("child_frame_id", "") if topic.endswith("/tf") else ""
            with self._lock:   # kept before it is sent: a client subscribing in between gets it twice, never not
                self._latched.setdefault(topic, _Latched(channel)).last[key] = (data, log_ns)
        channel.log(data, log_time=log_ns)

    # foxglove.websocket.ServerListener
    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._clients.add(client.id)
            latched = self._latched.get(channel.topic)
            again = list(latched.last.values()) if latched is not None else []
        for data, log_ns in again:
            latched.channel.log(data, log_time=log_ns)   # the server subscribed the client before calling us

    def on_unsubscribe(self, client, channel) -> None:
        pass   # the server calls it (and logs an error where it is missing); a client's count stays

    def beyond(self) -> str:
        clients = len(self._clients)
        if not clients:
            return "no client subscribed"
        behind = self._log.behind[self._behind_from:]
        said = (f"it reported a full one for {', '.join(behind)}" if behind else "it reported none full")
        return (f"{clients} client{'s' if clients > 1 else ''}; the server does not count what it drops from a "
                f"client's {FOXGLOVE_BACKLOG}-message backlog, {said}")

    def stop(self) -> None:
        self.server.stop()


# kind -> (address) -> a publisher with .url and .stop(). `rerun` is added by the
# console-script layer (flighttest.cli): it draws with logs.review.
SINKS: dict[str, Callable[[str], object]] = {"foxglove": FoxglovePublisher}


def open_live(spec: str) -> tuple[LiveFeed, str]:
    """The feed for a --live value, and where to watch it."""
    kind, address = parse_live(spec)
    make = SINKS.get(kind)
    if make is None:
        raise LiveError(f"--live {kind}: not available here (the flighttest console script provides it)")
    publisher = make(address)
    return LiveFeed(kind, publisher, on_close=publisher.stop), publisher.url
