"""Issue 23.4: a stop signal at any moment ends with 128 + N and one line, no traceback:
while the console script starts (its imports), and a second Ctrl-C while the first is
being handled."""
import signal
import subprocess
import sys
import time

import pytest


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
