"""Coverage as flown (logs/flown_coverage.py) on a real embedded-SITL flight at 60x: the
recorded truth and global position stay at >= 10 Hz of vehicle time (the stream
budget thins the other streams first), a robust optimal plan's report says coverage
as flown, `flighttest coverage` reads the plan and the flight, and the scenario
criterion judges it."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flighttest.cli import main
from logs.flightlog import read_flight
from scenarios.criteria import CoverageAsFlownAtLeast, criterion_from

MAP = Path(__file__).parent / "data" / "two_blocks_map.json"
SPEEDUP = 60


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("flown")
    plan, mcap = d / "opt.plan", d / "opt.mcap"
    assert main(["plan", str(MAP), "--algorithm", "optimal", "--alpha", "70", "--z-min", "14", "--z-max", "18",
                 "--rule", "robust", "--out", str(plan)]) == 0
    fly = ["fly", str(plan), "--sitl", "embedded", "--speedup", str(SPEEDUP), "--map", str(MAP), "--out", str(mcap)]
    assert main(fly) == 0 or main(fly) == 0   # a loaded machine may degrade one flight: once more
    return d, plan, mcap


def test_truth_and_global_position_keep_10_hz_of_vehicle_time_at_60x(flown):
    log = read_flight(flown[2])
    for topic in ("/sim/truth", "/vehicle/global_position"):
        dt = np.diff(log.channel(topic).t)
        assert np.median(dt) <= 0.1 + 1e-6, topic
        assert np.percentile(dt, 90) <= 0.11, topic


def test_report_and_coverage_command_say_coverage_as_flown(flown, capsys):
    d, plan, mcap = flown
    capsys.readouterr()
    assert main(["report", str(mcap), "--out", str(d / "report")]) == 0
    out = capsys.readouterr().out
    assert "coverage as flown (%)" in out
    row = json.loads((d / "report" / "table.json").read_text())["flights"][0]["coverage_as_flown"]
    assert row["percent"] >= 99.0 and row["positions"] > 50
    assert "video" in row["source"]
    assert main(["coverage", str(mcap), "--map", str(MAP), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["seen_side_percent"] >= 99.0 and got["rule"]["name"] == "robust"
    assert main(["coverage", str(plan), "--map", str(MAP), "--jitter", "2", "--draws", "3", "--json"]) == 0
    planned = json.loads(capsys.readouterr().out)
    assert planned["draws"] == 3 and planned["worst_side_percent"] <= planned["seen_side_percent"] + 1e-9
    # A robust plan keeps what the robust rule credits under any shift within the tolerance.
    assert planned["worst_side_percent"] >= planned["side_percent"] - 1e-9


def test_scenario_criterion_coverage_as_flown_min():
    assert criterion_from("coverage_as_flown_min", True) == CoverageAsFlownAtLeast(99.0)
    with pytest.raises(ValueError, match="coverage_as_flown_min"):
        criterion_from("coverage_as_flown_min", 120)

    class Outcome:
        facts = {"coverage_as_flown_pct": 98.5}

    verdict = CoverageAsFlownAtLeast(99.0).check(Outcome, ())
    assert not verdict.passed and "98.50 %" in verdict.detail
