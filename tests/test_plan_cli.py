"""`flighttest plan` as users run it: a subprocess on a generated map, and bad input
that exits 2 with a message (never a traceback)."""
import dataclasses
import json
import subprocess
import sys

import pytest

from flighttest.cli import main
from planner.mission.missionfile import read_plan, read_wpl

CONSTRAINTS = ["--alpha", "40", "--z-min", "30", "--z-max", "40"]


def run(*args):
    return subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", *args],
                          capture_output=True, text=True, timeout=120)


def test_plan_generated_map_writes_files_and_prints_summary(tmp_path):
    out, wpl, saved = tmp_path / "m.plan", tmp_path / "m.waypoints", tmp_path / "map.json"
    # the seed's rule: this is about the files and the table (robust VWSGA+ is tests/test_robust_planning.py's)
    proc = run("--generate", "montecarlo:5", "--save-map", str(saved), "--algorithm", "vwsga+", *CONSTRAINTS,
               "--launch=-5,3", "--out", str(out), "--wpl", str(wpl), "--rule", "seed")
    assert proc.returncode == 0, proc.stderr
    mission = read_plan(out)
    assert mission.algorithm == "VWSGA+" and mission.meta["launch_xy"] == [-5.0, 3.0]
    assert read_wpl(wpl).n == mission.n
    assert saved.exists()
    text = proc.stdout
    assert "coverage (Eq. 4.1, seed rule): 100.00 %" in text
    assert f"waypoints: {mission.n}, then rtl" in text
    assert "m AGL" in text and "m AMSL" in text and "route length:" in text
    assert "viewpoint counts by method:" in text
    assert "clearance: min " in text and "margin 3 m" in text
    assert mission.meta["clearance"]["min_m"] >= 3.0 and mission.meta["constraints"]["clearance"] == 3.0
    # every waypoint is a table row
    assert sum(1 for line in text.splitlines() if line.strip().split(" ")[0].isdigit()) == mission.n

    # the saved map plans again from the file, as machine-readable JSON
    proc = run(str(saved), "--algorithm", "lawn70", *CONSTRAINTS, "--transect-angle", "48",
               "--out", str(tmp_path / "l.plan"), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["algorithm"] == "LAWN70" and summary["solver"] == "transects"
    assert summary["altitude_agl_m"] == {"min": 30.0, "max": 30.0}
    assert len(summary["waypoints"]) == read_plan(tmp_path / "l.plan").n
    assert summary["clearance"]["margin_m"] == 3.0 and summary["clearance"]["min_m"] >= 3.0
    assert 0 < summary["coverage"]["percent"] < 100


def test_help_explains_every_option():
    proc = run("--help")
    assert proc.returncode == 0
    for option in ("--algorithm", "--alpha", "--z-min", "--z-max", "--z-sm", "--epsilon", "--ceiling", "--solver",
                   "--launch", "--overlap", "--transect-angle", "--speed", "--out", "--wpl", "--generate",
                   "--save-map", "--json", "--end", "--top-faces", "--clearance"):
        assert option in proc.stdout
    assert "above ground" in proc.stdout


def test_bad_map_file_exits_2_via_subprocess(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"version": 1, "origin": {"lat_deg": 47, "lon_deg": -121, "ground_amsl_m": 100}, '
                   '"boundary": [[0, 0], [40, 0], [40, 40], [0, 40]], '
                   '"polyhedra": [{"name": "oak", "bottom": [[5, 5, 0], [9, 5, 0], [9, 9, 0]], "top": [[6, 6, 9]]}]}')
    proc = run(str(bad), "--algorithm", "vwsga", *CONSTRAINTS, "--out", str(tmp_path / "x.plan"))
    assert proc.returncode == 2
    assert "flighttest plan: error:" in proc.stderr and str(bad) in proc.stderr
    assert "polyhedron 0 ('oak')" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.plan").exists()


@pytest.mark.parametrize("args, fragment", [
    (["MISSING.json", "--algorithm", "vwsga", *CONSTRAINTS], "cannot read map file"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", "--alpha", "40", "--z-min", "30", "--z-max", "30"],
     "z_max (30.0 m) must be greater than z_min"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga+", "--alpha", "40", "--z-min", "10", "--z-max", "20"],
     "d_hat"),
    (["--generate", "montecarlo:3", "--algorithm", "vwsga", *CONSTRAINTS, "--ceiling", "50"],
     "exceeds the ceiling of 50 m AGL"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", "--alpha", "190", "--z-min", "30", "--z-max", "40"],
     "alpha_deg"),
    (["--generate", "montecarlo:1", "--algorithm", "lawn30", *CONSTRAINTS, "--overlap", "1.2"], "overlap"),
    (["--generate", "montecarlo:1", "--algorithm", "lawn30", *CONSTRAINTS, "--speed", "0"], "cruise speed"),
    (["--generate", "forest:1", "--algorithm", "vwsga", *CONSTRAINTS], "montecarlo:SEED"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", *CONSTRAINTS, "--launch", "3"], "X,Y"),
    (["--generate", "montecarlo:1", "--algorithm", "dijkstra", *CONSTRAINTS], "invalid choice"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", *CONSTRAINTS, "--clearance", "-1"], "clearance"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", *CONSTRAINTS, "--launch=10.6,30"],
     "launch point (10.60, 30.00) is inside polyhedron 0 ('P0')"),
    (["--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46", "--z-min", "10", "--z-max", "40",
      "--ceiling", "25"], "above the ceiling (25 m AGL)"),
    (["--generate", "montecarlo:1", "--algorithm", "vwsga", *CONSTRAINTS, "--launch=5e9,0"], "--launch=5e+09,0"),
])
def test_bad_input_exits_2_with_message(tmp_path, capsys, monkeypatch, args, fragment):
    monkeypatch.chdir(tmp_path)
    argv = ["plan", *args, "--out", str(tmp_path / "x.plan")]
    if fragment in ("montecarlo:SEED", "X,Y", "invalid choice"):   # rejected by argparse itself
        with pytest.raises(SystemExit) as info:
            main(argv)
        code = info.value.code
    else:
        code = main(argv)
    assert code == 2
    err = capsys.readouterr().err
    assert "flighttest plan: error:" in err and fragment in err
    assert not (tmp_path / "x.plan").exists()


def test_plan_figure_draws_the_plan_before_it_flies(tmp_path):
    import matplotlib.image
    from flighttest.cli import main
    png = tmp_path / "plan.png"
    assert main(["plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
                 "--z-max", "40", "--launch=-2,-2", "--out", str(tmp_path / "p.plan"), "--figure", str(png)]) == 0
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 500 and image.shape[1] > 1200
    assert image[..., :3].std() > 0.1          # drawn, not blank


def test_an_unwritable_figure_or_report_folder_is_bad_input_not_an_internal_error(tmp_path, capsys):
    from flighttest.cli import main
    from flight_fixtures import small_study
    assert main(["plan", "--generate", "montecarlo:3", "--algorithm", "lawn30", "--alpha", "46", "--z-min", "30",
                 "--z-max", "40", "--launch=-2,-2", "--out", str(tmp_path / "p.plan"),
                 "--figure", "/proc/no-such-dir/plan.png"]) == 2
    assert "--figure /proc/no-such-dir/plan.png: cannot write" in capsys.readouterr().err
    flights = small_study(tmp_path)
    assert main(["report", str(flights[0]), "--out", "/proc/no-such-dir", "--html"]) == 2
    assert "report: error: --out /proc/no-such-dir: cannot write" in capsys.readouterr().err


def test_the_parsers_plain_choices_and_defaults_are_the_owning_modules():
    """flighttest.cli.plan spells its choices and defaults out so that `--help` imports no
    planner; each must be what the module that owns it says."""
    from flighttest.cli import plan as plan_cli
    from planner.coverage.dense_coverage import DEFAULT_SPACING_M
    from planner.operations.sorties import DEFAULT_RESERVE, SOLVERS as SORTIE_SOLVERS
    from planner.route.route import SOLVERS
    from planner.viewpoints.algorithms import NAMES
    from planner.viewpoints.lawnmower import LAWN_OVERLAPS
    from planner.viewpoints.optimal import DEFAULT_TIME_LIMIT_S

    assert plan_cli.ALGORITHMS == NAMES and plan_cli.LAWNMOWERS == tuple(LAWN_OVERLAPS)
    assert plan_cli.SOLVERS == SOLVERS and plan_cli.SORTIE_SOLVERS == SORTIE_SOLVERS
    assert (plan_cli.DEFAULT_SPACING_M, plan_cli.DEFAULT_TIME_LIMIT_S, plan_cli.DEFAULT_RESERVE) == (
        DEFAULT_SPACING_M, DEFAULT_TIME_LIMIT_S, DEFAULT_RESERVE)


def test_plan_predicts_the_flight_and_says_when_it_needs_sorties(tmp_path, capsys):
    """The prediction is the sorties' own model on the mission as written: a small plan
    lands above the reserve; a plan whose battery would not last is told to fly as sorties."""
    from planner.operations.budget import FlightModel
    from planner.vehicle.vehicle import VEHICLES

    out = tmp_path / "m.plan"
    base = ["plan", "--generate", "montecarlo:1", "--alpha", "40", "--z-min", "25", "--z-max", "30",
            "--launch=-2,-2", "--out", str(out)]
    assert main([*base, "--algorithm", "optimal", "--json"]) == 0
    predicted = json.loads(capsys.readouterr().out)["predicted"]
    model = FlightModel(VEHICLES["mavic2-ea"], 5.0, 5.0, 0.25)
    cost = model.mission(read_plan(out))
    assert predicted["time_s"] == pytest.approx(cost.time_s) and predicted["vehicle"] == "mavic2-ea"
    assert predicted["fits_one_battery"] and predicted["battery_at_landing"] == pytest.approx(model.battery_after(cost))
    # VWSGA+'s 330 stops on the same map, landed below it, with a half-battery reserve
    assert main([*base, "--algorithm", "vwsga+", "--end", "land", "--vehicle", "generic-quad", "--reserve", "0.5"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("predicted flight"))
    assert line.startswith("predicted flight (generic-quad's energy model): ")
    assert "of the battery, more than the 50% above the 50% reserve: fly it as sorties (--sorties auto)" in line
    mission = read_plan(out)
    model = FlightModel(VEHICLES["generic-quad"], 5.0, 5.0, 0.5)
    # the landing below the last waypoint instead of an RTL
    rtl = model.mission(dataclasses.replace(mission, end="rtl"))
    back = model.inbound(model.mission_points(mission)[-1], model.mission_home(mission))
    assert mission.end == "land" and model.mission(mission).time_s == pytest.approx(
        rtl.time_s - back.time_s + model.landing(mission.waypoints[-1].z).time_s)


def test_a_speed_the_vehicle_cannot_fly_plans_without_a_prediction(tmp_path, capsys):
    assert main(["plan", "--generate", "montecarlo:1", "--algorithm", "lawn30", "--alpha", "40", "--z-min", "25",
                 "--z-max", "30", "--out", str(tmp_path / "m.plan"), "--speed", "29"]) == 0
    assert ("predicted flight: none for the mavic2-ea (cruise_ms must be within 0.5..20 m/s (the mavic2-ea's limit), "
            "got 29.0; see --vehicle)") in capsys.readouterr().out


def test_algorithm_names_are_taken_as_the_outputs_spell_them(tmp_path):
    """Issue 24.8: every output spells it VWSGA+; the option takes it so."""
    from flighttest.cli import main

    assert main(["plan", "--generate", "montecarlo:2", "--algorithm", "VWSGA+", "--alpha", "46", "--z-min", "25",
                 "--z-max", "40", "--out", str(tmp_path / "m.plan")]) == 0
    assert json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
