"""Read a flighttest MCAP recording (docs/mcap-format.md) into arrays per channel.

The file is read record by record with mcap's StreamReader, so a recording whose writer
was killed (no summary, or a chunk cut in half) still yields every message before the
damage, plus a warning that says how far the reading got.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from mcap.exceptions import InvalidMagic
from mcap.records import Attachment, Channel as McapChannel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from flighttest.schemas import TOPICS, VIEWER_TOPICS
from planner.camera import Camera, camera_from_record
from planner.mapfile import loads_map
from planner.proxy import ProxyError, ProxyMap

from .errors import LogError
from .targets import Target, loads_targets

# The topics the contract defines; a file with none of them is not a flight recording.
MCAP_MAGIC = b"\x89MCAP0\r\n"
KNOWN_TOPICS = tuple(TOPICS)


@dataclass(frozen=True, eq=False)
class Channel:
    """One topic's messages as columns: `t` vehicle time (s), one array per scalar JSON
    field (float with NaN for null, bool, or object for strings)."""

    topic: str
    schema: str
    t: np.ndarray
    columns: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def has_values(self, name: str) -> bool:
        """True when the column exists and holds at least one non-null value."""
        col = self.columns.get(name)
        if col is None or not len(col):
            return False
        if col.dtype.kind == "f":
            return bool(np.isfinite(col).any())
        return True


@dataclass(frozen=True, eq=False)
class FlightLog:
    """Everything read from one recording. `complete` is False when the file ended
    before its footer (a killed recorder); `warnings` says what is missing or odd."""

    path: Path
    channels: Mapping[str, Channel]
    metadata: Mapping[str, dict[str, str]]
    attachments: Mapping[str, bytes]
    warnings: list[str] = field(default_factory=list)
    complete: bool = True
    proxy: ProxyMap | None = None
    targets: tuple[Target, ...] = ()
    camera: Camera | None = None

    def channel(self, topic: str) -> Channel | None:
        """The channel, or None when it was not recorded or holds no message."""
        ch = self.channels.get(topic)
        return ch if ch is not None and len(ch) else None

    @property
    def flight(self) -> dict[str, str]:
        """The `flight` metadata record (backend, algorithm, camera, ...), {} if absent."""
        return dict(self.metadata.get("flight", {}))

    @property
    def end_s(self) -> float | None:
        """Vehicle time of the last message on any channel (where a cut file stops)."""
        ends = [float(ch.t[-1]) for ch in self.channels.values() if len(ch)]
        return max(ends) if ends else None

    @property
    def outcome(self) -> dict[str, str]:
        return dict(self.metadata.get("outcome", {}))

    @property
    def label(self) -> str:
        """A short name for tables: the algorithm, else the mission name, else the file."""
        flight = self.flight
        return flight.get("algorithm") or flight.get("mission_name") or self.path.stem

    def events(self, name: str) -> np.ndarray:
        """Vehicle times (s) of every /flight/event `name`."""
        ch = self.channel("/flight/event")
        if ch is None or "event" not in ch:
            return np.zeros(0)
        return ch.t[ch["event"] == name]


def _column(values: list[Any]) -> np.ndarray:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return np.array([bool(v) for v in values], dtype=bool)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    return np.array(values, dtype=object)


def _columns(payloads: list[dict]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    keys: dict[str, None] = {}
    for p in payloads:
        for k, v in p.items():
            # Nested objects (timestamp{sec,nsec}, covariance lists) are not needed:
            # `t` carries the vehicle time.
            if v is None or isinstance(v, (bool, int, float, str)):
                keys.setdefault(k)
    cols = {k: _column([p.get(k) for p in payloads]) for k in keys}
    return cols.pop("t"), cols


def _decode_payloads(topic: str, raw: list[tuple[int, bytes]], warnings: list[str], zero_ns: int) -> list[dict]:
    """Each message as a dict; one without a usable `t` gets its log time less `zero_ns`
    (the clock record's UTC of vehicle time zero) as its vehicle time."""
    schema = TOPICS.get(topic)
    payloads = []
    bad = foreign = 0
    for log_time, data in raw:
        try:
            p = json.loads(data)
        except (UnicodeDecodeError, ValueError, RecursionError):
            bad += 1
            continue
        if not isinstance(p, dict):
            bad += 1
            continue
        t = p.get("t")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            p["t"] = (log_time - zero_ns) / 1e9
        if schema is not None and not _conforms(p, schema):
            foreign += 1
            continue
        payloads.append(p)
    if bad:
        warnings.append(f"{topic}: {bad} message(s) are not JSON objects and were skipped")
    if foreign:
        warnings.append(f"{topic}: {foreign} message(s) lack this topic's fields (docs/mcap-format.md) "
                        "and were skipped")
    return payloads


_JSON_TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,),
               "object": (dict,), "array": (list,), "null": (type(None),)}


def _conforms(payload: dict, schema: dict) -> bool:
    """Whether a message holds its topic's required fields with their JSON types (a
    file with our topic names but other fields is someone else's, or damaged)."""
    props = schema["properties"]
    for key in schema.get("required", ()):
        if key not in payload:
            return False
    for key, value in payload.items():
        spec = props.get(key)
        if spec is None:
            continue
        if "enum" in spec:
            if value not in spec["enum"]:
                return False
            continue
        kinds = spec.get("type", ())
        kinds = (kinds,) if isinstance(kinds, str) else kinds
        allowed = tuple(t for k in kinds for t in _JSON_TYPES.get(k, ()))
        if not isinstance(value, allowed) or (isinstance(value, bool) and "boolean" not in kinds):
            return False
    return True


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


def _plan_camera(raw: bytes | None, warnings: list[str]) -> Camera | None:
    """The camera a planner recorded in the uploaded mission (mission.plan's
    "flighttest" block, planner/missionfile.py), None when it recorded none."""
    if raw is None:
        return None
    try:
        record = json.loads(raw).get("flighttest", {}).get("camera")
        return None if record is None else camera_from_record(record)
    except (UnicodeDecodeError, ValueError, AttributeError, RecursionError) as exc:
        warnings.append(f"attachment mission.plan: flighttest.camera is unusable ({exc}); no camera from it")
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
    n_messages: int = 0
    damage: str = ""   # why reading stopped before the footer


def _scan(f, warnings: list[str]) -> _Scan:
    """Every record up to the footer, or up to the damage in a truncated file."""
    scan = _Scan()
    try:
        for record in StreamReader(f, record_size_limit=1 << 30).records:
            if isinstance(record, Message):
                scan.raw.setdefault(record.channel_id, []).append((record.log_time, record.data))
                scan.n_messages += 1
            elif isinstance(record, McapChannel):
                scan.channels[record.id] = (record.topic, scan.schemas.get(record.schema_id, ""),
                                            record.message_encoding)
            elif isinstance(record, Schema):
                scan.schemas[record.id] = record.name
            elif isinstance(record, Metadata):
                scan.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                scan.attachments[record.name] = bytes(record.data)
            elif isinstance(record, Footer):
                scan.complete = True
    except InvalidMagic:
        scan.complete = True  # the leading magic was fine: only the trailing one is damaged
    except Exception as exc:  # a damaged record can fail the parser in any way (a flipped byte: OverflowError)
        scan.damage = type(exc).__name__
    return scan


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
    """Read one MCAP recording. Raises LogError only when nothing can be read (missing
    file, not an MCAP file); everything else becomes a warning on the FlightLog."""
    path = Path(path)
    try:
        f = path.open("rb")
    except OSError as exc:
        raise LogError(f"{path}: cannot open ({exc.strerror})") from None
    warnings: list[str] = []
    with f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
        f.seek(0)
        scan = _scan(f, warnings)

    by_topic: dict[str, Channel] = {}
    zero_ns = _utc_at_zero_ns(scan.metadata.get("clock", {}), warnings)
    for cid, (topic, schema, encoding) in scan.channels.items():
        if topic in VIEWER_TOPICS:   # derived from the others, for Foxglove alone
            continue
        if encoding != "json":
            warnings.append(f"{topic}: message encoding {encoding!r} is not json; skipped")
            continue
        payloads = _decode_payloads(topic, scan.raw.get(cid, []), warnings, zero_ns)
        if not payloads:
            by_topic[topic] = Channel(topic, schema, np.zeros(0), {})
            continue
        t, cols = _columns(payloads)
        order = np.argsort(t, kind="stable")
        by_topic[topic] = Channel(topic, schema, t[order], {k: v[order] for k, v in cols.items()})

    if scan.damage:
        end = max((float(ch.t[-1]) for ch in by_topic.values() if len(ch)), default=0.0)
        warnings.insert(0, f"recording is truncated or damaged ({scan.damage}); read {scan.n_messages} "
                           f"messages up to vehicle time {end:.1f} s — metrics cover only that part "
                           f"(`flighttest repair {path.name}` writes it out complete and indexed)")
    if not any(len(by_topic.get(topic, ())) for topic in KNOWN_TOPICS) and "flight" not in scan.metadata:
        found = sorted(by_topic) or "no channels"
        raise LogError(f"{path}: not a flighttest recording: no message on any flighttest topic and no "
                       f"'flight' metadata (found {found}; docs/mcap-format.md)")
    else:
        for needed in ("/vehicle/global_position", "/vehicle/battery", "/vehicle/state"):
            if needed not in by_topic or not len(by_topic[needed]):
                warnings.append(f"channel {needed} is missing or empty")
    attachments = scan.attachments
    camera = _camera(scan.metadata.get("flight", {}), warnings) or _plan_camera(attachments.get("mission.plan"),
                                                                                warnings)
    proxy = (_proxy(attachments["map.json"], f"{path.name}:map.json", warnings)
             if "map.json" in attachments else None)
    targets: tuple[Target, ...] = ()
    if "targets.json" in attachments:
        try:
            targets = loads_targets(attachments["targets.json"], f"{path.name}:targets.json")
        except LogError as exc:
            warnings.append(str(exc))
    return FlightLog(path, by_topic, scan.metadata, attachments, warnings, scan.complete, proxy,
                     targets, camera)
