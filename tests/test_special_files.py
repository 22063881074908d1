"""Issue 23.3 and 23.6: special files and odd paths, as real processes: a device or a
FIFO given as a recording, a plan or --out ends at once with exit 2 and one line (it
grew memory without bound, or hung); a file name too long and a directory as repair's
--out are bad input, not internal errors."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flight_fixtures import small_study


def flighttest(*args, cwd):
    done = subprocess.run([sys.executable, "-m", "flighttest.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    return done.returncode, done.stderr


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    d = tmp_path_factory.mktemp("special")
    os.mkfifo(d / "pipe")
    (d / "study").mkdir()
    return d, small_study(d / "study")[0]


def test_a_device_as_a_recording_is_refused(place):
    d, _ = place
    code, err = flighttest("report", "/dev/zero", "--out", d / "r", cwd=d)
    assert code == 2 and "is a device, not a regular file" in err and "Traceback" not in err


@pytest.mark.parametrize("command", [
    ("report", "{pipe}", "--out", "{d}/r"),
    ("repair", "{pipe}", "--out", "{d}/x.mcap"),
    ("fly", "{pipe}", "--out", "{d}/f.mcap"),
    ("plan", "{pipe}", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25", "--z-max", "40", "--out", "{d}/m.plan"),
])
def test_a_fifo_as_an_input_does_not_hang(place, command):
    d, _ = place
    code, err = flighttest(*(a.format(pipe=d / "pipe", d=d) for a in command), cwd=d)
    assert code == 2 and ("FIFO" in err) and "Traceback" not in err, err


def test_a_fifo_or_a_long_name_as_fly_out_is_bad_input(place, tmp_path):
    d, _ = place
    plan = tmp_path / "m.plan"
    assert flighttest("plan", "--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46", "--z-min", "25",
                      "--z-max", "40", "--out", plan, cwd=tmp_path)[0] == 0
    code, err = flighttest("fly", plan, "--out", d / "pipe", cwd=tmp_path)
    assert code == 2 and "is a FIFO" in err
    code, err = flighttest("fly", plan, "--out", tmp_path / ("x" * 252 + ".mcap"), cwd=tmp_path)
    assert code == 2 and "name too long" in err.lower() and "Traceback" not in err


def test_repair_onto_a_directory_is_bad_input(place, tmp_path):
    d, recording = place
    code, err = flighttest("repair", recording, "--out", tmp_path, cwd=tmp_path)
    assert code == 2 and "is a directory" in err


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    assert flighttest("plan", "--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46", "--z-min", "25",
                      "--z-max", "40", "--out", d / "m.plan", cwd=d)[0] == 0
    return d / "m.plan"


@pytest.mark.parametrize("command", [
    ("report", "{recording}", "--targets", "{fifo}", "--out", "{d}/r"),         # logs/targets.py
    ("report", "{fifo:operation-summary.json}", "--out", "{d}/r"),             # logs/operation_review.py
    ("fly", "{plan}", "--params", "{fifo:px4.params}", "--out", "{d}/f.mcap"),   # planner/vehicle/paramfile.py
    ("fly", "{plan}", "--vehicle", "{fifo:v.toml}", "--out", "{d}/f.mcap"),      # planner/vehicle/vehiclefile.py
])
def test_a_fifo_as_a_side_input_ends_at_once_naming_it(place, plan, tmp_path, command):
    _, recording = place
    fifos = {}

    def fill(arg: str) -> str:
        if arg.startswith("{fifo"):
            fifo = tmp_path / (arg[6:-1] or "targets.json")
            os.mkfifo(fifo)
            fifos[arg] = fifo
            return str(fifo)
        return arg.format(recording=recording, plan=plan, d=tmp_path)

    argv = [fill(a) for a in command]
    started = time.monotonic()
    code, err = flighttest(*argv, cwd=tmp_path)
    assert code == 2 and "FIFO" in err and "Traceback" not in err, err
    assert all(str(f) in err for f in fifos.values()), err
    assert time.monotonic() - started < 60 and len([line for line in err.splitlines() if "error" in line]) == 1, err


def test_a_device_as_fly_out_is_refused_but_dev_null_flies_leaving_nothing_in_dev(plan, tmp_path):
    """A recording is read back once flown: to /dev/zero that was an internal error at the
    end of the flight; /dev/null (keep nothing) flies, and its simulator log is not left
    in /dev as /dev/null.sim.log."""
    code, err = flighttest("fly", plan, "--speedup", "50", "--gcs", "none", "--out", "/dev/zero", cwd=tmp_path)
    assert code == 2 and "--out /dev/zero: is a device" in err and "Traceback" not in err, err
    before = set(Path("/dev").glob("null.*"))
    code, err = flighttest("fly", plan, "--speedup", "50", "--gcs", "none", "--out", "/dev/null", cwd=tmp_path)
    assert code == 0, err
    assert set(Path("/dev").glob("null.*")) - before == set() and Path("/dev/null").is_char_device()
