"""A run's folder and its record, shared by the flight runner (scenarios.runner) and
the operation runner (scenarios.operation_run): the folder claimed per run, the
pre-flight check of the backend, the RunResult and its verdicts.txt and run.json."""
from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from flighttest.backends import BACKENDS, CONTAINERS, require_container_engine
from flighttest.connection import check_url
from planner.outfile import write_text

from .criteria import Verdict
from .definition import Scenario
from .jobs import FlightOutcome


@dataclass(frozen=True)
class RunResult:
    scenario: str
    run_dir: Path
    outcomes: tuple[FlightOutcome, ...]
    verdicts: tuple[tuple[FlightOutcome, tuple[Verdict, ...]], ...]
    files: dict
    interrupted: str | None = None   # why the run stopped early ("interrupted by SIGTERM")

    @property
    def passed(self) -> bool:
        """No criterion failed, the run was not stopped, and every flight was at least
        planned and flown: a flight that could not be (status "error", e.g. a map the
        planner refuses) fails the scenario even where no criterion speaks of it."""
        return self.interrupted is None and not self._errors() and \
            all(v.passed for _, vs in self.verdicts for v in vs)

    def _errors(self) -> list[str]:
        return [f"{o.label}#{o.trial}: not flown — {o.stage}: {o.reason}" for o, _ in self.verdicts
                if o.status == "error"]

    @property
    def failures(self) -> list[str]:
        stopped = [f"run {self.interrupted}"] if self.interrupted else []
        return stopped + self._errors() + [f"{o.label}#{o.trial}: {v.criterion} — {v.detail}"
                                           for o, vs in self.verdicts for v in vs if not v.passed]


def make_run_dir(out: Path, name: str) -> Path:
    """A new folder for one run: mkdir without exist_ok is the claim, so two runs started
    in the same second (even in two processes) get a folder each."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        run_dir = out / (f"{name}-{stamp}" if k == 1 else f"{name}-{stamp}-{k}")
        try:
            run_dir.mkdir()
            return run_dir
        except FileExistsError:
            continue
    raise FileExistsError(f"{out}: no free run folder name for {name}-{stamp}")


async def preflight(scenario: Scenario) -> None:
    """Fail before any planning when the backend cannot run here (BackendUnavailable,
    BadUrl: messages for the user)."""
    if scenario.sitl.backend in CONTAINERS:
        await require_container_engine()
    elif scenario.sitl.backend not in BACKENDS:
        check_url(scenario.sitl.backend)


def write_verdicts(result: RunResult, path: Path) -> Path:
    if result.interrupted:
        finished = sum(o.status != "aborted" for o in result.outcomes)
        lines = [f"scenario {result.scenario}: INTERRUPTED ({result.interrupted}): {finished} of "
                 f"{len(result.outcomes)} flight(s) finished"]
    else:
        lines = [f"scenario {result.scenario}: {'PASS' if result.passed else 'FAIL'}"]
    for outcome, verdicts in result.verdicts:
        lines.append(f"{outcome.label}#{outcome.trial}  {outcome.status}"
                     + (f" ({outcome.stage}: {outcome.reason})" if outcome.status in ("error", "aborted") else ""))
        lines += [f"  sortie {p.label.rsplit(' ', 1)[-1]}  {p.status}  {p.mcap_path.name if p.mcap_path else ''}"
                  + (f" ({p.reason})" if p.reason else "") for p in outcome.sorties]
        lines += [f"  {'ok  ' if v.passed else 'FAIL'} {v.criterion}: {v.detail}" for v in verdicts]
    write_text(path, "\n".join(lines) + "\n")
    return path


def write_run_json(result: RunResult, path: Path) -> Path:
    data = {"scenario": result.scenario, "passed": result.passed, "interrupted": result.interrupted,
            "failures": result.failures,
            "files": {k: str(v) for k, v in result.files.items()},
            "flights": [{"label": o.label, "trial": o.trial, "algorithm": o.algorithm, "status": o.status,
                         "reason": o.reason, "stage": o.stage, "mcap": str(o.mcap_path) if o.mcap_path else None,
                         **({"sorties": [{"label": p.label, "status": p.status, "reason": p.reason,
                                          "mcap": str(p.mcap_path) if p.mcap_path else None, "facts": p.facts}
                                         for p in o.sorties]} if o.sorties else {}),
                         "wall_time_s": round(o.wall_time_s, 2), "plan": o.plan, "facts": o.facts,
                         "verdicts": [{"criterion": v.criterion, "passed": v.passed, "detail": v.detail}
                                      for v in vs]}
                        for o, vs in result.verdicts]}
    write_text(path, json.dumps(data, indent=1, default=str))
    return path
