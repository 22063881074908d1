"""A quick scenario end to end: plan, fly on the embedded SITL through real MAVSDK,
record to MCAP, report, judge; a failing criterion makes `flighttest run` exit 1."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from logs.flightlog import read_flight
from scenarios.registry import find_scenario
from scenarios.runner import run_scenario
from scenarios.scenariofile import loads_scenario

SCENARIO = """\
name = "ci-quick"
description = "one good flight and one that cannot be planned"

[map]
source = "montecarlo"
seed = 11

[sitl]
speedup = 40

[criteria]
completed = true
landed_home_within_m = 3.0

[defaults]
algorithm = "vwsga+"
alpha_deg = 60
z_min = 30
z_max = 40

[[flights]]
label = "ok"
criteria = { coverage_min = 100.0, battery_used_max = 50.0 }

[[flights]]
label = "too-low"
z_min = 12
z_max = 20
"""


@pytest.mark.slow
async def test_scenario_plans_flies_records_reports_and_judges(tmp_path):
    scenario = loads_scenario(SCENARIO, tmp_path / "ci.toml")
    result = await run_scenario(scenario, out=tmp_path, progress=False)

    ok, bad = result.outcomes
    assert ok.status == "completed" and ok.plan["coverage_pct"] == 100.0
    log = read_flight(ok.mcap_path)  # one real MCAP per flight, in the run folder
    assert ok.mcap_path.parent == result.run_dir and result.run_dir.name.startswith("ci-quick-")
    assert len(log.channel("/vehicle/global_position")) > 50 and log.attachments["map.json"]
    # what ran, not the harness's defaults (issue 24.9: backend 'url', an empty vehicle profile)
    assert log.flight["backend"] == "embedded" and log.flight["vehicle_profile"] == scenario.sitl.vehicle
    assert ok.facts["landed"] and ok.facts["home_distance_m"] < 3.0
    assert 0 < ok.facts["battery_used_pct"] < 50 and ok.facts["distance_m"] > 100

    # the second flight failed at planning (tree tops above z_max) and was reported
    assert bad.status == "error" and bad.stage == "planning" and bad.mcap_path is None
    assert "d_hat" in bad.reason or "z_max" in bad.reason

    verdicts = dict((o.label, vs) for o, vs in result.verdicts)
    # 2 scenario + 2 flight criteria, and the plan's predicted reserve judged by default (issue 24.6)
    assert all(v.passed for v in verdicts["ok"]) and len(verdicts["ok"]) == 5
    predicted = verdicts["ok"][-1]
    assert predicted.criterion == "predicted landing with >= 25% battery" and "% left at landing after" in predicted.detail
    assert ok.facts["predicted_battery_at_landing"] > 0.25 and ok.facts["predicted_time_s"] > 30
    # the coverage judged and printed is the plan's own rule's, named (issue 22)
    coverage = next(v for v in verdicts["ok"] if v.criterion.startswith("coverage >="))
    assert ok.facts["coverage_rule"] == "robust" and "of the coverable elements under the robust rule" in coverage.detail
    table = Path(result.files["table.txt"]).read_text()
    assert re.search(r"planned to rule\s+robust 2/1 m 5°", table) and "planned coverage (%)" in table
    assert not any(v.passed for v in verdicts["too-low"])
    assert not result.passed and all(f.startswith("too-low#0") for f in result.failures)

    for name in ("table.txt", "targets.txt", "rerun", "verdicts", "run"):
        assert Path(result.files[name]).stat().st_size > 0, name
    assert any(str(p).endswith(".png") for p in result.files.values())
    run = json.loads(Path(result.files["run"]).read_text())
    assert run["passed"] is False and [f["label"] for f in run["flights"]] == ["ok", "too-low"]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "flighttest.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.mark.slow
def test_failing_criterion_makes_run_exit_nonzero(tmp_path):
    # a reserve no plan keeps: the predicted landing fails it, as a plan landing below 25 % does
    text = (SCENARIO.split("[[flights]]")[0]
            + '[[flights]]\nlabel = "ok"\ncriteria = { battery_used_max = 0.5, predicted_reserve = 0.99 }\n')
    (tmp_path / "strict.toml").write_text(text)
    done = _cli("run", "strict.toml", "--out", str(tmp_path / "runs"), "--no-progress", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "FAIL" in done.stderr and "battery used <= 0.5 %" in done.stderr
    assert "predicted landing with >= 99% battery" in done.stderr and "below the 99% reserve" in done.stderr
    assert "scenario ci-quick: FAIL" in done.stdout and "distance (m)" in done.stdout
    assert len(list((tmp_path / "runs").glob("ci-quick-*/*.mcap"))) == 1


def test_cli_lists_scenarios_and_rejects_bad_files(tmp_path):
    listing = _cli("scenarios", cwd=tmp_path)
    assert listing.returncode == 0 and "meadowbrook" in listing.stdout and "drill-wind" in listing.stdout
    (tmp_path / "bad.toml").write_text(SCENARIO.replace("speedup = 40", "speedup = fast"))
    bad = _cli("run", "bad.toml", cwd=tmp_path)
    assert bad.returncode == 2 and "bad.toml:9" in bad.stderr and "Traceback" not in bad.stderr
    missing = _cli("run", "no-such-scenario", cwd=tmp_path)
    assert missing.returncode == 2 and "no scenario 'no-such-scenario'" in missing.stderr
    bad_url = _cli("run", "smoke", "--sitl", "bogus://x", "--out", str(tmp_path), cwd=tmp_path)
    assert bad_url.returncode == 2 and "connection URL 'bogus://x'" in bad_url.stderr
    assert not list(tmp_path.glob("smoke-*"))  # refused before any run folder or planning


@pytest.mark.slow
async def test_run_folders_keep_each_flights_mission_files_and_extract_gives_the_flown_plan(tmp_path):
    """Every run folder keeps each flight's .plan and .waypoints beside its MCAP, and
    `flighttest extract` writes the recording's own attachments back out."""
    from flighttest.cli import main
    from planner.mission.missionfile import read_plan, read_wpl
    result = await run_scenario(find_scenario("smoke"), out=tmp_path, progress=False)
    mcap = next(result.run_dir.rglob("*.mcap"))
    plan, wpl = mcap.with_suffix(".plan"), mcap.with_suffix(".waypoints")
    assert read_plan(plan).n == read_wpl(wpl).n > 0
    assert main(["extract", str(mcap), "--out", str(tmp_path / "x")]) == 0
    names = {p.name for p in (tmp_path / "x").iterdir()}
    assert {"mission.plan", "map.json", "scenario.json", "metadata.json"} <= names
    assert read_plan(tmp_path / "x" / "mission.plan").n == read_plan(plan).n
    assert main(["extract", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "y")]) == 2
