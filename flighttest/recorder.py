"""One MCAP file per flight, as docs/mcap-format.md specifies.

`log_time` is UTC: the vehicle time of the sample plus the UTC instant of vehicle time
zero, fixed at the first sample (wall clock then, minus that sample's vehicle time) and
written as the `clock` metadata record, so flights sit at their real date on a viewer's
timeline and vehicle time stays exact (every payload's `t`). `publish_time` is the ground
station's wall clock. Chunks are small and flushed at least every `flush_interval_s` of
wall time, so a recorder that is killed leaves a file readable message by message up to
its last chunk.

A write the file system refuses (a full disk, a lost mount) stops the recording there:
`failure` says when and why, nothing more is written (what reached the disk stays
readable up to its last chunk), and the flight makes that a fault of its own
(flighttest.flight: "recording stopped at t = ... s").
"""
from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec
from mcap.exceptions import EndOfFile
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .foxglove import FoxgloveView
from .schemas import FOXGLOVE_TIMESTAMPED, TOPICS

CHUNK_BYTES = 64 * 1024


# JSON has no NaN: msgspec writes MAVLink's "unknown" NaNs (and infinities) as null,
# at any depth, and encodes several times faster than json.dumps (every sample of every
# vehicle goes through here, on the thread that also takes MAVSDK's callbacks).
_encode = msgspec.json.Encoder(enc_hook=lambda value: value.item()).encode   # numpy scalars


class Recorder:
    """Writes the channels of schemas.TOPICS, attachments and metadata records to `path`.

    Use as a context manager; `close(outcome=...)` writes the `outcome` record. `view`
    derives the Foxglove viewer channels (schemas.VIEWER_TOPICS) from the samples; `live`
    (flighttest.live) is offered every message as written, never waited for, and
    given the attachments and metadata records."""

    def __init__(self, path: Path, *, flush_interval_s: float = 1.0, view: FoxgloveView | None = None,
                 live=None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        # enable_data_crcs: DataEnd carries the data section's CRC (0 means "not computed").
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD,
                              enable_data_crcs=True)
        self._writer.start(profile="", library="flighttest")
        self._channels: dict[str, int] = {}
        for topic, schema in TOPICS.items():
            schema_id = self._writer.register_schema(
                schema["title"], "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        self._last_ns: dict[str, int] = {}
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self._writer.flush()  # schemas and channels reach the disk before any data
        self.closed = False
        self.counts: dict[str, int] = {topic: 0 for topic in TOPICS}
        self.utc_at_zero_ns: int | None = None   # UTC of vehicle time 0, from the first sample
        self.failure: str | None = None   # why the recording stopped early ("recording stopped at t = ...")
        self._last_t_s = 0.0
        self._view = view
        self._live = live

    def write(self, topic: str, t_s: float, payload: dict) -> bool:
        """Record `payload` on `topic` at vehicle time `t_s` (seconds since boot).

        A message older than the channel's last one is dropped (channels stay ordered);
        returns whether it was written."""
        if self.closed or self.failure:
            return False
        vehicle_ns = int(round(t_s * 1e9))
        try:
            if self.utc_at_zero_ns is None:
                self._start_clock(vehicle_ns)
            if not self._add(topic, vehicle_ns, payload):
                return False
            if self._view is not None:
                for derived, body in self._view.derive(topic, payload):
                    self._add(derived, vehicle_ns, body)
            if time.monotonic() - self._last_flush >= self._flush_interval_s:
                self.flush()
        except OSError as exc:
            self._fail(exc)
            return False
        self._last_t_s = max(self._last_t_s, t_s)
        return True

    def _fail(self, exc: OSError) -> None:
        if self.failure is None:
            self.failure = f"recording stopped at t = {self._last_t_s:.1f} s: {exc.strerror or exc} ({self.path})"

    def _start_clock(self, vehicle_ns: int) -> None:
        self.utc_at_zero_ns = time.time_ns() - vehicle_ns
        self._writer.add_metadata("clock", {"log_time": "utc", "utc_at_vehicle_zero_ns": str(self.utc_at_zero_ns)})
        if self._view is not None:
            # Just before the first sample, so the first transform of the vehicle is not older.
            static_ns = max(0, vehicle_ns - 1_000_000_000)
            for topic, body in self._view.statics():
                self._add(topic, static_ns, body)

    def _add(self, topic: str, vehicle_ns: int, payload: dict) -> bool:
        if vehicle_ns < self._last_ns.get(topic, 0):
            return False
        self._last_ns[topic] = vehicle_ns
        log_ns = self.utc_at_zero_ns + vehicle_ns
        body = dict(payload)
        body["t"] = vehicle_ns / 1e9
        if topic in FOXGLOVE_TIMESTAMPED:
            body["timestamp"] = {"sec": log_ns // 1_000_000_000, "nsec": log_ns % 1_000_000_000}
        data = _encode(body)
        self._writer.add_message(self._channels[topic], log_time=log_ns, publish_time=time.time_ns(), data=data)
        self.counts[topic] += 1
        if self._live is not None:
            self._live.offer(topic, TOPICS[topic], log_ns, data)
        return True

    def flush(self) -> None:
        self._writer.flush()
        self._last_flush = time.monotonic()

    def attach(self, name: str, data: bytes, media_type: str = "application/json") -> None:
        if self._live is not None:   # the viewer draws the mission and the map from these
            self._live.attach(name, data)
        if self.failure:
            return
        now = time.time_ns()
        try:
            self._writer.add_attachment(create_time=now, log_time=now, name=name, media_type=media_type, data=data)
            self.flush()
        except OSError as exc:
            self._fail(exc)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        if self._live is not None:
            self._live.metadata(name, {k: str(v) for k, v in data.items()})
        if self.failure:
            return
        try:
            self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})
            self.flush()
        except OSError as exc:
            self._fail(exc)

    def close(self, outcome: dict[str, str] | None = None) -> None:
        if self.closed:
            return
        if self._live is not None:   # what the viewer was offered and lost (flighttest.live)
            self.metadata("live", self._live.snapshot().record())
        if outcome is not None:
            self.metadata("outcome", outcome)
        if not self.failure:
            try:
                self._writer.finish()
            except OSError as exc:   # the summary section did not fit: the chunks before it stand
                self._fail(exc)
        try:
            self._file.close()
        except OSError as exc:
            self._fail(exc)
        self.closed = True

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class Recording:
    """A flight read back: payloads per topic (in log order), attachments, metadata."""

    messages: dict[str, tuple[dict, ...]]
    log_times_ns: dict[str, tuple[int, ...]]
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]

    @property
    def utc_at_zero_ns(self) -> int:
        """The UTC instant of vehicle time zero (the `clock` record; 0 in files older
        than it, whose log time was vehicle time)."""
        return int(self.metadata.get("clock", {}).get("utc_at_vehicle_zero_ns", 0))

    def vehicle_times_ns(self, topic: str) -> tuple[int, ...]:
        zero = self.utc_at_zero_ns
        return tuple(t - zero for t in self.log_times_ns.get(topic, ()))

    def topic(self, name: str) -> tuple[dict, ...]:
        return self.messages.get(name, ())


def read_recording(path: Path) -> Recording:
    """Read every message, attachment and metadata record of an MCAP flight in one linear
    pass. Works on a file without a summary section (a killed recorder) too: reading
    stops at the truncated tail, keeping everything up to the last complete chunk."""
    topics: dict[int, str] = {}
    messages: dict[str, list[dict]] = {}
    times: dict[str, list[int]] = {}
    attachments: dict[str, bytes] = {}
    metadata: dict[str, dict[str, str]] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = topics[record.channel_id]
                    messages.setdefault(topic, []).append(json.loads(record.data))
                    times.setdefault(topic, []).append(record.log_time)
                elif isinstance(record, Attachment):
                    attachments[record.name] = record.data
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
        except (EndOfFile, struct.error, ValueError):
            pass  # truncated: the recorder was killed (or the disk filled) part way through a record
    return Recording(
        messages={t: tuple(m) for t, m in messages.items()},
        log_times_ns={t: tuple(v) for t, v in times.items()},
        attachments=attachments, metadata=metadata)
