"""The fault drills show the outcome each must show (their criteria pass) on the
embedded SITL: low battery -> RTL and landing at home; link loss (both ways) -> the
harness records link_lost / link_regained, failsafe RTL, recording continues to the
landing; GPS loss -> failsafe landing; strong wind -> completes, takes longer and uses
more battery than calm air."""

import pytest

from flighttest.recorder import read_recording
from scenarios.executors import FuturesExecutor, process_pool
from scenarios.registry import find_scenario
from scenarios.runner import run_scenario


@pytest.mark.slow
@pytest.mark.parametrize("name", ["drill-battery", "drill-gps"])
async def test_fault_drill_passes_its_criteria(name, tmp_path):
    result = await run_scenario(find_scenario(name), out=tmp_path, progress=False)
    assert result.passed, result.failures
    (outcome, verdicts), = result.verdicts
    assert outcome.status == "failed" and "failsafe" in outcome.reason  # the mission was given up
    assert len(verdicts) >= 3


@pytest.mark.slow
async def test_wind_drill_through_a_process_pool(tmp_path):
    # the FuturesExecutor path (what a Dask cluster runs): jobs and outcomes cross processes
    with process_pool(2) as pool:
        # two flights at once, one per worker: half the scenario's speed-up on two cores
        result = await run_scenario(find_scenario("drill-wind").with_options(speedup=15.0),
                                    out=tmp_path, executor=FuturesExecutor(pool, 2), progress=False)
    assert result.passed, result.failures
    calm, windy = result.outcomes
    assert windy.facts["energy_kj"] > calm.facts["energy_kj"]
    assert {o.mcap_path.parent for o in result.outcomes} == {result.run_dir}


@pytest.mark.slow
async def test_link_drill_records_the_outage_the_return_and_the_landing(tmp_path):
    """drill-link in the log: link_lost, then link_regained with the vehicle on its own
    return, and positions from the regained link down to the landing at home."""
    result = await run_scenario(find_scenario("drill-link"), out=tmp_path, progress=False)
    assert result.passed, result.failures
    (outcome, verdicts), = result.verdicts
    assert outcome.status == "failed" and "failsafe" in outcome.reason and len(verdicts) == 7   # 6 of its own and the predicted reserve
    recording = read_recording(outcome.mcap_path)
    events = {e["event"]: e["t"] for e in recording.topic("/flight/event")}
    assert events["link_lost"] < events["link_regained"] < events["failsafe"] < events["landed"]
    modes = [(m["t"], m["mode"]) for m in recording.topic("/vehicle/flight_mode")]
    assert modes[-1][1] == "RETURN_TO_LAUNCH" and events["link_lost"] < modes[-1][0] <= events["failsafe"]
    fixes = [f["t"] for f in recording.topic("/vehicle/global_position")]
    gap, since = max((b - a, a) for a, b in zip(fixes, fixes[1:]))
    # The downlink was cut too: nothing recorded for the 25 s the link was down.
    assert 22.0 < gap < 28.0 and since == pytest.approx(events["link_lost"], abs=1.0)
    after = [t for t in fixes if t >= events["link_regained"]]
    assert len(after) > 100 and after[-1] >= events["landed"]
    assert outcome.facts["home_distance_m"] < 3.0
