"""`flighttest compare`: a rehearsal beside the real flight. Real flights only: the
reference recordings our harness made on real PX4 and ArduCopter SITLs (one mission,
two autopilots), a real PX4 ULog, and a rehearsal flown here on the embedded simulator."""
import json
from pathlib import Path

import pytest

from flighttest.cli import main
from logs.compare import compare_flights
from logs.flightlog import read_flight

DATA = Path(__file__).parent / "data"
PX4 = DATA / "reference" / "px4" / "land-vwsgaplus.mcap"
ARDUPILOT = DATA / "reference" / "ardupilot" / "land-vwsgaplus.mcap"
ULG = DATA / "logs" / "px4-sitl-takeoff-rtl.ulg"
PNG = b"\x89PNG\r\n\x1a\n"


def test_compare_writes_phases_overlay_rerun_and_a_verdict(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(PX4), str(ARDUPILOT), "--out", str(out)])
    text = capsys.readouterr().out
    result = json.loads((out / "compare.json").read_text())
    checks = {c["name"]: c for c in result["checks"]}
    time = checks["mission time"]
    # PX4 flew this mission slower than ArduCopter: the verdict says so, from the numbers.
    ratio = time["rehearsal"] / time["real"]
    assert time["ok"] == (abs(ratio - 1) <= 0.05) and code == (0 if result["passed"] else 1)
    assert f"ratio {ratio:.3f}" in text
    phases = {p["name"] for p in result["fidelity"]["phases"]}
    assert {"takeoff", "waypoint legs", "landing", "whole mission"} <= phases
    assert checks["battery at landing"]["real"] is not None and checks["battery at landing"]["ok"] is not None
    assert checks["coverage as flown"]["ok"] is None and checks["coverage as flown"]["note"]
    for name in ("overlay.png", "phases.png"):
        assert (out / name).read_bytes()[:8] == PNG
    assert (out / "compare.rrd").stat().st_size > 10_000


def test_compare_against_a_real_ulog_of_another_place(tmp_path, capsys):
    code = main(["compare", str(PX4), str(ULG), "--out", str(tmp_path / "c"), "--no-rerun"])
    out = capsys.readouterr().out
    assert code == 1 and "OUTSIDE" in out and "km apart" in out
    assert "phases are cut at the rehearsal's mission items" in out   # a ULog holds no mission
    assert not (tmp_path / "c" / "compare.rrd").exists()


def test_a_coverage_hook_is_judged_when_given():
    rehearsal, real = read_flight(PX4), read_flight(ARDUPILOT)
    seen = {PX4.parent.name: 80.0, ARDUPILOT.parent.name: 90.0}
    result = compare_flights(rehearsal, real, coverage=lambda log: seen[log.path.parent.name])
    check = next(c for c in result.checks if c.name == "coverage as flown")
    assert (check.rehearsal, check.real, check.ok) == (80.0, 90.0, False)
    assert not result.passed


def test_compare_refuses_a_foreign_file(tmp_path, capsys):
    bad = tmp_path / "real.bin"
    bad.write_bytes(b"\x00" * 64)
    assert main(["compare", str(PX4), str(bad), "--out", str(tmp_path / "c")]) == 2
    assert "real.bin" in capsys.readouterr().err


@pytest.mark.slow
def test_rehearsal_flown_on_the_embedded_simulator_against_the_real_px4_flight(tmp_path, capsys):
    """Fly the real flight's mission on the embedded simulator (fidelity does), then
    compare that rehearsal with the real PX4 SITL flight."""
    fly = tmp_path / "fly"
    main(["fidelity", str(PX4), "--embedded", "px4-sih-quadx", "--speedup", "40", "--out", str(fly)])
    rehearsal = fly / "candidate.mcap"
    assert rehearsal.is_file(), capsys.readouterr().err
    code = main(["compare", str(rehearsal), str(PX4), "--out", str(tmp_path / "cmp"), "--battery-tol", "100"])
    result = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    time = next(c for c in result["checks"] if c["name"] == "mission time")
    assert time["ok"] is True and code == 0, (tmp_path / "cmp" / "compare.txt").read_text()
