"""`flighttest convert`: real autopilot logs written as our MCAP, read back by mcap's own
indexed reader and by every command, with the same numbers."""
import json
from datetime import datetime
from pathlib import Path

import pytest
from mcap.reader import make_reader

from flighttest.cli import main
from logs.flightlog import read_flight
from logs.metrics import flight_metrics

LOGS = Path(__file__).parent / "data" / "logs"
FLOWN = ["arducopter-3.3-log171.bin", "arduplane-3.10-quadplane-sitl.tlog", "px4-sitl-takeoff-rtl.ulg",
         "px4-cubeorange-hop.ulg"]


@pytest.mark.parametrize("name", FLOWN)
def test_convert_then_report_gives_the_same_numbers(name, tmp_path, capsys):
    src, out = LOGS / name, tmp_path / "flight.mcap"
    assert main(["convert", str(src), "--out", str(out)]) == 0
    assert "messages on" in capsys.readouterr().out
    before, converted = read_flight(src), read_flight(out)
    a, b = flight_metrics(before), flight_metrics(converted)
    for key in ("mission_time_s", "distance_m", "avg_speed_ms", "battery_used_pct", "battery_used_wh"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert y == pytest.approx(x, rel=0.01), key
    assert a.mission_time_s is not None and a.distance_m is not None
    assert converted.parameters == before.parameters and len(converted.parameters) > 100
    assert converted.metadata["params"]["source"] == before.flight["source"]
    assert converted.metadata["source"]["file"] == name
    # mcap's own seeking reader (what Foxglove relies on) opens it: summary and index are there.
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 100
        topics = {c.topic for c in summary.channels.values()}
        assert {"/vehicle/global_position", "/vehicle/attitude", "/vehicle/location_fix"} <= topics
        first = next(reader.iter_messages(topics=["/vehicle/global_position"]))
    payload = json.loads(first[2].data)
    zero = int(converted.metadata["clock"]["utc_at_vehicle_zero_ns"])
    assert first[2].log_time == zero + round(payload["t"] * 1e9)     # log_time - zero = t
    if "started_utc" in before.flight:   # the source's UTC, not the conversion's day
        started = datetime.fromisoformat(before.flight["started_utc"]).timestamp()
        assert abs(first[2].log_time / 1e9 - started) < 3600


def test_converted_flights_are_reported_beside_their_sources(tmp_path, capsys):
    out = tmp_path / "log171.mcap"
    assert main(["convert", str(LOGS / FLOWN[0]), "--out", str(out)]) == 0
    assert main(["report", str(LOGS / FLOWN[0]), str(out), "--out", str(tmp_path / "r")]) == 0
    table = json.loads((tmp_path / "r" / "table.json").read_text())
    dist = next(r for r in table["rows"] if r["key"] == "distance_m")
    values = [c["value"] for c in dist["cells"]]
    assert len(values) == 2 and values[0] == pytest.approx(values[1], rel=0.01) and values[0] > 400


def test_convert_refuses_bad_input(tmp_path, capsys):
    foreign = tmp_path / "x.ulg"
    foreign.write_text("hello")
    assert main(["convert", str(foreign), "--out", str(tmp_path / "o.mcap")]) == 2
    assert "not a flight log" in capsys.readouterr().err
    assert not (tmp_path / "o.mcap").exists()
    src = tmp_path / "same.mcap"
    src.write_bytes(b"")
    assert main(["convert", str(src), "--out", str(src)]) == 2
