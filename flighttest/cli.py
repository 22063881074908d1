"""The `flighttest` console script: the composition root.

This is the only module that imports all four packages; nothing imports it. Each
package contributes its subcommands through `<package>.commands.register(subparsers)`;
a command's handler takes the parsed arguments and returns an exit code, and
`<package>.commands.user_errors()` names the exceptions whose message is for the user
(exit 2). Both stay light to import — handlers import what they need when they run —
so that `flighttest --help` answers at once.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import traceback
from datetime import datetime, timezone
from pathlib import Path

from flighttest import commands as flight_commands
from flighttest import interrupts
from logs import commands as logs_commands
from planner import commands as planner_commands
from scenarios import commands as scenario_commands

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
    args = build_parser().parse_args(argv)
    try:
        with interrupts.raising_on_stop_signals():
            return int(args.func(args) or 0)
    except user_errors() as exc:  # evaluated only once something was raised
        print(f"flighttest {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # SIGINT, SIGTERM, SIGHUP (flighttest.interrupts)
        print(f"flighttest {args.command}: {str(exc) or 'interrupted'}", file=sys.stderr)
        return getattr(exc, "exit_code", 130)
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading
        sys.stderr.close()
        return 0
    except Exception as exc:  # a bug of ours: one line here, the traceback in a log
        log = internal_error_log(args.command)
        what = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"flighttest {args.command}: internal error: {type(exc).__name__}: {what} "
              f"(traceback in {log})", file=sys.stderr)
        return 3


def user_errors() -> tuple[type[BaseException], ...]:
    return tuple(err for package in PACKAGES for err in package.user_errors())


def internal_error_log(command: str) -> Path:
    """Write the traceback being handled to a fresh file in the temp folder; its path."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    fd, name = tempfile.mkstemp(prefix=f"flighttest-{command}-{stamp}-", suffix=".log")
    with os.fdopen(fd, "w") as f:
        f.write(f"flighttest {' '.join(sys.argv[1:])}\n\n{traceback.format_exc()}")
    return Path(name)


if __name__ == "__main__":
    sys.exit(main())
