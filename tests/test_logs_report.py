"""Table 5.3-shaped report, per-target table, plots and the `report` subcommand, on a
small study of four real MCAP flights (two per FOV group)."""
import csv
import json

import numpy as np
import pytest

from flight_fixtures import small_study
from flighttest.cli import main
from logs.report import ROWS, TABLE_5_3, format_table, format_targets, summarize, table_rows, write_report

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return small_study(tmp_path_factory.mktemp("study"))


@pytest.fixture(scope="module")
def summaries(study):
    return [summarize(p) for p in study]


def _row(rows, key):
    return next(r for r in rows if r["key"] == key)


def test_summary_uses_the_files_map_targets_and_camera(summaries):
    lawn46 = summaries[0]
    assert lawn46.camera.fov_deg == 46 and lawn46.proxy is not None and len(lawn46.dri) == 2
    assert lawn46.metrics.distance_m == pytest.approx(180.0, abs=0.05)
    assert lawn46.metrics.mission_time_s == pytest.approx(40 / 3 * 2 + 25, abs=0.01)
    assert len(lawn46.planned) == 2 and lawn46.planned[1] == pytest.approx((0, 0, 40), abs=0.01)
    a, g = lawn46.dri
    assert (a.dri_class, g.dri_class) == ("detectable", "undetectable")  # G is under the tree
    assert summaries[1].dri[0].dri_class == "recognizable"  # 30 m: 25 px
    assert summaries[1].dri_pct("detectable") == 50 and summaries[1].dri_pct("recognizable") == 50
    assert summaries[0].warnings == ()


def test_table_groups_by_fov_and_marks_best_in_class(summaries):
    rows = table_rows(summaries)
    dist = _row(rows, "distance_m")["cells"]
    assert [c["column"] for c in dist] == ["46/lawn", "46/vwsga+", "85/lawn", "85/vwsga+"]
    assert [c["best"] for c in dist] == [False, True, False, True]
    assert dist[0]["text"] == "180" and dist[1]["text"] == "160"
    assert _row(rows, "mission_time_s")["cells"][1]["text"] == "0:45"
    recog = _row(rows, "recognizable_pct")["cells"]
    assert [c["best"] for c in recog] == [False, True, False, False]  # 85°: a tie is no best
    assert not any(c["best"] for c in _row(rows, "avg_speed_ms")["cells"])  # not a goal
    text = format_table(summaries, TABLE_5_3)
    assert text.index("46° FOV") < text.index("85° FOV")
    assert "160* (1720)" in text and "0:45* (10:59)" in text
    targets = format_targets(summaries)
    assert "25x25 R" in targets and "0x0 -" in targets and "109x109 I" in targets


def test_write_report_files(summaries, tmp_path):
    paths = write_report(summaries, tmp_path, seed_reference=TABLE_5_3)
    with paths["table.csv"].open() as f:
        records = list(csv.DictReader(f))
    assert len(records) == (len(ROWS) + 1) * 4   # the status row first
    assert {r["completed"] for r in records} == {"True"}
    best = [r for r in records if r["measure"] == "distance_m" and r["best"] == "True"]
    assert {r["flight"] for r in best} == {"vwsga+"} and len(best) == 2
    doc = json.loads(paths["table.json"].read_text())
    seed = _row(doc["rows"], "distance_m")["cells"][1]["seed"]
    assert seed == 1720
    assert doc["flights"][0]["targets"][1]["dri_class"] == "undetectable"
    assert "G" in paths["targets.csv"].read_text()
    plots = [n for n in paths if n.endswith(".png")]
    assert sorted(plots) == sorted(f"{kind}_{fov}deg.png" for kind in ("altitude", "distance", "battery", "map")
                                   for fov in (46, 85))
    for name in plots:
        data = paths[name].read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000


def test_report_command(study, tmp_path, capsys):
    assert main(["report", *map(str, study), "--out", str(tmp_path / "r"), "--seed-reference",
                 "--ceiling-amsl", "160"]) == 0
    out = capsys.readouterr().out
    assert "distance (m)" in out and "identifiable (%)" in out and "(1720)" in out
    assert (tmp_path / "r" / "table.txt").read_text().startswith(out.splitlines()[0].rstrip()[:10])


def test_report_command_bad_input_is_a_message_not_a_traceback(study, tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_text("not mcap")
    assert main(["report", str(junk), "--out", str(tmp_path / "x")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    half = tmp_path / "half.mcap"
    data = study[0].read_bytes()
    half.write_bytes(data[: len(data) // 2])
    assert main(["report", str(half), "--out", str(tmp_path / "y")]) == 0
    captured = capsys.readouterr()
    assert "truncated" in captured.err and "distance (m)" in captured.out
    bad_targets = tmp_path / "t.json"
    bad_targets.write_text('[{"name": "A", "x": 0}]')
    assert main(["report", str(study[0]), "--targets", str(bad_targets), "--out", str(tmp_path / "z")]) == 2
    assert "field 'y' is missing" in capsys.readouterr().err


def test_battery_in_whole_percent_is_drawn_through_the_middle_of_each_step():
    import numpy as np
    from logs.plots import smooth_levels
    t = np.arange(0.0, 10.0)
    pct = np.array([100, 100, 100, 99, 99, 99, 98, 98, 98, 98], dtype=float)
    st, sp = smooth_levels(t, pct)
    assert list(sp) == [100.0, 99.5, 98.5, 98.0] and list(st) == [0.0, 2.5, 5.5, 9.0]
    assert np.all(np.diff(sp) <= 0)


def test_flights_without_camera_or_targets_say_which_is_missing(tmp_path):
    """No camera: plots named plainly (altitude.png) and the DRI line names the flights
    without a camera; a camera but no targets is told apart."""
    from flight_fixtures import leg_flight, write_flight

    bare = summarize(write_flight(tmp_path / "bare.mcap", leg_flight(), algorithm="lawn70"))
    camera = {"name": "thermal", "fov_deg": 46.0, "width_px": 640, "height_px": 512}
    seeing = summarize(write_flight(tmp_path / "cam.mcap", leg_flight(), algorithm="vwsga", camera=camera))
    text = format_targets([bare, seeing])
    assert "no camera recorded for lawn70" in text and "no ground targets for vwsga" in text
    paths = write_report([bare], tmp_path / "r")
    assert {"altitude.png", "distance.png", "battery.png", "map.png"} <= set(paths)


def test_figures_drawn_by_the_forked_pool_are_the_ones_drawn_here(summaries, tmp_path):
    from logs.figure_jobs import FigurePool, draw_here, figure_jobs
    for folder in ("here", "pool"):
        (tmp_path / folder).mkdir()
    here = draw_here(figure_jobs(summaries, tmp_path / "here"))
    with FigurePool() as pool:
        forked = pool.draw(figure_jobs(summaries, tmp_path / "pool"))
    assert list(forked) == list(here) and len(here) == 8
    for name in here:
        assert forked[name] == tmp_path / "pool" / name
        assert forked[name].read_bytes() == here[name].read_bytes()


def test_a_figure_the_pool_cannot_write_is_bad_input_not_a_traceback(study, tmp_path, capsys):
    out = tmp_path / "r"
    (out / "map_46deg.png").mkdir(parents=True)   # a folder where the figure goes
    assert main(["report", *map(str, study), "--out", str(out)]) == 2
    assert f"report --out {out}: cannot write" in capsys.readouterr().err


def test_the_altitude_plot_over_a_terrain_shows_the_ground_under_the_track():
    """A track across the valley at 400 m AMSL: the plot fills the terrain under it (from
    400 m at the rims down to 300 m at the floor) and draws the ceiling 122 m above it."""
    from types import SimpleNamespace

    from matplotlib.figure import Figure

    from logs.plots import _terrain_under_tracks
    from test_terrain import valley_map

    terrain = valley_map().terrain
    t = np.linspace(0.0, 100.0, 101)
    xyz = np.column_stack([t, np.full(101, 10.0), np.zeros(101)])    # 1 m/s along the valley's cross-section
    flight = SimpleNamespace(series=SimpleNamespace(t=t, xyz=xyz, takeoff_s=0.0))
    ax = Figure().subplots()
    _terrain_under_tracks(ax, [flight], terrain)
    ceiling = next(line for line in ax.get_lines() if line.get_label().startswith("ceiling"))
    assert ceiling.get_label() == "ceiling 122 m above the terrain"
    assert ceiling.get_ydata().min() == pytest.approx(300.0 + 122.0) and ceiling.get_ydata()[0] == pytest.approx(522.0)
    assert ax.get_ylim()[0] == pytest.approx(290.0)
    assert [c.get_label() for c in ax.collections] == ["terrain under the track"]


def test_a_failed_flight_is_marked_everywhere_and_never_ranked(tmp_path):
    """Issue 24.1: the 46° VWSGA+ flight failed mid-air; its short distance must not be
    'best', and every output says it failed."""
    from logs.html_report import write_html

    (tmp_path / "study").mkdir()
    paths = small_study(tmp_path / "study", failed="vwsgaplus_46.mcap")
    summaries = [summarize(p) for p in paths]
    failed = next(s for s in summaries if s.failed)
    assert failed.label == "vwsga+" and failed.camera.fov_deg == 46 and failed.status == "failed"
    rows = table_rows(summaries)
    dist = _row(rows, "distance_m")["cells"]
    assert [c["best"] for c in dist] == [False, False, False, True]   # at 46° only the lawn completed: no best
    assert [c["text"] for c in _row(rows, "status")["cells"]] == ["completed", "FAILED", "completed", "completed"]
    text = format_table(summaries, TABLE_5_3)
    assert "160* (1720)" not in text and "160 (1720)" in text and "FAILED vwsga+ (vwsgaplus_46.mcap): no telemetry for 0.2 s" in text
    out = write_report(summaries, tmp_path / "report")
    records = list(csv.DictReader(out["table.csv"].open()))
    assert {r["completed"] for r in records if r["flight"] == "vwsga+" and r["group"].startswith("46")} == {"False"}
    doc = json.loads(out["table.json"].read_text())
    assert [f["completed"] for f in doc["flights"]] == [True, False, True, True]
    page = write_html(summaries, tmp_path / "report.html").read_text()
    assert "<span class=badge>FAILED</span>" in page and "no telemetry for 0.2 s" in page


def test_report_of_a_failed_flight_says_so(tmp_path, capsys):
    (tmp_path / "study").mkdir()
    paths = small_study(tmp_path / "study", failed="vwsgaplus_46.mcap")
    assert main(["report", str(paths[1]), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "FAILED" in out.splitlines()[2] and "FAILED vwsga+" in out


def test_report_takes_a_run_folder_and_writes_beside_it_by_default(study, capsys):
    """Issue 24.8: `report RUN_DIR` reports every .mcap in it; without --out the files go
    beside the input."""
    folder = study[0].parent
    assert main(["report", str(folder)]) == 0
    out = capsys.readouterr().out
    written = folder.with_name(folder.name + "-report")
    assert f"to {written}" in out and (written / "table.json").is_file()
    assert len(json.loads((written / "table.json").read_text())["flights"]) == 4
    assert main(["report", str(study[0])]) == 0
    assert (study[0].with_name(study[0].stem + "-report") / "table.txt").is_file()


def test_report_of_an_empty_folder_is_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no recordings (.mcap)" in capsys.readouterr().err


@pytest.mark.slow
def test_report_of_a_recording_whose_flight_was_killed_says_no_outcome(tmp_path):
    """Issue 23.9: fly SIGKILLed mid-flight leaves its recording without summary, footer
    or outcome record; `report` (a real process) reads what is there and says the
    outcome is unknown, not an ordinary table with only "no landing recorded"."""
    import subprocess
    import sys
    import time

    cli = [sys.executable, "-m", "flighttest.cli"]
    subprocess.run([*cli, "plan", "--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46", "--z-min",
                    "25", "--z-max", "40", "--out", str(tmp_path / "m.plan")], check=True, capture_output=True)
    out = tmp_path / "f.mcap"
    fly = subprocess.Popen([*cli, "fly", str(tmp_path / "m.plan"), "--speedup", "5", "--gcs", "none", "--out", str(out)],
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (out.exists() and out.stat().st_size > 100_000):   # well into the flight
        assert fly.poll() is None and time.monotonic() < deadline, "the flight ended or never recorded"
        time.sleep(0.2)
    fly.kill()
    fly.wait()
    done = subprocess.run([*cli, "report", str(out), "--out", str(tmp_path / "r")], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "NO OUTCOME" in done.stdout and "the recording ended without an outcome" in done.stdout, done.stdout
