"""The console script composes every package's subcommands."""
import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "flighttest.cli", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "flighttest" in out


def test_an_internal_error_is_one_line_exit_3_and_a_log_with_the_traceback(monkeypatch, capsys):
    """A bug of ours ends in exit 3, one line naming it and the log that holds the
    traceback: never a raw traceback on the terminal. The bug is planted in-process:
    the planner raises an unexpected ValueError."""
    from flighttest import cli
    from planner import pipeline

    def broken(*args, **kwargs):
        raise ValueError("planted bug\nsecond line")

    monkeypatch.setattr(pipeline, "plan_mission", broken)   # flighttest.cli.plan imports it when it runs
    argv = ["plan", "--generate", "montecarlo:1", "--algorithm", "vwsga", "--alpha", "46", "--z-min", "25",
            "--z-max", "45", "--out", "/dev/null"]
    monkeypatch.setattr(sys, "argv", ["flighttest", *argv])
    assert cli.main(argv) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = next(l for l in err.splitlines() if "internal error" in l)
    assert line.startswith("flighttest plan: internal error: ValueError: planted bug; second line")
    log = line.rsplit("(traceback in ", 1)[1].rstrip(")")
    text = open(log).read()
    assert "Traceback (most recent call last)" in text and "planted bug" in text and "montecarlo:1" in text


def test_ctrl_c_inside_a_librarys_except_clause_is_still_ctrl_c(monkeypatch, capsys):
    """CI caught this: SIGINT while MAVSDK imported `from importlib.metadata import
    PackageNotFoundError` inside its try made its `except PackageNotFoundError:` raise
    NameError, reported as our internal error (exit 3). It is an interrupt: exit 130."""
    from flighttest import cli
    from planner import pipeline

    def interrupted_import(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except NameNeverBound:  # noqa: F821 — evaluating it raises NameError, as in MAVSDK
            pass

    monkeypatch.setattr(pipeline, "plan_mission", interrupted_import)
    argv = ["plan", "--generate", "montecarlo:1", "--algorithm", "vwsga", "--alpha", "46", "--z-min", "25",
            "--z-max", "45", "--out", "/dev/null"]
    assert cli.main(argv) == 130
    err = capsys.readouterr().err
    assert "internal error" not in err and "interrupted by SIGINT" in err


def test_a_signal_while_the_parser_is_built_is_one_line():
    """CI caught this: SIGINT 0.8 s into `plan`, while the subcommands' parsers were being
    built (after the start-up's own handlers had been given back), escaped main() as a
    KeyboardInterrupt traceback. A real SIGINT, sent from inside build_parser."""
    code = ("import os, signal, sys\n"
            "import flighttest.cli as cli\n"
            "built = cli.build_parser\n"
            "def interrupted():\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    return built()\n"
            "cli.build_parser = interrupted\n"
            "sys.exit(cli.console())\n")
    done = subprocess.run([sys.executable, "-c", code, "plan", "--generate", "montecarlo:1"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and done.stderr.strip() == "flighttest plan: interrupted by SIGINT", \
        done.stderr


def test_a_launch_point_out_of_range_is_bad_input_exit_2(capsys):
    """--launch=1e308,1e308 used to overflow the route solver (exit 3): it is bad input."""
    from flighttest import cli
    for launch in ("1e308,1e308", "1e9,0"):
        argv = ["plan", "--generate", "montecarlo:1", "--algorithm", "vwsga", "--alpha", "46", "--z-min", "25",
                "--z-max", "45", f"--launch={launch}", "--out", "/dev/null"]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert err.startswith("flighttest plan: error: --launch=") and "within 10 km" in err, err


def test_the_parsers_defaults_are_the_owning_modules_and_help_stays_light():
    """flighttest/commands.py keeps its defaults as plain numbers so that `--help` does
    not import the flight stack; they must be the modules' own, and --help must not
    have imported MAVSDK, Rerun or matplotlib."""
    from flighttest import commands
    from flighttest.mission_check import MAX_DISTANCE_M
    from flighttest.separation import Thresholds

    assert commands.DEFAULT_MAX_DISTANCE_M == MAX_DISTANCE_M
    assert commands.DEFAULT_SEPARATION_M == (Thresholds().horizontal_m, Thresholds().vertical_m)
    probe = ("import sys, contextlib, io\nfrom flighttest.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             "    try:\n        main(['--help'])\n    except SystemExit:\n        pass\n"
             "print(sorted(m for m in ('mavsdk', 'rerun', 'matplotlib', 'logs.review', 'flighttest.flight') "
             "if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]", run.stdout
