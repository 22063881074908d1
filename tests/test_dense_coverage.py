"""Dense coverage (planner/coverage/dense_coverage.py): seen shares of side-face area and open
ground, checked against geometry worked out by hand and against real plans."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from flighttest.cli import main as cli_main
from planner.constraints import Constraints
from planner.coverage.dense_coverage import (dense_coverage, ground_samples, plan_dense_coverage, seen_by_any,
                                             side_samples)
from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyError, ProxyMap
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map
from planner.pipeline import plan_mission
from planner.viewpoints.lawnmower import plan_lawnmower

SEC42 = Constraints(alpha_deg=40.0, z_min=25.0, z_max=30.0, z_sm=0.5, ceiling_agl=math.inf)


def frustum(x0, y0, x1, y1, height, inset=0.0, name="") -> Polyhedron:
    bottom = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    top = np.array([[x0 + inset, y0 + inset, height], [x1 - inset, y0 + inset, height],
                    [x1 - inset, y1 - inset, height], [x0 + inset, y1 - inset, height]], float)
    return Polyhedron(bottom, top, name)


def area(*polyhedra: Polyhedron, half: float = 20.0) -> ProxyMap:
    square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]], float)
    return ProxyMap(square, tuple(polyhedra), GeoOrigin(47.0, -122.0, 100.0))


def in_cone(view, xyz, alpha_deg):
    reach = np.hypot(*(xyz[:, :2] - view[:2]).T)
    return reach <= (view[2] - xyz[:, 2]) * math.tan(math.radians(alpha_deg) / 2)


def test_side_samples_cover_each_face_area_exactly():
    tree = frustum(-5, -5, 5, 5, 10, inset=2)
    s = side_samples(area(tree), 0.5)
    slant = math.hypot(10, 2)
    assert s.area.sum() == pytest.approx(4 * (10 + 6) / 2 * slant)  # four trapezoids
    assert np.allclose(np.linalg.norm(s.normal, axis=1), 1)
    # Normals point out of the solid: away from its axis, and up on a tapering face.
    assert np.all(np.einsum("ij,ij->i", s.normal[:, :2], s.xyz[:, :2]) > 0)
    assert np.all(s.normal[:, 2] > 0)


def test_one_viewpoint_over_a_lone_frustum_sees_all_four_faces_in_part_and_the_ground_around():
    # From above the centre every tapering face is in front of the camera; the narrow cone
    # (radius 6 m at the ground, 4 m at the top) reaches the middle of each face, not its corners.
    alpha = 2 * math.degrees(math.atan(0.2))
    view = np.array([[0.0, 0.0, 30.0]])
    proxy = area(frustum(-5, -5, 5, 5, 10, inset=2))
    side = side_samples(proxy, 0.5)
    seen = seen_by_any(proxy, view, side, alpha)
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
        face = np.sign(np.round(side.normal[:, axis], 6)) == sign
        assert 0 < seen[face].mean() < 1
    # Nothing hides this convex solid from above: seen exactly where the cone reaches.
    assert np.array_equal(seen, in_cone(view[0], side.xyz, alpha))
    ground = ground_samples(proxy, 0.5)
    ground_seen = seen_by_any(proxy, view, ground, alpha)
    assert np.array_equal(ground_seen, in_cone(view[0], ground.xyz, alpha))
    assert ground_seen.sum() > 0
    report = dense_coverage(proxy, view, alpha)
    assert 0 < report.side_fraction < 1 and 0 < report.ground_fraction < 1
    assert report.per_polyhedron == (pytest.approx(report.side_fraction),)


def test_an_occluder_hides_the_part_of_a_face_behind_it():
    # The camera at (0, 0, 12) faces the west wall (x = 10) of `target`; the tall wall
    # `screen` at x 5..6 spans y 0..3 and so, by similar triangles, hides exactly y > 0.
    target = frustum(10, -2, 12, 2, 10, name="target")
    screen = frustum(5, 0, 6, 3, 20, name="screen")
    proxy = area(target, screen)
    view = np.array([[0.0, 0.0, 12.0]])
    side = side_samples(proxy, 0.5)
    seen = seen_by_any(proxy, view, side, 170.0)
    west = (side.polyhedron == 0) & (np.round(side.normal[:, 0], 6) == -1)
    assert west.sum() > 0
    assert np.array_equal(seen[west], side.xyz[west, 1] < 0)
    assert not seen[(side.polyhedron == 0) & ~west].any()  # its other faces turn away from the camera
    alone = dense_coverage(area(target), view, 170.0).per_polyhedron[0]
    hidden = dense_coverage(proxy, view, 170.0).per_polyhedron[0]
    assert 0 < hidden < alone
    assert hidden == pytest.approx(alone / 2)


def test_vwsga_plus_at_full_eq41_coverage_reports_its_dense_figures():
    proxy = monte_carlo_map(4101)
    result = plan_mission(proxy, SEC42, "vwsga+", launch_xy=CLEAR_LAUNCH_XY)
    assert result.coverage.percent == 100.0
    dense = result.dense
    assert dense.spacing_m == 0.5 and dense.side_points > 1000 and dense.ground_points > 1000
    assert 0 < dense.side_fraction <= 1 and 0 < dense.ground_fraction <= 1
    assert len(dense.per_polyhedron) == len(proxy.polyhedra)
    assert result.stats["dense_coverage"]["side_fraction"] == dense.side_fraction
    assert result.mission.meta["dense_coverage"]["side_percent"] == pytest.approx(100 * dense.side_fraction)


def test_flighttest_plan_prints_dense_coverage_beside_eq41(tmp_path, capsys):
    args = ["plan", "--generate", "montecarlo:4101", "--algorithm", "lawn30", "--alpha", "40", "--z-min", "25",
            "--z-max", "30", "--ceiling", "inf", "--launch=-2,-2", "--out", str(tmp_path / "m.plan")]
    assert cli_main(args + ["--dense-spacing", "1"]) == 0
    text = capsys.readouterr().out
    assert "coverage (Eq. 4.1, seed rule):" in text and "coverage (sampled every 1 m): side-face area" in text
    assert cli_main(args + ["--json"]) == 0
    summary = json.loads(capsys.readouterr().out)["dense_coverage"]
    assert summary["spacing_m"] == 0.5 and 0 < summary["side_percent"] < 100
    assert len(summary["per_polyhedron"]) == len(monte_carlo_map(4101).polyhedra)
    assert cli_main(args + ["--dense-spacing", "-1"]) == 2
    assert "--dense-spacing must be a positive number" in capsys.readouterr().err


def test_a_sparse_plan_scores_lower_densely():
    proxy = monte_carlo_map(4102)
    full = plan_mission(proxy, SEC42, "vwsga+", launch_xy=CLEAR_LAUNCH_XY).viewpoints
    sparse = dataclasses.replace(full, points=full.points[:5])
    whole, few = plan_dense_coverage(proxy, full, SEC42.alpha_deg), plan_dense_coverage(proxy, sparse, SEC42.alpha_deg)
    assert few.side_fraction < whole.side_fraction
    assert few.ground_fraction < whole.ground_fraction


def test_halving_the_spacing_changes_the_fractions_little():
    proxy = monte_carlo_map(4103)
    plan = plan_lawnmower(proxy, SEC42, angle_deg=0.0, overlap=0.3, altitude=SEC42.z_min)
    coarse = plan_dense_coverage(proxy, plan, SEC42.alpha_deg, spacing_m=0.5)
    fine = plan_dense_coverage(proxy, plan, SEC42.alpha_deg, spacing_m=0.25)
    assert fine.side_points > 3 * coarse.side_points
    assert 0 < coarse.side_fraction < 1
    assert fine.side_fraction == pytest.approx(coarse.side_fraction, abs=0.02)
    assert fine.ground_fraction == pytest.approx(coarse.ground_fraction, abs=0.01)


@pytest.mark.parametrize("spacing", [0.0, -0.5, math.nan, math.inf])
def test_bad_spacing_is_refused_by_name(spacing):
    with pytest.raises(ProxyError, match="dense coverage spacing"):
        dense_coverage(area(), np.array([[0.0, 0.0, 30.0]]), 40.0, spacing_m=spacing)


def test_table41_reads_dense_coverage_from_the_recorded_mission(tmp_path):
    from flight_fixtures import mission_recording
    from scenarios.jobs import FlightOutcome
    from scenarios.table41 import TABLE41, aggregate, format_table41

    planned = plan_mission(monte_carlo_map(2), Constraints(40.0, 25.0, 35.0), "lawn30", launch_xy=TABLE41.launch_xy)
    path = mission_recording(tmp_path / "f.mcap", planned.mission)
    outcomes = [FlightOutcome("lawn30", 0, "lawn30", "completed", "", "summarising", mcap_path=path,
                              facts={"coverage_pct": planned.coverage.percent})]
    row = next(r for r in aggregate(outcomes, TABLE41) if r["section"] == "all" and r["algorithm"] == "lawn30")
    assert row["side_area_pct"] == (pytest.approx(100 * planned.dense.side_fraction), 0.0)
    assert row["ground_pct"] == (pytest.approx(100 * planned.dense.ground_fraction), 0.0)
    text = format_table41(aggregate(outcomes, TABLE41))
    assert "side area (%)" in text and f"{100 * planned.dense.side_fraction:.2f} ± 0.00" in text


def test_a_spacing_that_would_take_too_many_samples_widens(monkeypatch):
    import planner.coverage.dense_coverage as dc

    monkeypatch.setattr(dc, "MAX_SAMPLES", 10_000)
    proxy = monte_carlo_map(4101)
    report = dense_coverage(proxy, np.array([[20.0, 20.0, 60.0]]), 60.0, spacing_m=0.1)
    assert report.spacing_m > 0.1
    assert report.side_points + report.ground_points <= 12_000  # about the cap: faces round their grids up
    assert 0 < report.ground_fraction <= 1
