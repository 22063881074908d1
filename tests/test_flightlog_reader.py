"""logs.flightlog's own MCAP record parser against mcap's reader: the same messages,
columns and attachments from a complete file, and a prefix of them, never an exception,
from a file cut anywhere (a cut past the data section's end loses nothing); the same
FlightLog however the streamed channels fall into decoding batches."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from flight_fixtures import MEADOWBROOK, leg_flight, write_flight
from logs.errors import LogError
from logs.flightlog import read_flight
from planner.geometry.proxy import Polyhedron, ProxyMap
from planner.maps.mapfile import dumps_map
from planner.vehicle.camera import CAMERAS


def _by_mcap(path):
    """What mcap's StreamReader finds: per topic the messages' payloads in order."""
    topics, messages, attachments, metadata = {}, {}, {}, {}
    with open(path, "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                messages.setdefault(topics[record.channel_id], []).append(json.loads(record.data))
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    return messages, attachments, metadata


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    sq = lambda h, z: np.array([[20 - h, -h, z], [20 + h, -h, z], [20 + h, h, z], [20 - h, h, z]])  # noqa: E731
    proxy = ProxyMap(np.array([[-60, -60], [160, -60], [160, 60], [-60, 60]], float),
                     (Polyhedron(sq(3, 0), sq(1, 12), "t"),), MEADOWBROOK)
    return write_flight(tmp_path_factory.mktemp("reader") / "f.mcap", leg_flight(), chunk_size=4096,
                        camera=vars(CAMERAS["thermal"]), attachments={"map.json": dumps_map(proxy).encode()})


def test_the_same_messages_columns_and_attachments_as_mcaps_reader(recording):
    messages, attachments, metadata = _by_mcap(recording)
    log = read_flight(recording)
    assert log.complete and not log.warnings
    assert dict(log.attachments) == attachments and dict(log.metadata) == metadata
    for topic, payloads in messages.items():
        channel = log.channels[topic]
        assert list(channel.t) == [p["t"] for p in payloads], topic
        for key in channel.columns:
            want = [p.get(key) for p in payloads]
            got = channel[key].tolist()
            assert [None if isinstance(g, float) and np.isnan(g) else g for g in got] == want, (topic, key)


def test_a_file_cut_anywhere_gives_a_prefix_and_a_warning(recording, tmp_path):
    data = recording.read_bytes()
    full = read_flight(recording).channels["/vehicle/global_position"].t
    for cut in np.linspace(len(data) // 8, len(data) - 10, 25).astype(int):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        log = read_flight(part)
        got = log.channels.get("/vehicle/global_position")
        if log.complete:   # cut in the summary section, after the data section's end: all there
            assert list(got.t) == list(full)
            continue
        assert log.warnings and "truncated or damaged" in log.warnings[0]
        if got is not None and len(got):
            assert list(got.t) == list(full[:len(got.t)])


def _fields(log):
    """Everything a FlightLog holds, comparable with == (arrays by their bytes: NaN too)."""
    def column(v):
        return str(v.dtype), repr(v.tolist()) if v.dtype == object else v.tobytes()

    return ({topic: (ch.schema, column(ch.t), {k: column(v) for k, v in ch.columns.items()})
             for topic, ch in log.channels.items()},
            dict(log.metadata), dict(log.attachments), list(log.warnings), log.complete, log.targets, log.camera)


@pytest.mark.parametrize("name", ["px4-1.16-sitl-dense-vwsgaplus.mcap", "arducopter-4.6-sitl-dense-vwsgaplus.mcap"])
def test_a_recording_decoded_a_few_messages_at_a_time_reads_the_same(name, tmp_path, monkeypatch):
    """read_flight decodes each channel BATCH messages at a time as it streams the file
    (so that memory follows the columns kept, not the file): a flight read with batches
    of 1 and of 7 messages is the same FlightLog as read in one batch, whole or cut."""
    import logs.flightlog as flightlog

    data = (Path(__file__).parent / "data" / "logs" / name).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 2 // 3])
    for path in (Path(__file__).parent / "data" / "logs" / name, cut):
        whole = _fields(read_flight(path))
        for batch in (1, 7):
            monkeypatch.setattr(flightlog, "BATCH", batch)
            assert _fields(read_flight(path)) == whole, (path.name, batch)
        monkeypatch.undo()


def test_odd_messages_across_batches_read_as_in_one(tmp_path, monkeypatch):
    """Channels that mix objects with other keys, missing or non-numeric `t`, strings,
    nulls, non-objects and NaN read the same however they fall into batches."""
    import random

    import logs.flightlog as flightlog
    from fuzz_inputs import _write_mcap

    pool = [{"t": 1.5, "lat_deg": 47.0, "lon_deg": 8.0, "abs_alt_m": 3.0, "rel_alt_m": 1.0},
            {"lat_deg": 47.0, "t": 2.5, "lon_deg": 8.0, "abs_alt_m": 3.0, "rel_alt_m": 1.0},
            {"t": 3, "lat_deg": 47, "lon_deg": 8, "abs_alt_m": 3, "rel_alt_m": None},
            {"t": "x", "lat_deg": 47.0, "lon_deg": 8.0, "abs_alt_m": 3.0, "rel_alt_m": 1.0},
            {"t": 4.0, "lat_deg": 47.0, "lon_deg": 8.0, "abs_alt_m": 3.0, "rel_alt_m": 1.0, "extra": "s"},
            {"t": 4.0, "lat_deg": 47.0, "lon_deg": 8.0, "abs_alt_m": 3.0, "rel_alt_m": 1.0, "nest": {"a": 1}},
            {"t": 5.0, "x": 1.0}, [], "text", b"\xff\xfe", b'{"t": NaN, "lat_deg": 1.0}', b"1, 2",
            {"t": 6.0, "remaining_pct": True}, {"t": 7.0, "remaining_pct": 50.0}]
    topics = ("/vehicle/global_position", "/vehicle/battery", "/custom/x")
    for seed in range(40):
        rng = random.Random(seed)
        path = tmp_path / f"odd{seed}.mcap"
        path.write_bytes(_write_mcap([(rng.choice(topics), rng.choice(pool)) for _ in range(rng.randrange(1, 80))]))
        try:
            whole = _fields(read_flight(path))
        except LogError as exc:
            whole = str(exc)
        monkeypatch.setattr(flightlog, "BATCH", 3)
        try:
            batched = _fields(read_flight(path))
        except LogError as exc:
            batched = str(exc)
        monkeypatch.undo()
        assert batched == whole, seed
