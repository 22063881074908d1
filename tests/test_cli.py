"""The console script composes every package's subcommands."""
import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "flighttest.cli", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "flighttest" in out


def test_an_internal_error_is_one_line_exit_3_and_a_log_with_the_traceback():
    """A bug of ours ends in exit 3, one line naming it and the log that holds the
    traceback: never a raw traceback on the terminal. The example is a known bug (a
    launch point at 1e308 overflows the route solver; issue 11 will refuse it as bad
    input, exit 2, and this test then needs another)."""
    out = subprocess.run([sys.executable, "-m", "flighttest.cli", "plan", "--generate", "montecarlo:1",
                          "--algorithm", "vwsga", "--alpha", "46", "--z-min", "25", "--z-max", "45",
                          "--launch=1e308,1e308", "--out", "/dev/null"], capture_output=True, text=True)
    assert out.returncode == 3, out.stderr
    assert "Traceback" not in out.stderr
    line = next(l for l in out.stderr.splitlines() if "internal error" in l)
    assert line.startswith("flighttest plan: internal error: ValueError: ")
    log = line.rsplit("(traceback in ", 1)[1].rstrip(")")
    text = open(log).read()
    assert "Traceback (most recent call last)" in text and "--launch=1e308,1e308" in text
