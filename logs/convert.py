"""`flighttest convert LOG --out F.mcap`: an autopilot's log (or one of our recordings)
written as our MCAP recording (docs/mcap-format.md), so Foxglove and every command read it.

Written here with mcap's Writer, not flighttest's Recorder: the Recorder fixes a
flight's UTC from the wall clock at its first sample, while a conversion keeps the
source's own (log_time = the source's UTC of vehicle time zero + t), and `logs` does not
import flighttest's recorder (only the schemas, as logs.flightlog does). The chunking,
compression and schemas are the Recorder's.

What the reader took from the source is kept: every channel whose fields our schema
holds, the mission (mission.plan), the parameters (autopilot.params, the shared
contract) and the metadata records (flight, clock, params), plus a `source` record
naming the file and its format. A vehicle state without a land detector has no in_air
to record: its arming survives as the armed / disarmed events.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import msgspec
import numpy as np
from mcap.writer import CompressionType, Writer

from flighttest.schemas import FOXGLOVE_TIMESTAMPED, TOPICS, VIEWER_TOPICS

from planner.outfile import written

from .errors import LogError
from .flightlog import FlightLog, read_flight
from .infile import open_log

CHUNK_BYTES = 64 * 1024
_encode = msgspec.json.Encoder(enc_hook=lambda value: value.item()).encode


def _python(value, spec: dict):
    """A column value as JSON wants it for its schema property (None for NaN)."""
    kinds = spec.get("type", ())
    kinds = (kinds,) if isinstance(kinds, str) else kinds
    if isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        return None
    if "integer" in kinds:
        return int(value)
    if "boolean" in kinds:
        return bool(value)
    if "number" in kinds:
        return float(value)
    if "string" in kinds or "enum" in spec:
        return str(value)
    return value.item() if isinstance(value, np.generic) else value


_FILL = {"string": "", "integer": 0}


def _rows(log: FlightLog, topic: str) -> list[tuple[float, dict]]:
    """One channel's messages as (t, payload) conforming to the topic's schema; rows
    whose required fields cannot be filled are left out."""
    ch = log.channel(topic)
    schema = TOPICS.get(topic)
    if ch is None or schema is None:
        return []
    props = schema["properties"]
    required = [k for k in schema.get("required", ()) if k != "t"]
    if any(k not in ch and (props[k].get("type") if isinstance(props[k].get("type"), str) else None) not in _FILL
           for k in required):
        return []
    names = [k for k in ch.columns if k in props and k not in ("t", "timestamp")]
    out = []
    for i, t in enumerate(ch.t):
        body = {k: _python(ch[k][i], props[k]) for k in names}
        for k in required:
            if k not in body:
                body[k] = _FILL[props[k]["type"]]
        if any(body.get(k) is None and "null" not in props[k].get("type", ()) for k in required):
            continue
        out.append((float(t), body))
    return out


def _location_fixes(log: FlightLog) -> list[tuple[float, dict]]:
    """/vehicle/location_fix from the global position, for Foxglove's Map panel (no
    receiver accuracy in the FlightLog: covariance unknown, type 0)."""
    gp = log.channel("/vehicle/global_position")
    if gp is None:
        return []
    return [(float(t), {"frame_id": "gps", "latitude": float(la), "longitude": float(lo), "altitude": float(al),
                        "position_covariance": [0.0] * 9, "position_covariance_type": 0})
            for t, la, lo, al in zip(gp.t, gp["lat_deg"], gp["lon_deg"], gp["alt_amsl_m"])
            if math.isfinite(la) and math.isfinite(lo) and math.isfinite(al)]


def _sha256(path: Path) -> str:
    """The file's SHA-256, read a megabyte at a time (a log may be gigabytes)."""
    h = hashlib.sha256()
    with open_log(path) as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def convert(source: Path, out: Path) -> dict[str, int]:
    """Write `source` (any format read_flight reads) to `out` as our MCAP; the number of
    messages written per topic."""
    log = read_flight(source)
    messages: list[tuple[float, str, dict]] = []
    counts: dict[str, int] = {}
    for topic in TOPICS:
        if topic in VIEWER_TOPICS:
            continue
        rows = _location_fixes(log) if topic == "/vehicle/location_fix" and log.channel(topic) is None \
            else _rows(log, topic)
        counts[topic] = len(rows)
        messages += [(t, topic, body) for t, body in rows]
    if not messages:
        raise LogError(f"{source}: nothing to convert: no message fits our recording's topics")
    messages.sort(key=lambda m: m[0])
    clock = dict(log.metadata.get("clock", {}))
    try:
        zero_ns = int(clock.get("utc_at_vehicle_zero_ns", "0"))
    except ValueError:
        zero_ns = 0
    first_ns = int(round(messages[0][0] * 1e9))
    zero_ns = max(zero_ns, -first_ns)   # log_time is unsigned
    digest = _sha256(source)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with written(out) as f:   # claimed, and there whole or not at all
            writer = Writer(f, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD, enable_data_crcs=True)
            writer.start(profile="", library="flighttest convert")
            ids = {}
            for topic, schema in TOPICS.items():
                if topic in VIEWER_TOPICS:
                    continue
                sid = writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
                ids[topic] = writer.register_channel(topic, "json", sid)
            writer.add_metadata("clock", {"log_time": "utc", "utc_at_vehicle_zero_ns": str(zero_ns)})
            for t, topic, body in messages:
                vehicle_ns = int(round(t * 1e9))
                log_ns = zero_ns + vehicle_ns
                body["t"] = vehicle_ns / 1e9
                if topic in FOXGLOVE_TIMESTAMPED:
                    body["timestamp"] = {"sec": log_ns // 1_000_000_000, "nsec": log_ns % 1_000_000_000}
                writer.add_message(ids[topic], log_time=log_ns, publish_time=log_ns, data=_encode(body))
            for name, record in log.metadata.items():
                if name != "clock":
                    writer.add_metadata(name, {k: str(v) for k, v in record.items()})
            writer.add_metadata("source", {"file": Path(source).name, "format": log.flight.get("source", "mcap"),
                                           "sha256": digest, "bytes": str(Path(source).stat().st_size),
                                           "warnings": json.dumps(list(log.warnings))})
            for name, data in log.attachments.items():
                media = "application/json" if name.endswith((".json", ".plan")) else "text/plain"
                writer.add_attachment(create_time=zero_ns + first_ns, log_time=zero_ns + first_ns, name=name,
                                      media_type=media, data=data)
            writer.finish()
    except OSError as exc:
        raise LogError(f"convert --out {out}: cannot write: {exc.strerror or exc}") from None
    return {k: v for k, v in counts.items() if v}
