"""logs.flightlog's own MCAP record parser against mcap's reader: the same messages,
columns and attachments from a complete file, and a prefix of them, never an exception,
from a file cut anywhere (a cut past the data section's end loses nothing)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from flight_fixtures import MEADOWBROOK, leg_flight, write_flight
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
