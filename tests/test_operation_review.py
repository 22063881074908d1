"""Review of an operation (issue 14): an operation-summary.json over real MCAP
recordings -> per-sortie and total metrics, union coverage, best DRI over all flights,
separation, the sorties map, the HTML page, and a Rerun recording with one colour per
vehicle."""
from __future__ import annotations

import json

import pytest
from rerun.chunk import RrdReader

from flight_fixtures import MEADOWBROOK, path_flight, plan_json, write_flight
from flighttest.cli import main
from logs.operation_review import format_operation, read_operation_run, review_operation
from logs.colours import vehicle_colour
from planner.vehicle.camera import THERMAL_46

PNG = b"\x89PNG\r\n\x1a\n"


def _two_vehicle_operation(folder):
    """Vehicle 1 flies the west half, vehicle 2 the east half of a 120 x 60 m area with
    one tree and two targets (one per half); each flight is a real MCAP."""
    import numpy as np
    from logs.targets import Target, dumps_targets
    from planner.geometry.proxy import Polyhedron, ProxyMap
    from planner.maps.mapfile import dumps_map

    sq = lambda cx, h, z: np.array([[cx - h, -h, z], [cx + h, -h, z], [cx + h, h, z], [cx - h, h, z]])  # noqa: E731
    proxy = ProxyMap(np.array([[-60, -30], [60, -30], [60, 30], [-60, 30]], float),
                     (Polyhedron(sq(-30, 3, 0), sq(-30, 1, 12), "oak"),), MEADOWBROOK, epsilon=0.5)
    targets = [Target("W", -40.0, 10.0, 1.0, 1.0, kind="person"), Target("E", 40.0, -10.0, 1.0, 1.0, kind="person")]
    flights = []
    for vehicle, name, x0, x1 in ((1, "west", -55, -5), (2, "east", 55, 5)):
        route = [(x0, -20, 30), (x1, -20, 30), (x1, 20, 30), (x0, 20, 30)]
        mcap = write_flight(folder / f"v{vehicle}-{name}.mcap",
                            path_flight([(x0, -25, 0), *route, (x0, -25, 30), (x0, -25, 0)], [3, 5, 5, 5, 5, 3]),
                            algorithm="vwsga+", camera=vars(THERMAL_46),
                            attachments={"map.json": dumps_map(proxy).encode(),
                                         "targets.json": dumps_targets(targets).encode(),
                                         "mission.plan": plan_json(MEADOWBROOK, route)})
        flights.append({"name": name, "vehicle": vehicle, "status": "completed", "mcap": str(mcap),
                        "started_op_s": 2.0 * vehicle, "ended_op_s": 90.0 + vehicle,
                        "battery_start_pct": 100.0, "battery_landing_pct": 90.0 - vehicle})
    summary = {"mode": "concurrent", "passed": True, "failures": [], "vehicles": [1, 2], "flights": flights,
               "separation": {"losses": 0, "events": [],
                              "least": {"distance_m": 50.3, "horizontal_m": 50.0, "vertical_m": 0.4}}}
    (folder / "operation-summary.json").write_text(json.dumps(summary))
    (folder / "operation.json").write_text(json.dumps({"sorties": [
        {"mission": "west", "expected_time_s": 80.0, "battery_at_landing": 0.9},
        {"mission": "east", "expected_time_s": 81.0, "battery_at_landing": 0.88}]}))
    return folder


@pytest.fixture(scope="module")
def operation(tmp_path_factory):
    return _two_vehicle_operation(tmp_path_factory.mktemp("operation"))


def test_totals_union_coverage_and_best_dri_over_every_flight(operation):
    review = review_operation(operation)
    rows = {r.flight.name: r for r in review.rows}
    assert set(rows) == {"west", "east"} and rows["east"].flight.vehicle == 2
    assert rows["west"].planned_time_s == 80.0 and rows["east"].planned_landing_pct == pytest.approx(88.0)
    t = review.totals
    assert t["distance_m"] == pytest.approx(rows["west"].summary.metrics.distance_m
                                           + rows["east"].summary.metrics.distance_m)
    assert t["operation_time_s"] == pytest.approx(92.0 - 2.0)
    assert t["battery_used_pct"] == pytest.approx(11.0 + 12.0)
    # Each half alone sees part of the area; both together see more than either.
    assert t["union_coverage_pct"] > max(rows["west"].coverage_pct, rows["east"].coverage_pct)
    # Each target's best class comes from the vehicle that flew over it.
    assert t["targets"]["W"]["flight"] == "v1 west" and t["targets"]["E"]["flight"] == "v2 east"
    assert t["least_separation_m"] == 50.3 and t["separation_losses"] == 0
    text = format_operation(review)
    assert "2 flight(s) on 2 vehicle(s), 2 completed; PASSED" in text and "union coverage" in text


def test_report_and_review_commands_take_the_run_folder(operation, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(operation), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "operation (concurrent)" in printed and "v1 west" in printed
    for name in ("operation.txt", "operation-review.json", "sorties.png", "report.html", "table.csv"):
        assert (out / name).is_file(), name
    assert (out / "sorties.png").read_bytes().startswith(PNG)
    assert "<h2>Operation</h2>" in (out / "report.html").read_text()
    doc = json.loads((out / "operation-review.json").read_text())
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2]

    rrd = tmp_path / "op.rrd"
    assert main(["review", str(operation / "operation-summary.json"), "--save", str(rrd)]) == 0
    checked = 0
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path in ("/series/altitude/v2_east", "/series/altitude/v1_west"):
            batch = chunk.to_record_batch()
            colours = [n for n in batch.schema.names if n.endswith("SeriesLines:colors")]
            if colours:
                r, g, b = vehicle_colour(2 if "east" in chunk.entity_path else 1)
                assert batch.column(colours[0]).to_pylist()[0] == [(r << 24) | (g << 16) | (b << 8) | 255]
                checked += 1
    assert checked == 2


def test_a_broken_summary_is_named(tmp_path, capsys):
    bad = tmp_path / "operation-summary.json"
    bad.write_text(json.dumps({"flights": [{"vehicle": 0, "mcap": "x.mcap"}]}))
    with pytest.raises(Exception, match=r"flights\[0\]\.vehicle"):
        read_operation_run(bad)
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert "flights[0].vehicle" in capsys.readouterr().err
