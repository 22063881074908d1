"""Operation scenarios (issue 14): [operation] in a scenario file, and the two built-in
operations flown end to end on the embedded SITL — planned, split into sorties, flown
(one vehicle with battery swaps, or two at once watched for separation), reviewed and
judged."""
from __future__ import annotations

import json

import pytest

from flighttest.cli import main
from planner.maps.lidar.samples import sample_dir
from scenarios.definition import OperationSpec
from scenarios.registry import find_scenario
from scenarios.scenariofile import ScenarioFileError, loads_scenario

BASE = """\
name = "op"
[map]
source = "montecarlo"
seed = 3
size = 120
polyhedra = [12, 16]
[[flights]]
label = "plus"
algorithm = "vwsga+"
camera = "visual"
z_min = 30
z_max = 40
"""


def test_operation_section_reads_into_an_operation_spec():
    scenario = loads_scenario(BASE + """
[operation]
homes = [[-60, -60], [60, 60]]
vehicles = 2
mode = "concurrent"
reserve = 0.3
coverage_min = 95
""")
    assert scenario.operation == OperationSpec(((-60.0, -60.0), (60.0, 60.0)), "auto", 2, "concurrent", 0.3,
                                               coverage_min=95.0)
    assert dict(scenario.map.options) == {"size": 120.0, "n_poly": (12, 16)}


@pytest.mark.parametrize("section, field, words", [
    ('homes = [[1, 2, 3]]', "operation.homes", "list of [x, y]"),
    ('homes = [[0, 0]]\nmode = "swarm"', "operation.mode", "sequential"),
    ('homes = [[0, 0]]\nvehicles = 2', "operation.vehicles", "sequential operation flies one vehicle"),
    ('homes = [[0, 0]]\nsorties = "many"', "operation.sorties", '"auto" or a whole number'),
    ('homes = [[0, 0]]\nreserve = 1.5', "operation.reserve", "[0, 0.9]"),
    ('homes = [[0, 0]]\nwings = 2', "operation.wings", "unknown"),
])
def test_a_bad_operation_names_the_field_and_line(section, field, words):
    with pytest.raises(ScenarioFileError) as err:
        loads_scenario(BASE + "[operation]\n" + section + "\n", "op.toml")
    message = str(err.value)
    assert field.split(".")[-1] in message and words in message and "op.toml:" in message


def test_an_operation_has_one_flight_on_one_trial():
    text = BASE + '[[flights]]\nlabel = "b"\nalgorithm = "vwsga"\ncamera = "visual"\n[operation]\nhomes = [[0, 0]]\n'
    with pytest.raises(ScenarioFileError, match="one flight"):
        loads_scenario(text)


def _run(name, tmp_path, capsys, *options):
    code = main(["run", name, "--out", str(tmp_path), "--no-progress", *options])
    out = capsys.readouterr().out
    run_dir = next(tmp_path.iterdir())
    return code, out, run_dir


@pytest.mark.slow
def test_operation_2uav_two_vehicles_at_once_keep_apart_and_land_with_the_reserve(tmp_path, capsys):
    # Two vehicles at once on two cores: half the scenario's 60x keeps the step deadlines honest.
    code, out, run_dir = _run("operation-2uav", tmp_path, capsys, "--speedup", "30")
    run = json.loads((run_dir / "run.json").read_text())
    assert code == 0, run["failures"]
    planned = json.loads((run_dir / "operation.json").read_text())
    summary = json.loads((run_dir / "operation-summary.json").read_text())
    assert summary["mode"] == "concurrent" and {f["vehicle"] for f in summary["flights"]} == {1, 2}
    assert summary["separation"]["losses"] == 0 and summary["separation"]["events"] == []
    # Every sortie flew, landed with the reserve, and the planner's battery figure held.
    for flight in summary["flights"]:
        sortie = next(s for s in planned["sorties"] if s["plan"] == f"{flight['name']}.plan")
        assert flight["status"] == "completed"
        assert flight["battery_landing_pct"] >= 25.0 - 1.0
        assert flight["battery_landing_pct"] == pytest.approx(100 * sortie["battery_at_landing"], abs=5.0)
    visited = sorted(i for s in planned["sorties"] for i in s["viewpoints"])
    assert visited == sorted(set(visited)) and len(visited) == planned["totals"]["viewpoints"]
    for name in ("operation.txt", "sorties.png", "flights.rrd", "report.html", "verdicts.txt"):
        assert (run_dir / name).is_file(), name
    assert "union coverage" in out


@pytest.mark.slow
@pytest.mark.skipif(sample_dir() is None, reason="LiDAR samples not found (../shared/data/lidar)")
def test_operation_pycrown_one_vehicle_swaps_batteries_between_sorties(tmp_path, capsys):
    assert find_scenario("operation-pycrown").operation.mode == "sequential"
    code, out, run_dir = _run("operation-pycrown", tmp_path, capsys)
    run = json.loads((run_dir / "run.json").read_text())
    assert code == 0, run["failures"]
    summary = json.loads((run_dir / "operation-summary.json").read_text())
    flights = summary["flights"]
    planned = json.loads((run_dir / "operation.json").read_text())
    assert len(flights) == planned["totals"]["sorties"] >= planned["lower_bound_k"] >= 2
    # One vehicle, a fresh battery for every sortie, each landing with the reserve.
    assert {f["vehicle"] for f in flights} == {1}
    assert all(f["battery_start_pct"] == 100.0 and f["battery_landing_pct"] >= 24.0 for f in flights)
    assert "PASSED" in (run_dir / "operation.txt").read_text()
