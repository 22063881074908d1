"""The Table 4.1 campaign: its cells, and the aggregate beside the seed's values."""
import numpy as np
import pytest

from scenarios.jobs import FlightOutcome
from scenarios.table41 import ALGORITHMS, TABLE41, Z_MIN_M, aggregate, format_table41


def test_trials_cover_every_cell_with_its_constraints():
    campaign = TABLE41.with_options(trials=2)
    assert campaign.trial_count == 24
    seen = set()
    for trial in range(campaign.trial_count):
        specs = campaign.flights_for(trial)
        assert [s.label for s in specs] == list(ALGORITHMS)
        alpha, dz = campaign.cell(trial)
        for s in specs:
            assert s.alpha_deg == alpha and s.z_min == Z_MIN_M and s.z_max == Z_MIN_M + dz
            assert s.camera is None
        seen.add((alpha, dz))
    assert seen == {(a, dz) for a in (40.0, 60.0) for dz in (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)}


def _outcome(label, trial, status="completed", **facts):
    return FlightOutcome(label, trial, label, status, "", "summarising", facts=facts)


def test_aggregate_means_by_section_and_algorithm_with_seed_beside():
    campaign = TABLE41
    outcomes = [_outcome("vwsga+", t, coverage_pct=100.0, distance_m=400.0 + 10 * t, time_s=100.0,
                         energy_kj=50.0, thrust_kns=5.0) for t in range(12)]
    outcomes.append(_outcome("lawn30", 0, status="failed", coverage_pct=20.0, distance_m=999.0))
    rows = {(r["section"], r["algorithm"]): r for r in aggregate(outcomes, campaign)}
    plus_all, plus_40 = rows["all", "vwsga+"], rows["40", "vwsga+"]
    assert plus_all["n"] == 12 and plus_40["n"] == 6  # trials 0-5 are the 40° cells
    assert plus_all["distance_m"][0] == pytest.approx(np.mean([400 + 10 * t for t in range(12)]))
    assert plus_40["distance_m"][0] == pytest.approx(np.mean([400 + 10 * t for t in range(6)]))
    lawn = rows["all", "lawn30"]
    assert lawn["flown"] == 0 and lawn["coverage_pct"][0] == 20.0 and lawn["distance_m"] == (None, None)
    text = format_table41(list(rows.values()))
    assert "474.75 ± 85.96" in text and "All trials (n=12 per algorithm)" in text
    assert "(1 not completed)" in text and "seed / ours = 97-97" in text
    assert plus_all["clearance_m"] == (None, None) and "min clearance (m)" in text


def test_aggregate_reports_the_least_planned_clearance():
    outcomes = [_outcome("vwsga", t, coverage_pct=100.0, min_clearance_m=3.0 + t) for t in range(4)]
    rows = {(r["section"], r["algorithm"]): r for r in aggregate(outcomes, TABLE41)}
    assert rows["all", "vwsga"]["clearance_m"] == (3.0, 4.5)
    assert "3.00 (mean 4.50)" in format_table41(list(rows.values()))
    assert TABLE41.launch_xy == (-2.0, -2.0)


def test_least_clearance_read_from_the_recorded_mission(tmp_path):
    from planner.constraints import Constraints
    from planner.maps.generators import monte_carlo_map
    from planner.pipeline import plan_mission
    from flight_fixtures import mission_recording
    from scenarios.table41 import min_clearance

    planned = plan_mission(monte_carlo_map(2), Constraints(40.0, 25.0, 35.0), "lawn30", launch_xy=TABLE41.launch_xy)
    path = mission_recording(tmp_path / "f.mcap", planned.mission)
    outcome = FlightOutcome("lawn30", 0, "lawn30", "completed", "", "summarising", mcap_path=path)
    assert min_clearance(outcome) == pytest.approx(planned.clearance.min_m) and planned.clearance.min_m >= 3.0
