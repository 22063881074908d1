"""Issue 23.4: a stop signal at any moment ends with 128 + N and one line, no traceback:
while the console script starts (its imports), and a second Ctrl-C while the first is
being handled; Ctrl-C to the whole process group, as a terminal sends it, is the
parent's one line, not one more traceback per worker process."""
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flight_fixtures import small_study


def _cli(*args, cwd):
    return subprocess.Popen([sys.executable, "-m", "flighttest.cli", *map(str, args)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# SIGINT within the interpreter's own start (its site module, the first few tens of ms) is
# Python's to report, before any code of ours runs: it is sent once that has passed.
@pytest.mark.parametrize("sig,after_s", [(signal.SIGTERM, 0.05), (signal.SIGTERM, 0.2), (signal.SIGTERM, 0.5),
                                         (signal.SIGINT, 0.4), (signal.SIGINT, 0.8)])
def test_a_signal_while_starting_is_one_line(tmp_path, after_s, sig):
    proc = _cli("plan", "--generate", "montecarlo:1", "--algorithm", "optimal", "--alpha", "46", "--z-min", "25",
                "--z-max", "40", "--out", tmp_path / "m.plan", cwd=tmp_path)
    time.sleep(after_s)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    # 128 + N said by us, -N: ended by the signal before Python ran any of ours (a shell says 128 + N);
    # 0: it had already finished
    assert proc.returncode in (128 + sig, -sig, 0), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if proc.returncode == 128 + sig:
        assert f"interrupted by {sig.name}" in err and len(err.strip().splitlines()) <= 2, err


def test_a_second_ctrl_c_while_ending_is_still_one_line(tmp_path):
    subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", "--generate", "montecarlo:1", "--algorithm",
                    "lawn70", "--alpha", "46", "--z-min", "25", "--z-max", "40", "--out", str(tmp_path / "m.plan")],
                   check=True, capture_output=True, cwd=tmp_path)
    proc = _cli("fly", tmp_path / "m.plan", "--speedup", "2", "--out", tmp_path / "f.mcap", cwd=tmp_path)
    deadline = time.monotonic() + 120
    while not (tmp_path / "f.mcap").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err


def test_a_signal_while_connecting_says_nothing_was_recorded_and_why(tmp_path):
    """Issue 23.9: stopped before any autopilot answered, fly says so; the recording it
    leaves holds that outcome, which report gives as the reason there is no flight."""
    import socket
    subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", "--generate", "montecarlo:1", "--algorithm",
                    "lawn70", "--alpha", "46", "--z-min", "25", "--z-max", "40", "--out", str(tmp_path / "m.plan")],
                   check=True, capture_output=True, cwd=tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]   # nobody there: fly waits for a heartbeat
    proc = _cli("fly", tmp_path / "m.plan", "--sitl", f"tcpout://127.0.0.1:{port}", "--out", tmp_path / "c.mcap",
                cwd=tmp_path)
    deadline = time.monotonic() + 60
    while not (tmp_path / "c.mcap").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert f"while connecting to tcpout://127.0.0.1:{port}: nothing was recorded" in " ".join(err.split())
    report = subprocess.run([sys.executable, "-m", "flighttest.cli", "report", str(tmp_path / "c.mcap")],
                            capture_output=True, text=True, cwd=tmp_path)
    assert report.returncode == 2 and "no flight recorded: aborted: interrupted by SIGINT while connecting" in \
        " ".join(report.stderr.split())


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (read from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _ctrl_c_to_the_group_once_it_has(argv, cwd, workers: int, after_s: float):
    """Start `argv` in a session of its own, as a terminal runs a command; once it has
    `workers` child processes and `after_s` more has passed, SIGINT to its whole
    process group, as Ctrl-C in that terminal sends it. (exit code, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "flighttest.cli", *map(str, argv)], cwd=cwd, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while len(_children(proc.pid)) < workers:
        assert proc.poll() is None and time.monotonic() < deadline, "its workers never started"
        time.sleep(0.02)
    time.sleep(after_s)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    return proc.returncode, err


@pytest.mark.parametrize("after_s", [0.0, 0.8])
def test_ctrl_c_to_the_whole_group_during_a_report_is_the_parents_one_line(tmp_path, after_s):
    """The figure workers (logs.figure_jobs) get the terminal's Ctrl-C too: each printed a
    KeyboardInterrupt traceback beside the parent's line."""
    flights = small_study(tmp_path)
    code, err = _ctrl_c_to_the_group_once_it_has(["report", *flights, "--out", tmp_path / "r", "--html"], tmp_path,
                                                 workers=2, after_s=after_s)
    # 0: it had finished. -2: CPython's own end after a Ctrl-C that landed inside code it
    # ran through exec (a dataclass or namedtuple being made by an import): the interpreter
    # ends itself by SIGINT once our handling is done, which a shell reports as 130 too.
    assert code in (130, -signal.SIGINT, 0), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if code != 0:
        assert err.strip().splitlines() == ["flighttest report: interrupted by SIGINT"], err
    assert not list(tmp_path.rglob("*.partial"))


@pytest.mark.slow
def test_ctrl_c_to_the_whole_group_of_a_process_pool_run_is_the_runners_alone(tmp_path):
    """Pool workers starting up or waiting for a flight printed "Process SpawnProcess-1:"
    and a traceback each; now they leave the stop to the runner."""
    code, err = _ctrl_c_to_the_group_once_it_has(["run", "drill-wind", "--executor", "processes", "--out", tmp_path],
                                                 tmp_path, workers=2, after_s=0.3)
    assert code in (130, -signal.SIGINT), err
    assert "Traceback" not in err and "SpawnProcess" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1] == "flighttest run: interrupted by SIGINT", err


def test_figure_workers_of_a_report_killed_outright_end_with_it(tmp_path):
    """SIGKILL leaves the parent no word to say; its figure workers, forked holding the
    parent's ends of their pipes, waited for a next figure for ever."""
    flights = small_study(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "flighttest.cli", "report", *map(str, flights), "--out",
                             str(tmp_path / "r")], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while len(_children(proc.pid)) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, "its workers never started"
        time.sleep(0.02)
    workers = _children(proc.pid)
    proc.kill()
    proc.wait()
    def alive(pid: int) -> bool:   # a zombie has ended
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    deadline = time.monotonic() + 30
    while any(map(alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [pid for pid in workers if alive(pid)]
    for pid in left:   # not to leave them to the machine
        os.kill(pid, signal.SIGKILL)
    assert not left, f"workers {left} outlived the report"


@pytest.mark.slow
def test_ctrl_c_at_any_moment_of_the_start_is_one_line(tmp_path):
    """SIGINT every few milliseconds into the start of a command: through the imports,
    the building of the parser (a tenth of a second, outside any handler: a raw
    KeyboardInterrupt traceback) and the command's first imports (numpy wrapping the
    stop in a RuntimeError of __set_name__: a traceback and exit 1)."""
    (tmp_path / "m.mcap").write_bytes(b"")
    bad = []
    for k in range(40):
        proc = subprocess.Popen([sys.executable, "-m", "flighttest.cli", "extract", str(tmp_path / "m.mcap"),
                                 "--out", str(tmp_path / "x")], cwd=tmp_path, text=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        time.sleep(0.12 + k * 0.006)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        # -2 with Python's own traceback: the interpreter's start, before any code of ours
        ours = "flighttest" in err or proc.returncode != -signal.SIGINT
        if ours and ("Traceback" in err or proc.returncode not in (130, 2, -signal.SIGINT)):
            bad.append(f"after {0.12 + k * 0.006:.3f} s: exit {proc.returncode}: {err[-600:]}")
    assert not bad, "\n".join(bad)
