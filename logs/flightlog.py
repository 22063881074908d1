"""Read a flighttest MCAP recording (docs/mcap-format.md) into arrays per channel.

The file is read record by record (MCAP's record layout parsed with struct), so a
recording whose writer was killed (no summary, or a chunk cut in half) still yields
every message before the damage, plus a warning that says how far the reading got.

Memory follows the columns kept, not the file: the file is streamed one top-level
record (a chunk) at a time, and each channel's messages are decoded into its columns as
they come, BATCH at a time. (Reading the whole file and then decoding each channel at
once took 1.2 GiB for a 56 MiB recording of a 12-hour flight; this takes 216 MiB.)
"""
from __future__ import annotations

import json
import math
import os
import struct
from array import array
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import zstandard

from flighttest.schemas import TOPICS, VIEWER_TOPICS
from planner.geometry.proxy import ProxyError, ProxyMap
from planner.maps.mapfile import loads_map
from planner.vehicle.camera import Camera

from .errors import LogError
from .flight_record import KNOWN_TOPICS, MCAP_MAGIC, PARAMS_ATTACHMENT, Channel, FlightLog, plan_camera  # noqa: F401 (re-exported)
from .infile import open_log
from .readers import HEAD_BYTES
from .targets import Target, loads_targets

_MISSING = object()   # a field a message lacks
_SCALARS = (bool, int, float, str, type(None))
_JSON_TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,),
               "object": (dict,), "array": (list,), "null": (type(None),)}


def _column(values: list[Any]) -> np.ndarray:
    """A column of one field: bool, float (NaN for null) or object (strings)."""
    kinds = set(map(type, values))
    if kinds <= {bool, type(None)} and bool in kinds:
        return np.array([bool(v) for v in values], dtype=bool)
    if kinds <= {int, float, type(None)}:
        if type(None) not in kinds:
            return np.array(values, dtype=float)
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    return np.array(values, dtype=object)


def _allowed(spec: dict) -> tuple[frozenset[type], tuple | None]:
    """The Python types a schema property admits (a bool is no number), and its enum."""
    if "enum" in spec:
        return frozenset(), tuple(spec["enum"])
    kinds = spec.get("type", ())
    kinds = (kinds,) if isinstance(kinds, str) else kinds
    types = {t for k in kinds for t in _JSON_TYPES.get(k, ())}
    if "boolean" not in kinds:
        types.discard(bool)
    return frozenset(types), None


def _conforming(payloads: list[dict], schema: dict | None) -> tuple[np.ndarray, dict[str, list]]:
    """Which messages hold their topic's required fields with their JSON types (a file
    with our topic names but other fields is someone else's, or damaged), checked a
    field at a time over the whole channel; and every field's values."""
    keys: dict[str, None] = {}
    for p in payloads:
        keys.update(dict.fromkeys(p))
    values = {k: [p.get(k, _MISSING) for p in payloads] for k in keys}
    ok = np.ones(len(payloads), dtype=bool)
    if schema is None:
        return ok, values
    for key in schema.get("required", ()):
        if key not in values:
            return np.zeros(len(payloads), dtype=bool), values
        if _MISSING in values[key]:
            ok &= np.array([v is not _MISSING for v in values[key]])
    for key, spec in schema["properties"].items():
        col = values.get(key)
        if col is None:
            continue
        types, enum = _allowed(spec)
        if enum is not None:
            ok &= np.array([v is _MISSING or v in enum for v in col])
        elif not set(map(type, col)) <= types | {type(_MISSING)}:
            ok &= np.array([v is _MISSING or type(v) in types for v in col])
    return ok, values


class _Payloads:
    """Messages of one channel waiting to be decoded: their JSON bodies one after
    another, each followed by a comma (so that a run of them is a JSON array's inside),
    where each ends, and their log times."""

    def __init__(self):
        self.body = bytearray()
        self.ends = array("Q")
        self.log_ns = array("Q")

    def add(self, log_ns: int, data) -> None:
        self.body += data
        self.body += b","
        self.ends.append(len(self.body))
        self.log_ns.append(log_ns)

    def __len__(self) -> int:
        return len(self.ends)

    def blob(self) -> bytes:
        """The messages as one JSON array."""
        return b"[" + self.body[:-1] + b"]"

    def message(self, i: int) -> bytes:
        return bytes(self.body[self.ends[i - 1] if i else 0:self.ends[i] - 1])


def _parsed(raw: _Payloads) -> tuple[list, list[int], int]:
    """The messages parsed, their log times, and how many did not parse. One parse of
    them all (as one JSON array) by msgspec's C decoder; the standard library's where it
    refuses (NaN, which Python's encoder writes), then one message at a time."""
    if not len(raw):
        return [], [], 0
    blob = raw.blob()
    for parse in (msgspec.json.decode, json.loads):
        try:
            payloads = parse(blob)
        except (msgspec.DecodeError, UnicodeDecodeError, ValueError, RecursionError):
            continue
        if len(payloads) == len(raw):   # a message like `1, 2` is two elements: not one object
            return payloads, raw.log_ns.tolist(), 0
    payloads, log_ns = [], []
    for i in range(len(raw)):
        try:
            payloads.append(json.loads(raw.message(i)))
            log_ns.append(raw.log_ns[i])
        except (UnicodeDecodeError, ValueError, RecursionError):
            pass
    return payloads, log_ns, len(raw) - len(payloads)


def _uniform(payloads: list, schema: dict | None) -> dict[str, list] | None:
    """Every field's values, when all messages are objects with the same keys in the same
    order, a finite-or-not number `t` among them, and every value of the schema's type:
    a column per field gathered in C instead of a look-up per message and field. None otherwise,
    and the general path sorts the messages out one by one."""
    if not payloads or set(map(type, payloads)) != {dict}:
        return None
    key_orders = set(map(tuple, payloads))
    if len(key_orders) != 1:
        return None
    columns = {key: list(map(itemgetter(key), payloads)) for key in key_orders.pop()}
    if "t" not in columns or not set(map(type, columns["t"])) <= {int, float}:
        return None
    if schema is not None:
        if not set(schema.get("required", ())) <= columns.keys():
            return None
        for key, spec in schema["properties"].items():
            col = columns.get(key)
            if col is None:
                continue
            types, enum = _allowed(spec)
            if not (set(col) <= set(enum) if enum is not None else set(map(type, col)) <= types):
                return None
    return columns


BATCH = 16384   # messages of a channel decoded at once: their Python objects are a read's peak
_DROPPED = object()   # a field holding objects or lists somewhere: not a column


class _Columns:
    """One channel's messages, decoded BATCH at a time as the file is read: the `t` of
    the messages kept (NaN where a message has no usable one: its log time is used once
    the clock record is known, at the end), and per field its values, a float array
    where a batch holds only floats (a float64 holds a Python float exactly)."""

    def __init__(self):
        self.pending = _Payloads()
        self.decoded = 0          # messages read and decoded so far
        self.t: list[np.ndarray] = []
        self.late_ns: list[int] = []   # log times of the NaN `t`s, in order
        self.rows: list[int] = []
        self.fields: dict[str, list] = {}   # field -> per batch: float array, list of values or _DROPPED
        self.not_objects = 0      # messages that are not JSON objects
        self.nonconforming = 0    # objects that lack the topic's fields

    def decode(self, schema: dict | None) -> None:
        """The pending messages decoded into columns."""
        payloads, log_ns, bad = _parsed(self.pending)
        self.decoded += len(self.pending)
        self.pending = _Payloads()
        uniform = None if bad else _uniform(payloads, schema)
        if uniform is not None:
            t = np.array(uniform.pop("t"), dtype=float)
            late = ~np.isfinite(t)
            values = uniform
        else:   # messages that are not objects, or not all alike: one at a time
            if any(type(p) is not dict for p in payloads):
                keep = [i for i, p in enumerate(payloads) if type(p) is dict]
                bad += len(payloads) - len(keep)
                payloads, log_ns = [payloads[i] for i in keep], [log_ns[i] for i in keep]
            for p in payloads:
                v = p.get("t")
                p["t"] = v if type(v) in (int, float) and math.isfinite(v) else math.nan
            ok, values = _conforming(payloads, schema)
            self.nonconforming += int((~ok).sum())
            rows = np.flatnonzero(ok)
            t = np.array([payloads[i]["t"] for i in rows], dtype=float)
            late = ~np.isfinite(t)
            log_ns = [log_ns[i] for i in rows]
            values.pop("t", None)   # no message left: no field at all
            if not ok.all():
                values = {key: [col[i] for i in rows] for key, col in values.items()}
        self.not_objects += bad
        del payloads
        if late.any():
            self.late_ns += [ns for ns, is_late in zip(log_ns, late.tolist()) if is_late]
        self.t.append(t)
        self.rows.append(len(t))
        for key, col in values.items():
            kinds = set(map(type, col))
            part = (_DROPPED if not kinds <= set(_SCALARS) | {type(_MISSING)} else
                    np.array(col, dtype=float) if kinds == {float} else col)
            # a field the earlier batches lacked: missing there
            self.fields.setdefault(key, [[_MISSING] * n for n in self.rows[:-1]]).append(part)
        for key, parts in self.fields.items():
            if len(parts) < len(self.rows):
                parts.append([_MISSING] * len(t))

    def result(self, topic: str, warnings: list[str], zero_ns: int) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        """`t` (a message without a usable one: its log time less `zero_ns`, the clock
        record's UTC of vehicle time zero) and one array per scalar field; warnings for
        the messages skipped; None when no message is left."""
        if self.not_objects:
            warnings.append(f"{topic}: {self.not_objects} message(s) are not JSON objects and were skipped")
        if self.nonconforming:
            warnings.append(f"{topic}: {self.nonconforming} message(s) lack this topic's fields "
                            "(docs/mcap-format.md) and were skipped")
        if not sum(self.rows):
            return None
        t = np.concatenate(self.t)
        t[~np.isfinite(t)] = [(ns - zero_ns) / 1e9 for ns in self.late_ns]
        cols = {}
        for key, parts in self.fields.items():
            if any(part is _DROPPED for part in parts):
                continue
            if all(isinstance(part, np.ndarray) for part in parts):   # floats throughout
                cols[key] = np.concatenate(parts)
                continue
            col = [v for part in parts for v in (part.tolist() if isinstance(part, np.ndarray) else part)]
            kinds = set(map(type, col))
            # Nested objects (timestamp{sec,nsec}, covariance lists) are not needed: `t`
            # carries the vehicle time. A field some messages lack reads as null there.
            if kinds - {type(_MISSING), type(None)}:
                cols[key] = _column([None if v is _MISSING else v for v in col] if type(_MISSING) in kinds else col)
        return t, cols


def _camera(flight: dict[str, str], warnings: list[str]) -> Camera | None:
    text = flight.get("camera")
    if not text:
        return None
    try:
        d = json.loads(text)
        return Camera(str(d.get("name", "camera")), float(d["fov_deg"]), int(d["width_px"]),
                      int(d["height_px"]))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        warnings.append(f"metadata flight.camera is unusable ({exc!r}); no camera from the file")
        return None


def _proxy(text: bytes, source: str, warnings: list[str]) -> ProxyMap | None:
    try:
        return loads_map(text.decode("utf-8", errors="replace"), source=source)
    except ProxyError as exc:
        warnings.append(f"{exc}; no map (polyhedra) for this flight")
        return None


@dataclass
class _Scan:
    """What one linear pass over the records found."""

    schemas: dict[int, str] = field(default_factory=dict)
    channels: dict[int, tuple[str, str, str]] = field(default_factory=dict)  # topic, schema, encoding
    columns: dict[int, _Columns] = field(default_factory=dict)
    skip: set[int] = field(default_factory=set)   # channels read_flight does not use: counted, not kept
    skipped: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = False
    damage: str = ""   # why reading stopped before the footer

    @property
    def n_messages(self) -> int:
        return sum(c.decoded + len(c.pending) for c in self.columns.values()) + self.skipped

    def decode(self, at_least: int = 1) -> None:
        """Decode the channels with `at_least` messages waiting (those whose channel
        record has been read)."""
        for cid, channel in self.columns.items():
            if len(channel.pending) >= at_least and cid in self.channels:
                channel.decode(TOPICS.get(self.channels[cid][0]))


_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x09, 0x0C, 0x0F
MAX_RECORD_BYTES = 1 << 30


class _Damage(Exception):
    """Where and why a recording stops being readable."""


def _scan(f, size: int) -> _Scan:
    """Every record of the data section of the MCAP file `f` (of `size` bytes, read from
    just after its magic) up to the footer, or up to the damage in a truncated file
    (MCAP spec: magic, then records of opcode u8, length u64 and little-endian fields).
    Parsed here with struct rather than through mcap's record objects: a one-hour flight
    reads several times faster. One top-level record is in memory at a time."""
    scan = _Scan()
    pos = len(MCAP_MAGIC)
    while pos < size and not scan.complete:
        try:
            head = f.read(9)
            if len(head) < 9:
                raise _Damage("a record cut short")
            _, length = _RECORD_HEAD.unpack(head)
            if length > MAX_RECORD_BYTES:
                raise _Damage("a record longer than 1 GiB")
            if pos + 9 + length > size:   # never read (nor allocate) past the file's end
                raise _Damage("a record cut short")
            record = head + f.read(length)
            _records(record, 0, len(record), scan, top=True)
        except _Damage as exc:
            scan.damage = str(exc)
            break
        except (struct.error, UnicodeDecodeError, zstandard.ZstdError, ValueError, EOFError) as exc:
            scan.damage = type(exc).__name__   # a flipped byte can fail a field in any way
            break
        pos += len(record)
        scan.decode(at_least=BATCH)
    scan.decode()
    return scan


_RECORD_HEAD = struct.Struct("<BQ")        # opcode, length
_MESSAGE_HEAD = struct.Struct("<H4xQ")     # channel, (sequence), log time


def _records(data: bytes, pos: int, end: int, scan: _Scan, *, top: bool) -> None:
    unpack = struct.unpack_from
    record_head, message_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    columns = scan.columns
    view = memoryview(data)   # a message's body is copied once, into its channel's _Payloads
    while pos < end:
        if pos + 9 > end:
            raise _Damage("a record cut short")
        opcode, length = record_head(data, pos)
        body, pos = pos + 9, pos + 9 + length
        if length > MAX_RECORD_BYTES or pos > end:
            raise _Damage("a record cut short" if length <= MAX_RECORD_BYTES else "a record longer than 1 GiB")
        if opcode == _OP_MESSAGE:   # the hot path: most records of a flight
            channel, log_time = message_head(data, body)
            try:
                columns[channel].pending.add(log_time, view[body + 22:pos])
            except KeyError:
                if channel in scan.skip:
                    scan.skipped += 1
                else:
                    columns[channel] = _Columns()
                    columns[channel].pending.add(log_time, view[body + 22:pos])
        elif opcode == _OP_CHUNK:
            size, _, compression_n = unpack("<QIi", data, body + 16)
            compression = data[body + 32:body + 32 + compression_n].decode()
            at = body + 32 + compression_n
            (n,) = unpack("<Q", data, at)
            content = _decompressed(compression, data[at + 8:at + 8 + n], size)
            _records(content, 0, len(content), scan, top=False)
        elif opcode == _OP_CHANNEL:
            channel, schema = unpack("<HH", data, body)
            topic, at = _string(data, body + 4)
            encoding, _ = _string(data, at)
            scan.channels[channel] = (topic, scan.schemas.get(schema, ""), encoding)
            if (topic in VIEWER_TOPICS or encoding != "json") and channel not in columns:   # read_flight skips them
                scan.skip.add(channel)
        elif opcode == _OP_SCHEMA:
            (schema,) = unpack("<H", data, body)
            scan.schemas[schema], _ = _string(data, body + 2)
        elif not top:
            continue
        elif opcode == _OP_METADATA:
            name, at = _string(data, body)
            scan.metadata[name] = _string_map(data, at)
        elif opcode == _OP_ATTACHMENT:
            name, at = _string(data, body + 16)
            _, at = _string(data, at)   # media type
            (n,) = unpack("<Q", data, at)
            scan.attachments[name] = bytes(data[at + 8:at + 8 + n])
        elif opcode in (_OP_DATA_END, _OP_FOOTER):
            # The summary after DataEnd repeats what the data section held.
            scan.complete = True
            return


def _decompressed(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "":
        return data
    if compression == "lz4":
        import lz4.frame   # mcap's own dependency; the recorder writes zstd
        return lz4.frame.decompress(data)
    raise _Damage(f"a chunk compressed with {compression!r}")


def _string(data: bytes, at: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", data, at)
    return data[at + 4:at + 4 + n].decode("utf-8"), at + 4 + n


def _string_map(data: bytes, at: int) -> dict[str, str]:
    (n,) = struct.unpack_from("<I", data, at)
    out, at, end = {}, at + 4, at + 4 + n
    while at < end:
        key, at = _string(data, at)
        out[key], at = _string(data, at)
    return out


def _utc_at_zero_ns(clock: dict[str, str], warnings: list[str]) -> int:
    """The clock record's UTC of vehicle time zero; 0 (log time was vehicle time) in
    recordings older than it."""
    text = clock.get("utc_at_vehicle_zero_ns", "0")
    try:
        return int(text)
    except ValueError:
        warnings.append(f"clock record: utc_at_vehicle_zero_ns {text!r} is not an integer; taken as 0")
        return 0


def read_flight(path: str | Path) -> FlightLog:
    """Read one MCAP recording, or an autopilot's own log (PX4 ULog, ArduPilot DataFlash,
    MAVLink tlog: logs.readers, told by content). Raises LogError only when nothing can be
    read (missing file, no known format); everything else becomes a warning on the FlightLog."""
    path = Path(path)
    warnings: list[str] = []
    with open_log(path) as f:
        head = f.read(HEAD_BYTES)
        if head[:len(MCAP_MAGIC)] == MCAP_MAGIC:
            f.seek(len(MCAP_MAGIC))
            scan = _scan(f, os.fstat(f.fileno()).st_size)
    if head[:len(MCAP_MAGIC)] != MCAP_MAGIC:
        from .readers import read_log   # an autopilot's own log, told by its content
        return read_log(path, head)

    by_topic: dict[str, Channel] = {}
    zero_ns = _utc_at_zero_ns(scan.metadata.get("clock", {}), warnings)
    for cid, (topic, schema, encoding) in scan.channels.items():
        if topic in VIEWER_TOPICS:   # derived from the others, for Foxglove alone
            continue
        if encoding != "json":
            warnings.append(f"{topic}: message encoding {encoding!r} is not json; skipped")
            continue
        decoded = scan.columns[cid].result(topic, warnings, zero_ns) if cid in scan.columns else None
        if decoded is None:
            by_topic[topic] = Channel(topic, schema, np.zeros(0), {})
            continue
        t, cols = decoded
        order = np.argsort(t, kind="stable")
        by_topic[topic] = Channel(topic, schema, t[order], {k: v[order] for k, v in cols.items()})

    if scan.damage:
        end = max((float(ch.t[-1]) for ch in by_topic.values() if len(ch)), default=0.0)
        warnings.insert(0, f"recording is truncated or damaged ({scan.damage}); read {scan.n_messages} "
                           f"messages up to vehicle time {end:.1f} s — metrics cover only that part "
                           f"(`flighttest repair {path.name}` writes it out complete and indexed)")
    if not any(len(by_topic.get(topic, ())) for topic in KNOWN_TOPICS) and "flight" not in scan.metadata:
        outcome = scan.metadata.get("outcome")
        if outcome:   # our recorder, stopped before the autopilot answered
            raise LogError(f"{path}: no flight recorded: {outcome.get('status', '?')}: {outcome.get('reason', '')}"
                           .rstrip(": "))
        found = sorted(by_topic) or "no channels"
        raise LogError(f"{path}: not a flighttest recording: no message on any flighttest topic and no "
                       f"'flight' metadata (found {found}; docs/mcap-format.md)")
    else:
        for needed in ("/vehicle/global_position", "/vehicle/battery", "/vehicle/state"):
            if needed not in by_topic or not len(by_topic[needed]):
                warnings.append(f"channel {needed} is missing or empty")
    return flight_log(path, by_topic, scan.metadata, scan.attachments, warnings, scan.complete)


def flight_log(path: Path, channels: dict[str, Channel], metadata: dict[str, dict[str, str]],
               attachments: dict[str, bytes], warnings: list[str] | None = None,
               complete: bool = True) -> FlightLog:
    """A FlightLog of these channels and records, its camera, map and targets read from
    the records (also what a live viewer has of a flight under way: logs.live_review)."""
    warnings = [] if warnings is None else warnings
    camera = _camera(metadata.get("flight", {}), warnings) or plan_camera(attachments.get("mission.plan"), warnings)
    proxy = (_proxy(attachments["map.json"], f"{path.name}:map.json", warnings)
             if "map.json" in attachments else None)
    targets: tuple[Target, ...] = ()
    if "targets.json" in attachments:
        try:
            targets = loads_targets(attachments["targets.json"], f"{path.name}:targets.json")
        except LogError as exc:
            warnings.append(str(exc))
    return FlightLog(path, channels, metadata, attachments, warnings, complete, proxy, targets, camera)


def channel_of(topic: str, raw: list[tuple[int, bytes]], zero_ns: int = 0) -> Channel | None:
    """Messages as (log time ns, JSON data) decoded into a Channel as a recording's are;
    None when none of them is usable."""
    columns = _Columns()
    for log_ns, data in raw:
        columns.pending.add(log_ns, data)
    columns.decode(TOPICS.get(topic))
    decoded = columns.result(topic, [], zero_ns)
    return Channel(topic, TOPICS.get(topic, {}).get("title", ""), *decoded) if decoded is not None else None
