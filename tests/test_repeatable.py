"""Issue 26.4: the same inputs give byte-identical plan files, run after run."""
import subprocess
import sys


def test_two_runs_of_the_same_plan_write_the_same_bytes(tmp_path):
    def plan(name):
        out = tmp_path / f"{name}.plan"
        subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", "--generate", "montecarlo:3",
                        "--algorithm", "vwsga+", "--alpha", "40", "--z-min", "25", "--z-max", "30",
                        "--out", str(out), "--wpl", str(tmp_path / f"{name}.waypoints")],
                       check=True, capture_output=True, timeout=600)
        return out.read_bytes(), (tmp_path / f"{name}.waypoints").read_bytes()

    first, second = plan("a"), plan("b")
    assert len(first[1].splitlines()) > 100   # a real route, not a trivial one
    assert first == second
