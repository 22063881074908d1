"""Issue 23.2: one writer per output, each file whole or not at all. A second command
writing an output that another holds is refused (exit 2, naming the holder's pid) and
the first's output is its own; a claim left by a killed process is taken over; two
runs started in the same second get a folder each. Real processes throughout: the
first is frozen (SIGSTOP) while it holds its output, so that the second always meets it."""
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flight_fixtures import small_study
from fuzz_adversarial import second_while_first_holds
from planner.outfile import OutputError, lock_path, write_text
from scenarios.runner import make_run_dir

CLI = [sys.executable, "-m", "flighttest.cli"]
DATA = Path(__file__).parent / "data" / "logs"


def test_a_second_writer_is_refused_while_the_first_flies(tmp_path):
    plan = tmp_path / "m.plan"
    subprocess.run([*CLI, "plan", "--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46",
                    "--z-min", "25", "--z-max", "40", "--out", str(plan)], check=True, capture_output=True, cwd=tmp_path)
    out = tmp_path / "o.mcap"
    first = subprocess.Popen([*CLI, "fly", str(plan), "--speedup", "2", "--out", str(out)], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        lock = lock_path(out)
        deadline = time.monotonic() + 120
        while not lock.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert lock.exists(), "the first fly never claimed its output"
        second = subprocess.run([*CLI, "fly", str(plan), "--speedup", "50", "--out", str(out)], cwd=tmp_path,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert f"being written by another flighttest process (pid {first.pid}" in second.stderr
    finally:
        first.terminate()
        first.wait(timeout=60)
    assert not lock.exists()   # released when the first ended


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    small_study(d)
    done = subprocess.run([*CLI, "plan", "--generate", "montecarlo:3", "--algorithm", "lawn70", "--alpha", "46",
                           "--z-min", "25", "--z-max", "40", "--out", str(d / "m.plan")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return d


WRITERS = {   # a command and the output it writes ({d}: the inputs, {o}: a fresh folder)
    "plan": (("plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
              "--z-max", "40", "--out", "{o}/p.plan"), "p.plan"),
    "report": (("report", "{d}/lawn_46.mcap", "{d}/vwsgaplus_46.mcap", "--out", "{o}/rep"), "rep"),
    "review": (("review", "{d}/lawn_46.mcap", "--save", "{o}/r.rrd"), "r.rrd"),
    "show": (("show", "{d}/m.plan", "--save", "{o}/s.rrd"), "s.rrd"),
    "repair": (("repair", "{d}/lawn_46.mcap", "--out", "{o}/k.mcap"), "k.mcap"),
    "extract": (("extract", "{d}/lawn_46.mcap", "--out", "{o}/x"), "x"),
    "convert": (("convert", str(DATA / "px4-sitl-takeoff-rtl.ulg"), "--out", "{o}/c.mcap"), "c.mcap"),
    "calibrate": (("calibrate", "{d}/lawn_46.mcap", "--out", "{o}/p.toml"), "p.toml"),
}


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_a_second_writer_of_any_output_is_refused_naming_the_first(command, inputs, tmp_path):
    argv, name = WRITERS[command]
    argv = [a.format(d=inputs, o=tmp_path) for a in argv]
    ran = second_while_first_holds(argv, tmp_path, lock_path(tmp_path / name))
    assert ran is not None, f"the first {command} was never caught holding {name}"
    first, err, second = ran
    assert second.returncode == 2, second.stderr
    assert f"being written by another flighttest process (pid {first.pid}," in second.stderr
    assert "Traceback" not in second.stderr and len(second.stderr.strip().splitlines()) == 1, second.stderr
    assert first.returncode == 0, err
    assert (tmp_path / name).exists() and not lock_path(tmp_path / name).exists()
    assert not list(tmp_path.rglob("*.partial"))


@pytest.mark.slow
@pytest.mark.parametrize("command", ["fly-operation", "fidelity"])
def test_a_second_writer_of_a_flying_commands_folder_is_refused(command, inputs, tmp_path):
    """fly-operation and fidelity fly into an --out folder: held while they fly (not
    frozen: a stopped harness would fail its flight)."""
    plan, out = inputs / "m.plan", tmp_path / "o"
    argv = (["fly-operation", str(plan), "--speedup", "5", "--gcs", "none", "--out", str(out)]
            if command == "fly-operation" else
            ["fidelity", str(plan), "--against", "embedded:mavic2-ea", "--speedup", "5", "--out", str(out)])
    ran = second_while_first_holds(argv, tmp_path, lock_path(out), freeze=False)
    assert ran is not None, f"the first {command} was never caught holding {out.name}"
    first, err, second = ran
    assert second.returncode == 2 and f"being written by another flighttest process (pid {first.pid}," in second.stderr
    assert first.returncode in (0, 1), err   # its own flights, judged as they flew
    assert not lock_path(out).exists()


def test_a_claim_left_by_a_killed_process_is_taken_over(inputs, tmp_path):
    argv = ["repair", str(inputs / "lawn_46.mcap"), "--out", str(tmp_path / "k.mcap")]
    lock = lock_path(tmp_path / "k.mcap")
    killed = subprocess.Popen([*CLI, *argv], cwd=tmp_path, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (lock.exists() and f'"pid": {killed.pid}' in lock.read_text()):   # holding it
        assert time.monotonic() < deadline and killed.poll() is None
        time.sleep(0.002)
    killed.send_signal(signal.SIGSTOP)   # so that it cannot let go before the kill
    killed.kill()
    killed.wait()
    assert f'"pid": {killed.pid}' in lock.read_text()   # left behind, naming a dead process
    again = subprocess.run([*CLI, *argv], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert not lock_path(tmp_path / "k.mcap").exists()


def test_two_writers_use_temporary_names_of_their_own_and_leave_none(tmp_path):
    """Two processes writing one file through planner.outfile as fast as they can (the
    one refused while the other holds it tries again) while a third reads it: the file
    is always one writer's whole text, and no temporary file or claim stays."""
    target = tmp_path / "o.txt"
    script = ("import sys\nfrom planner.outfile import write_text\n"
              "for _ in range(200):\n"
              "    try:\n        write_text(sys.argv[1], sys.argv[2] * 50000)\n"
              "    except ValueError:\n        pass\n")
    writers = [subprocess.Popen([sys.executable, "-c", script, str(target), letter]) for letter in "ab"]
    reads = 0
    while any(w.poll() is None for w in writers):
        if target.exists():
            text = target.read_text()
            assert text in ("a" * 50000, "b" * 50000), f"a mix or half of a file: {len(text)} characters"
            reads += 1
    assert all(w.returncode == 0 for w in writers) and reads > 10
    assert not list(tmp_path.glob(".*.partial")) and not lock_path(target).exists()


def test_a_folder_or_a_device_where_a_file_goes_is_refused_by_name(tmp_path):
    with pytest.raises(IsADirectoryError, match=str(tmp_path)):
        write_text(tmp_path, "x")
    assert not lock_path(tmp_path).exists()
    with pytest.raises(OutputError, match="/dev/null: is not a regular file"):
        write_text("/dev/null", "x")   # a rename would put a file where the device was
    assert Path("/dev/null").is_char_device() and not lock_path("/dev/null").exists()


def test_two_runs_in_one_second_get_a_folder_each(tmp_path):
    folders = {make_run_dir(tmp_path, "same") for _ in range(5)}
    assert len(folders) == 5 and all(f.is_dir() for f in folders)
