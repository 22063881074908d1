"""Planning to the robust rule (issue 22): optimal's cover and bound on the rule, the
VWSGA family's repair, not-coverable elements by name, coverage on the coordinates as
written, and the rule named in the outputs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.algorithms import plan_viewpoints
from planner.constraints import Constraints
from planner.coverage import plan_coverage
from planner.mapfile import load_map
from planner.missionbuild import LATLON_QUANTUM_DEG, written_points
from planner.pipeline import plan_mission
from planner.visibility import ROBUST, SEED

MAP = load_map(Path(__file__).parent / "data" / "two_blocks_map.json")
C = Constraints(alpha_deg=70.0, z_min=14.0, z_max=18.0)


@pytest.fixture(scope="module")
def optimal():
    return plan_mission(MAP, C, "optimal", rule=ROBUST)


def test_optimal_covers_the_coverable_robustly_within_its_bound(optimal):
    v = optimal.stats["visibility"]
    assert v["rule"]["name"] == "robust" and v["rule"]["position_tolerance_m"] == 2.0
    assert v["coverable_percent"] == pytest.approx(100.0)
    assert optimal.coverage.percent == pytest.approx(100.0)   # and Eq. 4.1 as the seed counts it stays whole
    vs = optimal.viewpoints.stats
    assert vs["rule"]["name"] == "robust" and vs["surface_samples"] > 100
    assert vs["bound"] > 0 and vs["objective"] <= 1.3 * vs["bound"]
    # the .plan names the rule it was planned to and measured by
    assert optimal.mission.meta["visibility"]["rule"]["name"] == "robust"
    # robust costs viewpoints: the seed's cover of the same map is smaller
    seed = plan_viewpoints("optimal", MAP, C, rule=SEED)
    assert len(seed.points) < len(optimal.viewpoints.points)


def test_vwsga_repair_adds_viewpoints_for_what_its_vertices_miss():
    seed = plan_viewpoints("vwsga+", MAP, C, rule=SEED)
    repaired = plan_viewpoints("vwsga+", MAP, C, rule=ROBUST)
    added = repaired.stats["repair_added"]
    assert added > 0 and len(repaired.points) == len(seed.points) + added
    np.testing.assert_array_equal(repaired.points[:len(seed.points)], seed.points)   # the seed's construction kept
    before = plan_coverage(MAP, seed, C.alpha_deg, rule=ROBUST)
    after = plan_coverage(MAP, repaired, C.alpha_deg, rule=ROBUST)
    blind = set(repaired.stats["not_coverable"])
    assert after.percent > before.percent
    assert set(after.missed) <= blind   # whatever it still misses is listed as not coverable


def test_coverage_is_that_of_the_coordinates_as_written(optimal):
    mission = optimal.mission
    written = written_points(mission, MAP.origin)
    local = np.array([[w.x, w.y, w.z] for w in mission.waypoints])
    moved = np.abs(written - local)
    assert moved[:, :2].max() < 2 * LATLON_QUANTUM_DEG * 111_320 and moved[:, 2].max() < 1e-3
    assert optimal.viewpoints.stats["export_repair_added"] >= 0
    again = plan_coverage(MAP, optimal.viewpoints, C.alpha_deg, points=written)
    assert again.percent == pytest.approx(optimal.coverage.percent)


def test_coverage_command_refuses_bad_input_by_name(tmp_path, capsys):
    from flighttest.cli import main

    the_map = str(Path(__file__).parent / "data" / "two_blocks_map.json")
    assert main(["coverage", the_map, "--map", the_map]) == 2
    assert "not a plan or a recording" in capsys.readouterr().err
    plan = tmp_path / "p.plan"
    assert main(["plan", the_map, "--algorithm", "lawn30", "--alpha", "70", "--z-min", "14", "--z-max", "18",
                 "--rule", "robust", "--out", str(plan)]) == 0
    assert "coverage (robust rule" in capsys.readouterr().out   # the rule is named in plan's output
    assert main(["coverage", str(plan), "--map", the_map, "--jitter", "-1"]) == 2
    assert "--jitter" in capsys.readouterr().err
    assert main(["plan", the_map, "--algorithm", "lawn30", "--alpha", "70", "--z-min", "14", "--z-max", "18",
                 "--rule", "robust", "--out", str(plan), "--position-tolerance", "nan"]) == 2
    assert "--position-tolerance" in capsys.readouterr().err
