"""Run a scenario: plan and fly every flight of every trial, one MCAP per flight in a
run folder, then the side-by-side report, plots and Rerun recording (logs) and the
criteria verdicts in the same folder.

Run folder: <out>/<scenario>-<UTC timestamp>/ with t<trial>-<label>.mcap, scenario.json,
the report files logs writes, flights.rrd, verdicts.txt and run.json. The report and
the Rerun recording cover the first trial's flights (a campaign's own aggregate
report, e.g. Table 4.1, covers every trial).

An interrupted run (a stop signal, flighttest.interrupts) still leaves its folder whole:
the flights under way make themselves safe and close their recordings ("aborted"), and
the verdicts, run.json and report cover the flights that finished, the others listed as
aborted; then the cancellation goes on (the console script exits 128 + the signal).
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import json
import os
from pathlib import Path

from flighttest.backends import BACKENDS

from logs.html_report import write_html
from logs.report import write_report
from logs.review import write_rerun
from planner.outfile import write_text

from .criteria import judge, with_defaults
from .definition import Scenario, ScenarioError
from .executors import LocalExecutor
from .jobs import FlightJob, FlightOutcome, interrupted_reason, unstarted_outcome
from .progress import RunProgress
from .run_folder import RunResult, make_run_dir, preflight, write_run_json, write_verdicts  # noqa: F401 (re-exported)


class _KeepingOutcomes:
    """An executor's events, passed on to the progress display; keeps each finished
    job's outcome for the report of an interrupted run."""

    def __init__(self, events):
        self.events, self.outcomes = events, {}

    def started(self, job: FlightJob) -> None:
        self.events.started(job)

    def progress(self, key: str, stage: str, detail) -> None:
        self.events.progress(key, stage, detail)

    def finished(self, job: FlightJob, outcome: FlightOutcome) -> None:
        self.outcomes[job.key] = outcome
        self.events.finished(job, outcome)


def flight_jobs(scenario: Scenario, run_dir: Path) -> list[FlightJob]:
    scenario_json = json.dumps(scenario.as_dict(), indent=1)
    return [FlightJob(scenario.name, trial, spec, scenario.map, scenario.sitl, scenario.targets,
                      scenario.launch_xy, run_dir, scenario_json)
            for trial in range(scenario.trial_count) for spec in scenario.flights_for(trial)]


# Flights at once per usable CPU core, unless told otherwise (`run --uncapped-jobs`).
# Each embedded flight is a simulator process plus its share of the one harness process;
# 4 per core flew without telemetry gaps over 0.5 s (bench/load.py), while twice that on
# 2 cores overloaded the host: simulators slowed to a fraction of their speed-up and
# protocol exchanges missed their vehicle-time deadlines.
JOBS_PER_CORE = 4
# Worker threads per concurrent flight for the event loop's default executor: every
# blocking MAVSDK call (the asyncio binding runs each in that executor) holds one until
# the autopilot answers, and the default (cores + 4) queued one flight's calls behind
# another's.
THREADS_PER_FLIGHT = 8


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not on Linux
        return os.cpu_count() or 1


def max_jobs() -> int:
    """The most flights `run` flies at once on this machine by default."""
    return JOBS_PER_CORE * usable_cores()


def concurrency(scenario: Scenario, jobs: int, *, capped: bool = True) -> int:
    """Flights at once: `jobs` where every flight gets its own SITL instance (embedded,
    containers) — at most `max_jobs()` unless not `capped` — and one for an autopilot
    given by URL (there is only that vehicle)."""
    if scenario.sitl.backend not in BACKENDS:
        return 1
    return min(jobs, max_jobs()) if capped else jobs


def provide_threads(flights: int) -> None:
    """Give the running event loop's default executor enough threads for `flights`
    flights at once (see THREADS_PER_FLIGHT)."""
    wanted = THREADS_PER_FLIGHT * flights + (os.cpu_count() or 1) + 4
    loop = asyncio.get_running_loop()
    current = getattr(loop, "_default_executor", None)   # asyncio keeps no public getter
    if current is None or getattr(current, "_max_workers", 0) < wanted:
        loop.set_default_executor(concurrent.futures.ThreadPoolExecutor(
            max_workers=wanted, thread_name_prefix="flighttest-mavsdk"))


async def run_scenario(scenario: Scenario, *, out: Path = Path("runs"), jobs: int = 2, executor=None,
                       progress: bool = True, live=None) -> RunResult:
    """Fly the scenario and write its run folder; `RunResult.passed` says whether
    every flight met every criterion (the CLI exits non-zero otherwise). An operation
    (`scenario.operation`) is flown by scenarios.operation_run. `live` (a
    flighttest.live LiveFeed): each flight streamed under /<its file stem>, with the
    local executor only (a worker process has no way to this process's viewer)."""
    if scenario.operation is not None:
        from .operation_run import run_operation_scenario

        return await run_operation_scenario(scenario, out=Path(out), progress=progress, live=live)
    executor = executor or LocalExecutor(concurrency(scenario, jobs))
    if live is not None:
        if not isinstance(executor, LocalExecutor):
            raise ScenarioError("--live streams the flights flown in this process: use --executor local")
        executor.live = live
    await preflight(scenario)
    run_dir = make_run_dir(Path(out), scenario.name)
    write_text(run_dir / "scenario.json", json.dumps(scenario.as_dict(), indent=1))
    todo = flight_jobs(scenario, run_dir)
    if isinstance(executor, LocalExecutor):   # its flights share this event loop's threads
        provide_threads(executor.jobs)
    with RunProgress(scenario.name, len(todo), live=None if progress else False) as shown:
        events = _KeepingOutcomes(shown)
        try:
            outcomes = await executor.run(todo, events)
        except asyncio.CancelledError as cancelled:
            why = interrupted_reason(cancelled)
            partial = [events.outcomes.get(job.key) or unstarted_outcome(job, why) for job in todo]
            finished = sum(o.status != "aborted" for o in partial)
            finish_run(scenario, todo, partial, run_dir, interrupted=why)
            shown.note(f"run {why}: verdicts and report of the {finished} finished flight(s) of "
                       f"{len(todo)} in {run_dir}")
            raise
    return finish_run(scenario, todo, outcomes, run_dir)


def finish_run(scenario: Scenario, todo: list[FlightJob], outcomes: list[FlightOutcome], run_dir: Path, *,
               interrupted: str | None = None) -> RunResult:
    """Judge every flight and write the report, verdicts.txt and run.json. Where the disk
    refuses them, what they began is taken away again (the flights' recordings stay)
    and the OSError names the run folder."""
    before = set(run_dir.rglob("*"))
    try:
        return _judge_and_write(scenario, todo, outcomes, run_dir, interrupted)
    except OSError as exc:
        for path in sorted(set(run_dir.rglob("*")) - before, reverse=True):
            with contextlib.suppress(OSError):
                (path.rmdir if path.is_dir() else path.unlink)()
        raise OSError(exc.errno, f"{exc.strerror} (the flights' recordings are kept; the report, verdicts.txt and "
                                 "run.json were not written)", str(run_dir)) from None


def _judge_and_write(scenario: Scenario, todo: list[FlightJob], outcomes: list[FlightOutcome], run_dir: Path,
                     interrupted: str | None) -> RunResult:
    verdicts = []
    for outcome, spec in zip(outcomes, [j.spec for j in todo]):
        trial = [o for o in outcomes if o.trial == outcome.trial]
        verdicts.append((outcome, tuple(judge(outcome, trial, with_defaults((*scenario.criteria, *spec.criteria))))))

    files = write_flight_reports(scenario, [o for o in outcomes if o.trial == 0], run_dir)
    try:
        files.update(scenario.write_extra_report(list(outcomes), run_dir))
    except Exception as exc:
        if interrupted is None:
            raise
        # a campaign's aggregate may not make sense of a part: the verdicts come first
        files["report_error"] = f"{type(exc).__name__}: {exc}"
    result = RunResult(scenario.name, run_dir, tuple(outcomes), tuple(verdicts), files, interrupted)
    files["verdicts"] = write_verdicts(result, run_dir / "verdicts.txt")
    summaries = [s for o in outcomes if o.trial == 0 for s in o.summaries]
    if summaries:
        files["report.html"] = write_html(
            summaries, run_dir / "report.html", images=[p for p in files.values() if isinstance(p, Path)],
            seed_reference=scenario.reference,
            title=f"scenario {scenario.name}: {'PASS' if result.passed else 'FAIL'}",
            verdicts=[(f"{o.label}#{o.trial}", o.status, [(v.criterion, v.passed, v.detail) for v in vs])
                      for o, vs in result.verdicts])
    files["run"] = write_run_json(result, run_dir / "run.json")
    return result


def write_flight_reports(scenario: Scenario, outcomes: list[FlightOutcome], run_dir: Path) -> dict:
    """logs' side-by-side report and plots, and the Rerun recording, of the flights
    that were summarised. A report that cannot be written is noted in
    files["report_error"]; the verdicts stand regardless."""
    summaries = [s for o in outcomes for s in o.summaries]   # a flight flown in sorties: one column each
    files: dict = {}
    if not summaries:
        return files
    try:
        files.update(write_report(summaries, run_dir, seed_reference=scenario.reference))
        rrd = write_rerun([s.path for s in summaries], save=run_dir / "flights.rrd", summaries=summaries)
        if rrd:
            files["rerun"] = Path(rrd)
    except Exception as exc:  # a broken report must not hide which flights passed
        files["report_error"] = f"{type(exc).__name__}: {exc}"
    return files


