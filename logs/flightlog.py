"""Read a flighttest MCAP recording (docs/mcap-format.md) into arrays per channel.

The file is read record by record (MCAP's record layout parsed with struct), so a
recording whose writer
was killed (no summary, or a chunk cut in half) still yields every message before the
damage, plus a warning that says how far the reading got.
"""
from __future__ import annotations

import json
import math
import struct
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


def _parsed(raw: list[tuple[int, bytes]], blob: bytes) -> tuple[list, list[int], int]:
    """A channel's messages parsed, their log times, and how many did not parse. One
    parse of the whole channel (`blob`: the messages as one JSON array) by msgspec's C
    decoder; the standard library's where it refuses (NaN, which Python's encoder
    writes), then one message at a time."""
    for parse in (msgspec.json.decode, json.loads):
        try:
            payloads = parse(blob)
        except (msgspec.DecodeError, UnicodeDecodeError, ValueError, RecursionError):
            continue
        if len(payloads) == len(raw):   # a message like `1, 2` is two elements: not one object
            return payloads, [ns for ns, _ in raw], 0
    payloads, log_ns = [], []
    for ns, data in raw:
        try:
            payloads.append(json.loads(data))
            log_ns.append(ns)
        except (UnicodeDecodeError, ValueError, RecursionError):
            pass
    return payloads, log_ns, len(raw) - len(payloads)


def _uniform(payloads: list, schema: dict | None) -> dict[str, list] | None:
    """Every field's values, when all messages are objects with the same keys in the same
    order, a finite-or-not number `t` among them, and every value of the schema's type:
    a column per field gathered in C instead of a look-up per message and field. None otherwise,
    and the general path sorts the channel out message by message."""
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


def _decode_payloads(topic: str, raw: list[tuple[int, bytes]], warnings: list[str],
                     zero_ns: int) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """A channel's messages as columns: `t` (vehicle time; a message without a usable
    one gets its log time less `zero_ns`, the clock record's UTC of vehicle time zero)
    and one array per scalar field. Messages that are not JSON objects, or lack the
    topic's fields, are skipped with a warning. None when no message is left."""
    schema = TOPICS.get(topic)
    blob = b"[" + b",".join([data for _, data in raw]) + b"]"
    payloads, log_ns, bad = _parsed(raw, blob)
    uniform = None if bad else _uniform(payloads, schema)
    if uniform is not None:
        t = np.array(uniform.pop("t"), dtype=float)
        late = ~np.isfinite(t)
        t[late] = (np.array(log_ns, dtype=np.int64)[late] - zero_ns) / 1e9
        cols = {}
        for key, col in uniform.items():
            kinds = set(map(type, col))
            if kinds <= set(_SCALARS) and kinds - {type(None)}:
                cols[key] = _column(col)
        return t, cols
    if any(type(p) is not dict for p in payloads):
        keep = [i for i, p in enumerate(payloads) if type(p) is dict]
        bad += len(payloads) - len(keep)
        payloads, log_ns = [payloads[i] for i in keep], [log_ns[i] for i in keep]
    if bad:
        warnings.append(f"{topic}: {bad} message(s) are not JSON objects and were skipped")
    given = [p.get("t") for p in payloads]
    t = [v if type(v) in (int, float) and math.isfinite(v) else (ns - zero_ns) / 1e9 for v, ns in zip(given, log_ns)]
    for p, v in zip(payloads, t):
        p["t"] = v
    ok, values = _conforming(payloads, schema)
    if not ok.all():
        warnings.append(f"{topic}: {int((~ok).sum())} message(s) lack this topic's fields (docs/mcap-format.md) "
                        "and were skipped")
    if not ok.any():
        return None
    rows = np.flatnonzero(ok) if not ok.all() else None
    del values["t"]
    cols = {}
    for key, col in values.items():
        if rows is not None:
            col = [col[i] for i in rows]
        kinds = set(map(type, col))
        # Nested objects (timestamp{sec,nsec}, covariance lists) are not needed: `t`
        # carries the vehicle time. A field some messages lack reads as null there.
        if kinds <= set(_SCALARS) | {type(_MISSING)} and kinds - {type(_MISSING), type(None)}:
            cols[key] = _column([None if v is _MISSING else v for v in col] if type(_MISSING) in kinds else col)
    t = np.array(t if rows is None else [t[i] for i in rows], dtype=float)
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
    raw: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = False
    damage: str = ""   # why reading stopped before the footer

    @property
    def n_messages(self) -> int:
        return sum(map(len, self.raw.values()))


_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x09, 0x0C, 0x0F
MAX_RECORD_BYTES = 1 << 30


class _Damage(Exception):
    """Where and why a recording stops being readable."""


def _scan(data: bytes) -> _Scan:
    """Every record of the data section up to the footer, or up to the damage in a
    truncated file (MCAP spec: magic, then records of opcode u8, length u64 and
    little-endian fields). Parsed here with struct rather than through mcap's record
    objects: a one-hour flight reads several times faster."""
    scan = _Scan()
    try:
        _records(data, len(MCAP_MAGIC), len(data), scan, top=True)
    except _Damage as exc:
        scan.damage = str(exc)
    except (struct.error, UnicodeDecodeError, zstandard.ZstdError, ValueError, EOFError) as exc:
        scan.damage = type(exc).__name__   # a flipped byte can fail a field in any way
    return scan


_RECORD_HEAD = struct.Struct("<BQ")        # opcode, length
_MESSAGE_HEAD = struct.Struct("<H4xQ")     # channel, (sequence), log time


def _records(data: bytes, pos: int, end: int, scan: _Scan, *, top: bool) -> None:
    unpack = struct.unpack_from
    record_head, message_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    raw = scan.raw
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
                raw[channel].append((log_time, data[body + 22:pos]))
            except KeyError:
                raw[channel] = [(log_time, data[body + 22:pos])]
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
    f = open_log(path)
    warnings: list[str] = []
    with f:
        data = f.read()
    if data[:len(MCAP_MAGIC)] != MCAP_MAGIC:
        from .readers import HEAD_BYTES, read_log   # an autopilot's own log, told by its content
        return read_log(path, data[:HEAD_BYTES])
    scan = _scan(data)

    by_topic: dict[str, Channel] = {}
    zero_ns = _utc_at_zero_ns(scan.metadata.get("clock", {}), warnings)
    for cid, (topic, schema, encoding) in scan.channels.items():
        if topic in VIEWER_TOPICS:   # derived from the others, for Foxglove alone
            continue
        if encoding != "json":
            warnings.append(f"{topic}: message encoding {encoding!r} is not json; skipped")
            continue
        decoded = _decode_payloads(topic, scan.raw.get(cid, []), warnings, zero_ns)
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
    decoded = _decode_payloads(topic, raw, [], zero_ns)
    return Channel(topic, TOPICS.get(topic, {}).get("title", ""), *decoded) if decoded is not None else None
