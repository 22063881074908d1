"""A scenario flight flown in sorties (FlightSpec.sorties): planned once, split into
sorties that each fit the battery, flown one after another on the embedded SITL with a
battery swap between them, each its own recording and report column, judged whole."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from flighttest.recorder import read_recording
from scenarios.criteria import BatteryUsedAtMost
from scenarios.jobs import FlightOutcome
from scenarios.runner import run_scenario
from scenarios.scenariofile import ScenarioFileError, loads_scenario

SCENARIO = """\
name = "in-sorties"
[map]
source = "montecarlo"
seed = 7
size = 80
polyhedra = [6, 8]
[sitl]
speedup = 40
[criteria]
completed = true
battery_used_max = 60
[defaults]
algorithm = "vwsga+"
camera = "visual"
z_min = 30
z_max = 40
[[flights]]
label = "split"
sorties = 2
[[flights]]
label = "whole"
sorties = "auto"
"""


@pytest.mark.slow
async def test_a_flight_in_sorties_flies_each_on_a_charged_battery_and_is_judged_whole(tmp_path):
    result = await run_scenario(loads_scenario(SCENARIO, tmp_path / "s.toml"), out=tmp_path, progress=False)
    split, whole = result.outcomes
    assert whole.sorties == () and whole.mcap_path.name == "t000-whole.mcap"   # fits one battery: flown whole

    assert split.status == "completed" and len(split.sorties) == 2 and split.facts["sorties"] == 2
    assert [p.mcap_path.name for p in split.sorties] == ["t000-split-s1.mcap", "t000-split-s2.mcap"]
    assert all(p.status == "completed" for p in split.sorties)
    for part in split.sorties:   # each sortie took off on a charged battery and came home
        battery = [b["remaining_pct"] for b in read_recording(part.mcap_path).topic("/vehicle/battery")]
        assert battery[0] >= 99.0 and battery[-1] < battery[0]
        assert part.facts["landed"] and part.facts["home_distance_m"] < 5.0
    # the flight as a whole: sums of its sorties, each pack judged, coverage of all of them
    for key in ("distance_m", "time_s", "battery_used_pct"):
        assert split.facts[key] == pytest.approx(sum(p.facts[key] for p in split.sorties))
    assert split.facts["battery_used_per_sortie_pct"] == [p.facts["battery_used_pct"] for p in split.sorties]
    assert split.facts["coverage_as_flown_pct"] >= max(p.facts["coverage_as_flown_pct"] for p in split.sorties)
    verdicts = dict((o.label, vs) for o, vs in result.verdicts)
    battery = next(v for v in verdicts["split"] if v.criterion == "battery used <= 60 %")
    assert battery.passed and "in the most drawn of its 2 sorties" in battery.detail

    # one report column per sortie; the run's record names each
    table = Path(result.files["table.txt"]).read_text()
    assert "split 1/2" in table and "split 2/2" in table and "whole" in table
    run = json.loads(Path(result.files["run"]).read_text())
    assert [s["label"] for s in run["flights"][0]["sorties"]] == ["split 1/2", "split 2/2"]
    assert "sortie 2/2  completed  t000-split-s2.mcap" in Path(result.files["verdicts"]).read_text()


def test_each_pack_is_judged_and_a_bad_sorties_value_names_its_line():
    flight = FlightOutcome("f", 0, "vwsga+", "completed", "", "summarising",
                           facts={"battery_used_pct": 130.0, "battery_used_per_sortie_pct": [70.0, 60.0]})
    verdict = BatteryUsedAtMost(65.0).check(flight, [flight])
    assert not verdict.passed and "70.0 % in the most drawn of its 2 sorties (70.0, 60.0 %)" in verdict.detail
    assert BatteryUsedAtMost(75.0).check(flight, [flight]).passed
    with pytest.raises(ScenarioFileError, match=r"s.toml:\d+.*sorties: 'auto' or an integer in 1..20, got 'many'"):
        loads_scenario(SCENARIO.replace("sorties = 2", 'sorties = "many"'), "s.toml")
    with pytest.raises(ScenarioFileError, match=r"s.toml:\d+.*lawn70 flies its transects in order"):
        loads_scenario(SCENARIO.replace("sorties = 2", 'sorties = 2\nalgorithm = "lawn70"'), "s.toml")
