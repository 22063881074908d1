"""Progress of a run: flights started / done / failed, and each running flight's
stage and current waypoint. A live rich table on a terminal; one plain line per
start and finish otherwise (CI logs)."""
from __future__ import annotations

import math
import time

from rich.console import Console
from rich.live import Live
from rich.table import Table

from flighttest.progress import distance_text, left_text

from .jobs import FlightJob, FlightOutcome


class RunProgress:
    """The `Events` sink of an executor (scenarios.executors)."""

    def __init__(self, scenario: str, total: int, *, console: Console | None = None, live: bool | None = None):
        self.scenario, self.total = scenario, total
        self.console = console or Console(stderr=True)
        self.started_n = self.done_n = self.failed_n = 0
        self.running: dict[str, dict] = {}
        self._live = Live(console=self.console, refresh_per_second=4, transient=True) \
            if (self.console.is_terminal if live is None else live) else None
        self._t0 = time.monotonic()

    def __enter__(self) -> RunProgress:
        if self._live:
            self._live.start()
            self._live.update(self._table())
        return self

    def __exit__(self, *exc) -> None:
        if self._live:
            self._live.stop()

    def started(self, job: FlightJob) -> None:
        self.started_n += 1
        self.running[job.key] = {"stage": "starting", "waypoint": "", "mode": "", "battery": "", "flown": "",
                                 "left": ""}
        self._say(f"started {job.key}")

    def progress(self, key: str, stage: str, detail) -> None:
        row = self.running.get(key)
        if row is None:
            return
        row["stage"] = stage
        if detail is not None:  # a flighttest ProgressEvent: what the vehicle is doing
            row["stage"] = detail.doing
            if detail.total:
                row["waypoint"] = f"{detail.waypoint}/{detail.total}"
            row["mode"] = detail.mode
            if math.isfinite(detail.battery_pct):
                row["battery"] = f"{detail.battery_pct:.0f} %"
            row["flown"] = distance_text(detail.flown_m)
            row["left"] = left_text(detail)
        self._refresh()

    def finished(self, job: FlightJob, outcome: FlightOutcome) -> None:
        self.running.pop(job.key, None)
        if outcome.status == "completed":
            self.done_n += 1
        else:
            self.failed_n += 1
        self._say(f"finished {job.key}: {outcome.status}" + (f" ({outcome.reason})" if outcome.reason else ""))

    def note(self, line: str) -> None:
        """A line about the run itself (e.g. that it was interrupted)."""
        self._say(line)

    def headline(self) -> str:
        return (f"{self.scenario}: {self.started_n}/{self.total} started, {self.done_n} done, "
                f"{self.failed_n} failed, {time.monotonic() - self._t0:.0f} s")

    def _say(self, line: str) -> None:
        if self._live:
            self._live.console.print(line, markup=False, soft_wrap=True)
            self._refresh()
        else:
            self.console.print(f"[{self.headline()}] {line}", highlight=False, markup=False, soft_wrap=True)

    def _refresh(self) -> None:
        if self._live:
            self._live.update(self._table())

    def _table(self) -> Table:
        table = Table(title=self.headline(), title_justify="left", expand=False)
        for column in ("flight", "doing", "waypoints", "mode", "battery", "flown", "left"):
            table.add_column(column)
        for key, row in self.running.items():
            table.add_row(key, row["stage"], row["waypoint"], row["mode"], row["battery"], row["flown"], row["left"])
        return table
