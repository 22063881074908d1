"""Pass/fail criteria judge flight outcomes (facts measured from a recording)."""
import pytest

from scenarios.criteria import (BatteryUsedAtMost, Completed, CoverageAtLeast, EventsSeen, Exceeds, FailsafeSeen,
                                Landed, LandedNearHome, PredictedReserve, RecordingAfter, TargetsAtLeast, criterion_from,
                                judge, with_defaults)
from scenarios.jobs import FlightOutcome


def outcome(label="a", status="completed", **facts):
    return FlightOutcome(label, 0, "vwsga+", status, "", "summarising", facts=facts)


def test_each_criterion_passes_and_fails():
    good = outcome(coverage_pct=100.0, battery_used_pct=30.0, landed=True, home_distance_m=0.8,
                   target_classes={"A": "detectable", "B": "identifiable"}, failsafe_modes=["RETURN_TO_LAUNCH"],
                   events=["link_lost", "link_regained"], recorded_after_s={"link_lost": 42.0})
    bad = outcome(status="failed", coverage_pct=87.5, battery_used_pct=71.0, landed=False, home_distance_m=40.0,
                  target_classes={"A": "undetectable", "B": "recognizable"}, failsafe_modes=[],
                  events=["link_lost"], recorded_after_s={"link_lost": 1.0})
    for c in (Completed(), CoverageAtLeast(99.0), BatteryUsedAtMost(60.0), LandedNearHome(3.0), Landed(),
              TargetsAtLeast("detectable"), FailsafeSeen("RETURN_TO_LAUNCH"), EventsSeen(("link_lost", "link_regained")),
              RecordingAfter("link_lost", 5.0)):
        assert c.check(good, [good]).passed, c
        v = c.check(bad, [bad])
        assert not v.passed and v.detail, c
    assert Completed(False).check(bad, [bad]).passed
    assert "A undetectable" in TargetsAtLeast().check(bad, [bad]).detail


def test_exceeds_compares_with_another_flight_of_the_trial():
    calm = outcome("calm", time_s=100.0, battery_used_pct=20.0)
    windy = outcome("windy", time_s=130.0, battery_used_pct=26.0)
    c = Exceeds("calm")
    assert c.check(windy, [calm, windy]).passed
    assert not c.check(calm, [calm, calm]).passed
    assert not c.check(windy, [windy]).passed  # no reference flight


def test_a_flight_that_never_flew_fails_measurement_criteria():
    never = FlightOutcome("a", 0, "vwsga+", "error", "ProxyError: bad", "planning")
    verdicts = judge(never, [never], (Completed(), CoverageAtLeast(1.0), BatteryUsedAtMost(100.0)))
    assert [v.passed for v in verdicts] == [False, False, False]


@pytest.mark.parametrize("key,value", [("completed", "yes"), ("coverage_min", True), ("targets_min_class", "seen"),
                                       ("exceeds", {"flight": "x", "metrics": ["speed"]}), ("nope", 1)])
def test_bad_criterion_values_are_rejected_with_the_reason(key, value):
    with pytest.raises(ValueError, match=key.split("_")[0] if key != "nope" else "unknown criterion"):
        criterion_from(key, value)


def test_the_predicted_reserve_is_judged_by_default_unless_turned_off():
    """Issue 24.6: a plan whose predicted flight lands below the reserve fails its run;
    `predicted_reserve = false` opts a scenario out, a fraction sets the reserve."""
    assert with_defaults((Completed(),)) == (Completed(), PredictedReserve(0.25))
    assert with_defaults((Completed(), criterion_from("predicted_reserve", False))) == (Completed(),)
    assert with_defaults((criterion_from("predicted_reserve", 0.4),)) == (PredictedReserve(0.4),)
    assert criterion_from("predicted_reserve", True) == PredictedReserve(0.25)
    short = outcome(predicted_battery_at_landing=0.18, predicted_time_s=900.0)
    fits = outcome(predicted_battery_at_landing=0.31, predicted_time_s=600.0)
    v = PredictedReserve().check(short, [short])
    assert not v.passed and "predicted 18% left at landing after 15.0 min" in v.detail and "below the 25%" in v.detail
    assert PredictedReserve().check(fits, [fits]).passed
    assert not PredictedReserve(0.35).check(fits, [fits]).passed
    unknown = outcome(predicted_unavailable="cruise 30 m/s is beyond the vehicle's 20 m/s")
    assert "beyond the vehicle" in PredictedReserve().check(unknown, [unknown]).detail
    for bad in ("yes", 1.0, -0.1):
        with pytest.raises(ValueError, match="predicted_reserve"):
            criterion_from("predicted_reserve", bad)


def test_a_plan_predicted_below_the_reserve_fails_unless_the_scenario_opts_out():
    """Real planning: table41's VWSGA+ at a 5 m altitude window (hundreds of waypoints)
    is predicted to land below the reserve; the campaign opts out, as it flies past it."""
    from pathlib import Path

    from scenarios.jobs import _predicted_facts, plan_job
    from scenarios.runner import flight_jobs
    from scenarios.table41 import TABLE41

    job = next(j for j in flight_jobs(TABLE41, Path("unused")) if j.spec.label == "vwsga+")
    proxy, planned = plan_job(job)
    facts = _predicted_facts(job, planned.mission)
    flight = outcome(**facts)
    assert facts["predicted_battery_at_landing"] < 0.25
    assert not PredictedReserve().check(flight, [flight]).passed
    assert not any(c.key == "predicted_reserve" for c in with_defaults(TABLE41.criteria))
