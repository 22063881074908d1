"""Planning to the robust rule (issue 22): optimal's cover and bound on the rule, the
VWSGA family's repair, not-coverable elements by name, coverage on the coordinates as
written, and the rule named in the outputs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.constraints import Constraints
from planner.coverage.coverage import plan_coverage
from planner.coverage.visibility import ROBUST, SEED
from planner.maps.mapfile import load_map
from planner.mission.missionbuild import LATLON_QUANTUM_DEG, written_points
from planner.pipeline import plan_mission
from planner.viewpoints.algorithms import plan_viewpoints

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


def test_chunked_lazy_and_pairwise_casting_agree_with_point_pairs():
    """rule_pairs in small chunks, rule_seen (lazy) and pair_mask (given pairs) answer as
    one call of point_pairs does, under both rules."""
    from planner.coverage.surface_cover import _sample_own, surface_samples
    from planner.coverage.visibility import rule_pairs, rule_seen

    samples = surface_samples(MAP, 2.0)
    xyz, own = np.ascontiguousarray(samples.xyz), _sample_own(MAP, samples)
    g = np.arange(2.0, 40.0, 6.0)
    views = np.array([[x, y, z] for x in g for y in g for z in (14.0, 18.0)])
    for rule in (SEED, ROBUST):
        rows, cols = rule.point_pairs(MAP, views, xyz, C.tan_half, own, samples.normal)
        want = set(zip(rows.tolist(), cols.tolist()))
        assert len(want) > 100
        r2, c2 = rule_pairs(rule, MAP, views, xyz, C.tan_half, own, samples.normal, budget=500)
        assert set(zip(r2.tolist(), c2.tolist())) == want
        seen = rule_seen(rule, MAP, views, xyz, C.tan_half, own, samples.normal, budget=500)
        assert set(np.flatnonzero(seen).tolist()) == set(cols.tolist())
        every_r, every_c = np.divmod(np.arange(len(views) * len(xyz)), len(xyz))
        mask = rule.pair_mask(MAP, views, xyz, every_r, every_c, C.tan_half, own, samples.normal)
        assert set(zip(every_r[mask].tolist(), every_c[mask].tolist())) == want


def test_lazy_cover_covers_what_any_candidate_sees():
    import scipy.sparse as sp

    from planner.viewpoints.cover_repair import lazy_cover

    rng = np.random.default_rng(3)
    truth = sp.csc_matrix((rng.random((300, 80)) < 0.03).astype(float))
    known = sp.csc_matrix(truth.multiply(rng.random((300, 80)) < 0.3))   # part of what each sees

    def columns(idx, live):
        return sp.csc_matrix(truth[:, idx].multiply(live[:, None].astype(float)))

    def bound(idx, live):
        return np.asarray(truth[:, idx].T @ live.astype(float)).ravel() + 1   # an upper bound, not exact

    a, chosen = lazy_cover(known, columns, bound, cast=np.ones(300, bool), alive=np.ones(300, bool), batch=7)
    seeable = np.diff(truth.tocsr().indptr) > 0
    got = np.asarray(truth[:, chosen].sum(axis=1)).ravel() > 0
    np.testing.assert_array_equal(got, seeable)
    assert set(np.flatnonzero(np.diff(a.tocsr().indptr) > 0).tolist()) == set(np.flatnonzero(seeable).tolist())
