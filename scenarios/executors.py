"""Executors: how a runner gets its flight jobs done.

An executor has one coroutine, `run(jobs, events) -> list[FlightOutcome]` (outcomes
in job order), and tells `events` when a job starts, reports progress and finishes
(a job cancelled part way, by a stop signal, finishes "aborted" before the
cancellation goes on).

- `LocalExecutor` (default) flies `jobs` flights at a time in this event loop, each
  on its own SITL instance number (and so its own ports); it reports every
  waypoint of every flight.
- `FuturesExecutor` hands each job to any `concurrent.futures.Executor`: a local
  `ProcessPoolExecutor`, or a cluster's: Dask's `distributed.Client(...).get_executor()`
  is one; for Ray, an Executor whose `submit` returns
  `ray.remote(run_job_blocking).remote(job, i).future()` is another. Jobs are
  self-contained (scenarios.jobs), so a worker only needs this package installed
  and the run folder on a file system that every worker and the runner share.
  It reports job starts and ends, not waypoints.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import multiprocessing
import signal
from typing import Protocol, Sequence

from flighttest.interrupts import STOP_SIGNALS

from .definition import ScenarioError
from .jobs import FlightJob, FlightOutcome, interrupted_outcome, run_job, run_job_blocking


class Events(Protocol):
    def started(self, job: FlightJob) -> None: ...
    def progress(self, key: str, stage: str, detail) -> None: ...
    def finished(self, job: FlightJob, outcome: FlightOutcome) -> None: ...


async def _run_in_slots(jobs: Sequence[FlightJob], slots: int, events: Events, fly) -> list[FlightOutcome]:
    """Run `fly(job, instance)` for every job, at most `slots` at a time; each running
    job holds one SITL instance number, so concurrent flights never share ports."""
    if slots < 1:
        raise ScenarioError(f"--jobs must be >= 1, got {slots}")
    instances: asyncio.Queue[int] = asyncio.Queue()
    for i in range(slots):
        instances.put_nowait(i)

    async def one(job: FlightJob) -> FlightOutcome:
        instance = await instances.get()
        try:
            events.started(job)
            try:
                outcome = await fly(job, instance)
            except asyncio.CancelledError as cancelled:  # a stop signal: the run reports it aborted
                events.finished(job, interrupted_outcome(job, cancelled))
                raise
            events.finished(job, outcome)
            return outcome
        finally:
            instances.put_nowait(instance)

    tasks = [asyncio.ensure_future(one(j)) for j in jobs]
    try:
        return list(await asyncio.gather(*tasks))
    except asyncio.CancelledError:
        # gather gives up at the first job it sees cancelled (one still planning, say) while
        # the others are still making their vehicles safe: let them finish that first.
        await asyncio.wait(tasks)
        raise


class LocalExecutor:
    """`jobs` concurrent flights in this event loop (2 suits a 2-core machine: the
    embedded SITL of each flight runs in its own process)."""

    def __init__(self, jobs: int = 2, live=None):
        self.jobs = jobs
        self.live = live   # a flighttest.live LiveFeed every flight taps under /<its file stem>

    async def run(self, jobs: Sequence[FlightJob], events: Events) -> list[FlightOutcome]:
        def tap(job):
            return self.live.tap(f"/{job.file_stem}") if self.live is not None else None

        return await _run_in_slots(jobs, self.jobs, events,
                                   lambda job, i: run_job(job, instance=i, progress=events.progress,
                                                          stream_share=1.0 / self.jobs, live=tap(job)))


class FuturesExecutor:
    """Jobs through a `concurrent.futures.Executor`, at most `slots` in flight."""

    def __init__(self, pool: concurrent.futures.Executor, slots: int):
        self.pool, self.slots = pool, slots

    async def run(self, jobs: Sequence[FlightJob], events: Events) -> list[FlightOutcome]:
        try:
            return await _run_in_slots(jobs, self.slots, events,
                                       lambda job, i: asyncio.wrap_future(_submit(self.pool, job, i)))
        except asyncio.CancelledError:
            if isinstance(self.pool, concurrent.futures.ProcessPoolExecutor):
                # A running job cannot be cancelled through its future: pass the stop on to
                # the workers, which make their vehicles safe and close their recordings
                # (run_job_blocking) while the pool is joined at exit.
                for worker in multiprocessing.active_children():
                    worker.terminate()
            raise


def _submit(pool: concurrent.futures.Executor, job: FlightJob, instance: int) -> concurrent.futures.Future:
    """run_job_blocking(job, instance) submitted to `pool`. A local pool starts a worker
    here when it needs one: with the stop signals blocked, which the worker inherits and
    keeps until _worker_signals has set its own."""
    if not isinstance(pool, concurrent.futures.ProcessPoolExecutor):
        return pool.submit(run_job_blocking, job, instance)
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        return pool.submit(run_job_blocking, job, instance)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _worker_signals() -> None:
    """A local pool worker's stop signals (its initializer). Ctrl-C in a terminal reaches
    the whole process group, workers too: one starting up or waiting for a job printed
    a KeyboardInterrupt traceback beside the runner's one line. A worker ignores SIGINT
    (the runner decides, and passes the stop on as SIGTERM, which a flight under way
    takes to bring its vehicle home: run_job_blocking) and dies quietly of SIGTERM or
    SIGHUP between flights, their default action."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def process_pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    """A local process pool whose workers start afresh ("spawn"): a forked worker inherits
    the parent's numba thread pool mid-use (the planner's ray caster runs on every core)
    and is killed by it, which the pool reports as BrokenProcessPool."""
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                                  initializer=_worker_signals)


def make_executor(spec: str, jobs: int):
    """Executor named on the command line: "local" (default), "processes" (a local
    process pool of `jobs` workers) or "dask:ADDRESS" (an existing Dask scheduler,
    e.g. dask:tcp://10.0.0.5:8786; needs the `distributed` package)."""
    if spec == "local":
        return LocalExecutor(jobs)
    if spec == "processes":
        return FuturesExecutor(process_pool(jobs), jobs)
    if spec.startswith("dask:"):
        try:
            from distributed import Client
        except ImportError:
            raise ScenarioError("--executor dask: needs the 'distributed' package (pip install distributed)") from None
        client = Client(spec.removeprefix("dask:"))
        return FuturesExecutor(client.get_executor(), jobs)
    raise ScenarioError(f"--executor {spec!r}: use local, processes or dask:ADDRESS")
