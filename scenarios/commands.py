"""Subcommands that the `scenarios` package adds to the `flighttest` console script:
`scenarios` (list), `run` (a scenario by name or TOML file), `demo` (Meadowbrook) and
`fidelity` (the embedded simulator against a reference autopilot or recording)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flighttest import interrupts


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2 (imported when one is raised: they are heavy)."""
    from .definition import ScenarioError
    from .fidelity import FidelityError

    return ScenarioError, FidelityError


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the console script."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios, one line each")
    p.set_defaults(func=_list)

    p = sub.add_parser("run", help="plan, fly, record, report and judge a scenario",
                       description="Run a scenario: plan every flight, fly each on its own SITL instance, "
                                   "record one MCAP per flight into runs/<scenario>-<UTC time>/, write the "
                                   "side-by-side report, plots and Rerun recording there, and exit 1 when a "
                                   "pass/fail criterion fails. SIGINT, SIGTERM and SIGHUP make the flights "
                                   "under way safe, write verdicts and a report of those that finished, and "
                                   "exit 128 + the signal's number.")
    p.add_argument("scenario", help="a built-in scenario name (see `flighttest scenarios`) or a .toml file")
    _run_options(p)
    p.add_argument("--trials", type=int, help="trials (maps) to fly; table41: maps per (FOV, altitude window) cell")
    p.add_argument("--sitl", help="embedded | px4 | ardupilot | a MAVSDK URL (default: the scenario's)")
    p.add_argument("--executor", default="local",
                   help="local (default: concurrent flights in this process), processes (a local process "
                        "pool), or dask:ADDRESS (an existing Dask scheduler; needs `distributed`)")
    p.set_defaults(func=_run)

    p = sub.add_parser("demo", help="the Meadowbrook rehearsal (Chapter 5) on the embedded SITL, "
                                    "printed next to the seed's Table 5.3")
    _run_options(p)
    p.set_defaults(func=_run, scenario="meadowbrook", trials=None, sitl="embedded", executor="local")

    p = sub.add_parser("fidelity", help="fly a mission on the embedded simulator and on a reference autopilot "
                                        "(or take a reference recording) and compare them phase by phase",
                       description="Fidelity of a rehearsal: fly PLAN.plan on the --against target, then on the "
                                   "embedded simulator, or fly the mission attached to REF.mcap on the embedded "
                                   "simulator from that recording's home; print the phases side by side (takeoff, "
                                   "each leg, RTL, landing, whole mission: durations and ratios) and write the "
                                   "recordings, fidelity.txt/.json and an overlay plot into --out. Exit status: 0 "
                                   "it ran, 1 a flight failed (or --check and outside tolerance), 2 bad input.")
    p.add_argument("source", type=Path, metavar="PLAN.plan|REF.mcap",
                   help="a mission to fly on both, or a reference recording whose mission is flown again")
    p.add_argument("--against", metavar="URL|embedded:PROFILE",
                   help="with a plan: the reference, a running autopilot's MAVSDK URL (udpout://127.0.0.1:14580 "
                        "PX4 SITL, tcpout://127.0.0.1:5760 ArduCopter SITL), px4 / ardupilot (the compose "
                        "services) or embedded:PROFILE")
    p.add_argument("--embedded", metavar="PROFILE",
                   help="the candidate's embedded vehicle profile (default: the one standing for the reference's "
                        "SITL airframe, px4-sih-quadx or ardupilot-sitl-quad, where the simulator has it, else "
                        "its default vehicle)")
    p.add_argument("--embedded-autopilot", choices=("px4", "ardupilot"), dest="embedded_autopilot",
                   help="the persona the embedded simulator speaks as (default: the reference's autopilot, "
                        "from the recording's `autopilot` metadata)")
    p.add_argument("--speedup", type=float, default=10.0, help="the embedded simulator's speed-up (default 10)")
    p.add_argument("--against-speedup", type=float, dest="against_speedup",
                   help="the reference's speed factor, which the harness scales its wall-clock deadlines by "
                        "(default 1 for a running autopilot, --speedup for embedded:PROFILE)")
    p.add_argument("--out", type=Path, help="folder for everything written (default runs/fidelity-<UTC time>/)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 when the candidate is outside the default tolerances (whole mission ±5 %%, "
                        "distance ±2 %%, each phase ±10 %%)")
    p.set_defaults(func=_fidelity)


def _run_options(p: argparse.ArgumentParser) -> None:
    from flighttest.commands import add_live_option

    p.add_argument("--speedup", type=float, help="SITL speed-up, sim seconds per wall second "
                                                 "(default: the scenario's)")
    p.add_argument("--jobs", type=int, default=2, help="flights at once, each on its own SITL (default 2; "
                   "at most 4 per CPU core unless --uncapped-jobs)")
    p.add_argument("--uncapped-jobs", action="store_true", dest="uncapped_jobs",
                   help="fly --jobs flights at once even beyond 4 per CPU core (an overloaded host "
                        "records telemetry gaps: flights then end degraded)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="folder for run folders (default runs/)")
    p.add_argument("--no-progress", action="store_true", help="plain progress lines instead of a live table")
    p.add_argument("--gcs", metavar="udp://HOST:PORT|none",
                   help="where each embedded simulator's ground-station link pushes, as PX4 SITL's (default: "
                        "the scenario's, else udp://127.0.0.1:14550, where QGroundControl listens; each vehicle "
                        "its own MAVLink system id); none: off")
    p.add_argument("--rule", choices=("robust", "seed"),
                   help="plan every flight to this visibility rule (docs/visibility.md; default: each "
                        "flight's own, robust unless the scenario says seed)")
    add_live_option(p)


def _list(args: argparse.Namespace) -> int:
    from .registry import listing

    print("\n".join(listing()))
    return 0


def _execute(args: argparse.Namespace):
    from .executors import make_executor
    from .registry import find_scenario
    from flighttest.backends import BACKENDS

    from .definition import ScenarioError
    from .runner import concurrency, max_jobs, run_scenario

    if args.jobs < 1:
        raise ScenarioError(f"--jobs must be >= 1, got {args.jobs}")
    if args.trials is not None and args.trials < 1:
        raise ScenarioError(f"--trials must be >= 1, got {args.trials}")
    if args.speedup is not None and not args.speedup > 0:
        raise ScenarioError(f"--speedup must be > 0, got {args.speedup}")
    scenario = find_scenario(args.scenario).with_options(trials=args.trials, speedup=args.speedup,
                                                        backend=args.sitl, gcs=args.gcs, rule=args.rule)
    slots = concurrency(scenario, args.jobs, capped=not args.uncapped_jobs)
    if scenario.sitl.backend in BACKENDS and slots < args.jobs:
        print(f"flighttest {args.command}: --jobs {args.jobs} lowered to {slots} ({max_jobs()} = 4 per "
              "CPU core here; --uncapped-jobs to insist)", file=sys.stderr)
    if args.live is not None and args.executor != "local":
        raise ScenarioError("--live streams the flights flown in this process: use --executor local")
    executor = make_executor(args.executor, slots)
    feed = _live_feed(args)
    # A stop signal (SIGINT, SIGTERM, SIGHUP) makes each flight under way safe and leaves
    # verdicts and a report of the finished ones in the run folder (scenarios.runner).
    try:
        return interrupts.run(run_scenario(scenario, out=args.out, jobs=args.jobs, executor=executor,
                                           progress=not args.no_progress, live=feed))
    finally:
        if feed is not None:
            feed.close()
            print(f"live: {feed.snapshot().describe()}", file=sys.stderr)   # every flight's counts together


def _live_feed(args: argparse.Namespace):
    """--live's feed, said where to watch (as `fly` opens it; a bad value: exit 2)."""
    from rich.console import Console

    from flighttest.commands import open_live_feed
    return open_live_feed(args, Console(stderr=True))


def _print_result(result) -> None:
    files = result.files
    for name in ("operation.txt", "table.txt", "targets.txt", "seed_comparison.txt", "table41.txt"):
        if name in files:
            print(Path(files[name]).read_text())
    print(Path(files["verdicts"]).read_text())
    if "report_error" in files:
        print(f"report not written: {files['report_error']}", file=sys.stderr)
    print(f"run folder: {result.run_dir}")
    for name, path in files.items():
        if name not in ("verdicts", "run", "report_error"):
            print(f"  {name}: {path}")
    print(f"  verdicts: {files['verdicts']}\n  run summary: {files['run']}")
    if not result.passed:
        print(f"FAIL: {len(result.failures)} criterion/criteria failed", file=sys.stderr)
        for line in result.failures:
            print(f"  {line}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    result = _execute(args)
    _print_result(result)
    return 0 if result.passed else 1


def _fidelity(args: argparse.Namespace) -> int:
    import contextlib

    from planner.outfile import claimed

    from .fidelity import FidelityRequest, run_fidelity

    # --out held while both fly: a second fidelity into the same folder is refused.
    with claimed(args.out, "--out") if args.out else contextlib.nullcontext():
        return run_fidelity(FidelityRequest(args.source, args.against, args.embedded, args.speedup,
                                            args.against_speedup, args.out, args.check,
                                            args.embedded_autopilot))
