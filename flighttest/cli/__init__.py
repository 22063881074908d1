"""The `flighttest` console script: the composition root.

This package is the only place that imports all four packages; nothing imports it.
Each package contributes its subcommands through a commands module with
`register(subparsers)` and `user_errors()`: flighttest.commands, logs.commands,
scenarios.commands, and for the planner, which parses no command line itself, the
modules beside this one (planner_commands: plan, coverage and proxy). A command's
handler takes the parsed arguments and returns an exit code; `user_errors()` names the
exceptions whose message is for the user (exit 2). All stay light to import — handlers
import what they need when they run — so that `flighttest --help` answers at once.
"""
from __future__ import annotations

import os
import signal
import sys


def _stopped_while_starting(signum, frame):
    # Nothing is written or started yet: the process ends here. Raised instead, the stop
    # could be wrapped by the import it landed in (RuntimeError from a class body's
    # __set_name__, in numpy) and end as a traceback.
    os.write(2, f"flighttest: interrupted by {signal.Signals(signum).name} while starting\n".encode())
    os._exit(128 + signum)


# Stop signals are taken before the packages (numpy, MAVSDK behind them) load, so that
# Ctrl-C in the first moments ends with one line and 128 + N, not a traceback.
try:
    _BEFORE = {s: signal.signal(s, _stopped_while_starting) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
except ValueError:   # imported outside the main thread: signals are not this thread's to take
    _BEFORE = {}

import argparse  # noqa: E402
import errno  # noqa: E402
import tempfile  # noqa: E402
import traceback  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402

from flighttest import commands as flight_commands  # noqa: E402
from flighttest import interrupts, live  # noqa: E402
from logs import commands as logs_commands  # noqa: E402
from flighttest.cli import planner_commands  # noqa: E402
from scenarios import commands as scenario_commands  # noqa: E402

for _signal, _handler in _BEFORE.items():
    signal.signal(_signal, _handler)


def _rerun_sink(address: str):
    """`--live rerun`: drawn by logs (with review's functions), which flighttest's own
    modules do not import; imported when asked for (rerun is slow to import)."""
    from logs.live_review import RerunPublisher
    return RerunPublisher(address)


live.SINKS["rerun"] = _rerun_sink

PACKAGES = (planner_commands, flight_commands, logs_commands, scenario_commands)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flighttest",
        description="Plan occlusion-aware coverage missions, fly them on SITL through MAVSDK, "
        "record to MCAP and review the flights.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for package in PACKAGES:
        package.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else argv
    command = next((a for a in given if not a.startswith("-")), "")   # until parsed: Ctrl-C may come first
    try:
        with interrupts.raising_on_stop_signals():
            # Parsed in here: building the parser takes a tenth of a second, and Ctrl-C
            # then gave a raw KeyboardInterrupt traceback.
            args = build_parser().parse_args(argv)
            command = args.command
            return int(args.func(args) or 0)
    except BaseException as exc:  # noqa: BLE001 — classified below, without importing first
        # Further stop signals are ignored from here: a second Ctrl-C while this prints (or
        # while user_errors imports the packages' error types) gave a raw traceback.
        with interrupts.ignoring_stop_signals():
            return _ended_by(exc, command)


def _ended_by(exc: BaseException, command: str) -> int:
    """The exit code of a command that raised `exc`, and its one line on stderr ("" for
    `command`: stopped before the command line was parsed)."""
    exc = _interrupt_behind(exc) or exc
    if isinstance(exc, KeyboardInterrupt):  # SIGINT, SIGTERM, SIGHUP (flighttest.interrupts)
        print(f"flighttest{' ' + command if command else ''}: {str(exc) or 'interrupted by SIGINT'}",
              file=sys.stderr)
        return getattr(exc, "exit_code", 130)
    if isinstance(exc, SystemExit):
        raise exc
    if isinstance(exc, BrokenPipeError):  # output piped into e.g. `head`, which stopped reading
        sys.stderr.close()
        return 0
    if isinstance(exc, user_errors()):
        print(f"flighttest {command}: error: {exc}", file=sys.stderr)
        return 2
    if isinstance(exc, OSError) and exc.errno in UNWRITABLE:   # where the user asked us to write
        where = exc.filename or "an output"
        print(f"flighttest {command}: error: cannot write {where}: {exc.strerror}", file=sys.stderr)
        return 2
    if not isinstance(exc, Exception):
        raise exc
    log = internal_error_log(command)  # a bug of ours: one line here, the traceback in a log
    what = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    print(f"flighttest {command}: internal error: {type(exc).__name__}: {what} (traceback in {log})",
          file=sys.stderr)
    return 3


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The stop signal an error was raised while handling, if any. Ctrl-C inside a
    library's `try: from x import E ... except E:` (MAVSDK's version lookup) surfaces as
    NameError for E, with the KeyboardInterrupt as its context: it is still Ctrl-C."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


# A file system that refuses an output (full, read-only, a name too long, a folder in the
# way) is bad input, exit 2, not a bug of ours.
UNWRITABLE = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.ENAMETOOLONG, errno.EISDIR, errno.EACCES, errno.EPERM,
              errno.ENOTDIR}


def user_errors() -> tuple[type[BaseException], ...]:
    return tuple(err for package in PACKAGES for err in package.user_errors())


def internal_error_log(command: str) -> Path:
    """Write the traceback being handled to a fresh file in the temp folder; its path."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    fd, name = tempfile.mkstemp(prefix=f"flighttest-{command}-{stamp}-", suffix=".log")
    with os.fdopen(fd, "w") as f:
        f.write(f"flighttest {' '.join(sys.argv[1:])}\n\n{traceback.format_exc()}")
    return Path(name)


def console() -> int:
    """The `flighttest` executable: main, then the process ends with stop signals ignored
    (a second Ctrl-C while MAVSDK's threads wind down made Python die of it, -2, after
    the exit code was decided)."""
    code = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    return code

