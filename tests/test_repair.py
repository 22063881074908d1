"""flighttest repair: a recording whose writer was killed (no summary, no footer)
rewritten so that indexed readers open it, with everything before the damage."""
import os

import pytest
from mcap.reader import make_reader

from flight_fixtures import hover_flight, record_flight
from flighttest.cli import main
from logs.flightlog import read_flight


@pytest.fixture
def truncated(tmp_path):
    path = record_flight(tmp_path / "f.mcap", hover_flight(120.0),
                         attachments={"map.json": b'{"version": 1}', "mission.plan": b"{}"})
    os.truncate(path, int(path.stat().st_size * 0.7))
    return path


def test_a_truncated_recording_opens_in_indexed_readers_after_repair(truncated, tmp_path, capsys):
    with truncated.open("rb") as f, pytest.raises(Exception):
        make_reader(f).get_summary()                   # what Foxglove's indexed reader trips on
    before = read_flight(truncated)
    assert not before.complete
    readable = sum(len(c.t) for c in before.channels.values())
    assert main(["repair", str(truncated), "--out", str(tmp_path / "fixed.mcap")]) == 0
    assert "was truncated" in capsys.readouterr().out
    with (tmp_path / "fixed.mcap").open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == readable and summary.chunk_indexes
        assert {a.name for a in reader.iter_attachments()} == {"map.json", "mission.plan"}
    after = read_flight(tmp_path / "fixed.mcap")
    assert after.complete and after.flight == before.flight


def test_repair_never_overwrites_its_source(truncated, capsys):
    assert main(["repair", str(truncated), "--out", str(truncated)]) == 2
    assert "is the recording itself" in capsys.readouterr().err
