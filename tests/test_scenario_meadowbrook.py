"""The synthetic Meadowbrook forest honours Table 5.1 and Fig. 5.1's occlusion levels."""
import dataclasses

import numpy as np
import pytest
from shapely.geometry import Polygon

from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.validation import validate_map
from planner.maps.meadowbrook_forest import meadowbrook_map, sky_view_fraction
from scenarios import meadowbrook as mb


@pytest.fixture(scope="module")
def forest():
    return meadowbrook_map(0)


def test_area_bounds_ground_and_tree_tops(forest):
    validate_map(forest)
    assert Polygon(forest.boundary).area == pytest.approx(17_066.0, abs=1.0)
    lla = enu_to_geodetic(forest.origin, np.column_stack([forest.boundary, np.zeros(len(forest.boundary))]))
    assert lla[:, 0].min() == pytest.approx(47.517240, abs=1e-6) and lla[:, 0].max() == pytest.approx(47.518224, abs=1e-6)
    assert lla[:, 1].min() == pytest.approx(-121.807286, abs=1e-6) and lla[:, 1].max() == pytest.approx(-121.805195, abs=1e-6)
    assert forest.origin.ground_amsl_m == 126.9 and forest.epsilon == 2.77
    assert forest.origin.ground_amsl_m + forest.z_top == pytest.approx(156.8)
    assert 25 <= len(forest.polyhedra) <= 50


def test_same_seed_same_forest_other_seed_other_forest(forest):
    again, other = meadowbrook_map(0), meadowbrook_map(1)
    assert all(np.array_equal(a.bottom, b.bottom) for a, b in zip(forest.polyhedra, again.polyhedra))
    assert not all(np.array_equal(a.bottom, b.bottom) for a, b in zip(forest.polyhedra, other.polyhedra))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_targets_are_clear_of_crowns_and_occlusion_levels_order(seed):
    forest = meadowbrook_map(seed)
    crowns = [Polygon(p.bottom[:, :2]) for p in forest.polyhedra]
    sky = {}
    for t in mb.TARGET_SITES:
        footprint = Polygon([(t.x - 1, t.y - 1), (t.x + 1, t.y - 1), (t.x + 1, t.y + 1), (t.x - 1, t.y + 1)])
        assert not any(c.intersects(footprint) for c in crowns), t.name
        sky[t.name] = sky_view_fraction(forest, t.x, t.y)
    level = {t.name: t.occlusion for t in mb.TARGET_SITES}
    heavy = [v for n, v in sky.items() if level[n] == "heavy"]
    partial = [v for n, v in sky.items() if level[n] == "partial"]
    clear = [v for n, v in sky.items() if level[n] == "none"]
    assert max(heavy) < min(clear) and np.mean(heavy) < np.mean(partial) < np.mean(clear)
    assert min(clear) > 0.45 and max(heavy) < 0.2 < min(partial) and min(heavy) > 0.0


def test_six_flights_of_table_5_3_with_table_5_1_windows():
    s = mb.MEADOWBROOK
    assert [f.label for f in s.flights] == ["46-lawn70", "46-vwsga", "46-vwsga+", "85-lawn70", "85-vwsga", "85-vwsga+"]
    forest = meadowbrook_map(0)
    by = {f.label: f for f in s.flights}
    assert by["46-vwsga+"].constraints(forest).z_max == pytest.approx(195 - 126.9)
    assert by["85-vwsga+"].constraints(forest).z_max == pytest.approx(180 - 126.9)
    assert by["46-vwsga"].constraints(forest).z_max == pytest.approx(245 - 126.9)  # FAA cap as the seed did
    assert by["46-vwsga"].planned_algorithm == "vwsga-capped"
    assert by["85-lawn70"].transect_angle_deg == 48 and by["85-lawn70"].camera == "visual"
    assert len(s.targets) == 8 and {t.occlusion for t in s.targets} == {"none", "partial", "heavy"}


def test_seed_comparison_names_each_groups_winner():
    from scenarios.jobs import FlightOutcome

    facts = {"46-lawn70": 3000, "46-vwsga": 2000, "46-vwsga+": 2500, "85-lawn70": 1000, "85-vwsga": 1500,
             "85-vwsga+": 1400}
    outcomes = [FlightOutcome(label, 0, "", "completed", "", "", facts={"distance_m": d}) for label, d in facts.items()]
    text = mb.seed_comparison(mb.MEADOWBROOK, outcomes)
    assert "46° distance      ours: vwsga-capped (2000 m), seed: vwsga+ (1720 m)  -> differs" in text
    assert "85° distance      ours: lawn70 (1000 m), seed: vwsga+ (1261 m)  -> differs" in text
    assert "time" not in text  # no time facts, no time line


def test_a_failed_flight_is_not_ranked_and_the_differences_come_from_the_run():
    """Issue 24.1-2: a flight that failed mid-air (short distance) is named, not ranked;
    the 'ours vs seed' figures are this run's, and the reasons state no figure."""
    from scenarios.jobs import FlightOutcome

    facts = {"46-lawn70": (3000, 900), "46-vwsga": (2000, 700), "46-vwsga+": (2500, 650),
             "85-lawn70": (1000, 400), "85-vwsga": (1500, 500), "85-vwsga+": (260, 108)}
    outcomes = [FlightOutcome(label, 0, "", "failed" if label == "85-vwsga+" else "completed",
                              "no telemetry for 0.2 s" if label == "85-vwsga+" else "", "",
                              facts={"distance_m": d, "time_s": t}) for label, (d, t) in facts.items()]
    text = mb.seed_comparison(mb.MEADOWBROOK, outcomes)
    assert "85° distance      ours: lawn70 (1000 m), seed: vwsga+ (1261 m)  -> differs (of 2 of 3 flights)" in text
    assert "260" not in text and "85-vwsga+: FAILED: no telemetry for 0.2 s — not ranked" in text
    why = mb.differences(mb.MEADOWBROOK, outcomes)
    assert "46° vwsga-capped distance 2000 m vs 2141 m (-7 %), time 11:40 vs 12:31" in why
    assert "85° vwsga+" not in why   # the failed flight has no 'ours vs seed' line
    assert "Coverage the plans promised" not in why   # no coverage facts, no such lines
    outcomes[0] = dataclasses.replace(outcomes[0], facts={**outcomes[0].facts, "coverage_coverable_pct": 100.0,
                                                          "coverage_rule": "seed", "coverage_as_flown_pct": 91.25})
    assert "  46-lawn70    planned 100.0 % (seed rule), as flown 91.2 %" in mb.differences(mb.MEADOWBROOK, outcomes)
    import re
    # Numbers in the reasons are names (tables, PX4, a citation) or the seed's own facts, never the run's.
    left = re.sub(r"Table 5\.\d|Eq\. 4\.1|PX4|al\. 2018|multiples of 10 %|lists\s+8 targets", "", mb.REASONS)
    assert not re.search(r"\d", left)


def test_demo_and_run_plan_every_flight_to_the_rule_asked():
    from flighttest.cli import build_parser

    assert {f.rule for f in mb.MEADOWBROOK.flights} == {"robust"}   # issue 22: plans that hold as flown
    # the viewpoint plans go as sorties where one battery is not enough (the lawnmowers never need it)
    assert {f.label: f.sorties for f in mb.MEADOWBROOK.flights} == {
        "46-lawn70": None, "46-vwsga": "auto", "46-vwsga+": "auto", "85-lawn70": None, "85-vwsga": "auto",
        "85-vwsga+": "auto"}
    args = build_parser().parse_args(["demo", "--rule", "seed"])
    seed = mb.MEADOWBROOK.with_options(rule=args.rule)   # the seed's own missions, Eq. 4.1
    assert {f.rule for f in seed.flights} == {"seed"}
    assert [f.label for f in seed.flights] == [f.label for f in mb.MEADOWBROOK.flights]
    assert build_parser().parse_args(["run", "smoke"]).rule is None   # each flight's own
