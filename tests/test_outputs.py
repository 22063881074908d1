"""Issue 23.2: one writer per output. A second `fly --out o.mcap` while the first flies
is refused (exit 2, naming the first process) and the first flight's recording is its
own; a claim left by a dead process is taken over; two runs started in the same second
get a folder each."""
import json
import os
import subprocess
import sys
import time

import pytest

from flighttest.outputs import OutputTaken, claimed
from scenarios.runner import make_run_dir


def test_a_second_writer_is_refused_while_the_first_flies(tmp_path):
    plan = tmp_path / "m.plan"
    cli = [sys.executable, "-m", "flighttest.cli"]
    subprocess.run([*cli, "plan", "--generate", "montecarlo:1", "--algorithm", "lawn70", "--alpha", "46",
                    "--z-min", "25", "--z-max", "40", "--out", str(plan)], check=True, capture_output=True, cwd=tmp_path)
    out = tmp_path / "o.mcap"
    first = subprocess.Popen([*cli, "fly", str(plan), "--speedup", "2", "--out", str(out)], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        lock = out.with_name("o.mcap.lock")
        deadline = time.monotonic() + 120
        while not lock.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert lock.exists(), "the first fly never claimed its output"
        second = subprocess.run([*cli, "fly", str(plan), "--speedup", "50", "--out", str(out)], cwd=tmp_path,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert f"being written by another flighttest process (pid {first.pid}" in second.stderr
    finally:
        first.terminate()
        first.wait(timeout=60)
    assert not lock.exists()   # released when the first ended


def test_a_dead_processes_claim_is_taken_over(tmp_path):
    out = tmp_path / "o.mcap"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out.with_name("o.mcap.lock").write_text(json.dumps({"pid": dead.pid, "since": 0}))
    with claimed(out):
        assert json.loads(out.with_name("o.mcap.lock").read_text())["pid"] == os.getpid()
        with pytest.raises(OutputTaken):   # a live holder (this one) keeps it
            held = subprocess.run([sys.executable, "-c", f"from flighttest.outputs import claimed\n"
                                   f"with claimed(__import__('pathlib').Path({str(out)!r})): pass"],
                                  capture_output=True, text=True)
            if "OutputTaken" in held.stderr:
                raise OutputTaken(held.stderr)
    assert not out.with_name("o.mcap.lock").exists()


def test_two_runs_in_one_second_get_a_folder_each(tmp_path):
    folders = {make_run_dir(tmp_path, "same") for _ in range(5)}
    assert len(folders) == 5 and all(f.is_dir() for f in folders)
