"""An operation scenario (Scenario.operation, issue 14) top to bottom: plan the one
flight, split it into sorties that each fit the battery (planner/operations/sorties.py), write
them (operation.json and a .plan / .waypoints per sortie), fly them as one operation
(flighttest/operation_flight.py: one vehicle with battery swaps, or several at once
watched for separation), then review it (logs/operation_review.py) and judge it.

Every sortie is a flight of the run: the scenario's criteria judge each, as they judge
a flight of any scenario. The operation adds its own verdicts, on a row "operation":
every sortie landed with the reserve left, no loss of separation, and (when asked) the
union coverage of all flights.
"""
from __future__ import annotations

import asyncio
import dataclasses
import json
import time
from pathlib import Path

from rich.console import Console

from flighttest.operation_flight import OperationFlight, fly_operation
from flighttest.progress import OperationDisplay
from flighttest.separation import Thresholds
from logs.html_report import write_html
from logs.operation_review import format_operation, review_operation, write_operation_report
from logs.colours import vehicle_colour
from logs.report import write_report
from logs.review import write_rerun
from planner.maps.mapfile import dumps_map
from planner.mission.mission import with_capture
from planner.operations.operation import Operation, write_operation
from planner.operations.sorties import plan_sorties
from planner.outfile import write_text
from planner.pipeline import plan_mission
from planner.vehicle.camera import Capture

from .criteria import Verdict, judge
from .definition import Scenario
from .jobs import FlightOutcome, facts_of
from .mapsource import resolve_map
from .run_folder import RunResult, make_run_dir, preflight, write_run_json, write_verdicts

BATTERY_SLACK_PCT = 1.0   # the battery gauge's own resolution: 1 % steps


def plan_operation(scenario: Scenario):
    """(proxy, PlanResult, Operation) of the scenario's one flight split into sorties."""
    spec, op = scenario.flights[0], scenario.operation
    proxy = resolve_map(scenario.map, 0)
    constraints = spec.constraints(proxy)
    planned = plan_mission(proxy, constraints, spec.planned_algorithm, solver=spec.solver,
                           launch_xy=op.homes[0], cruise_speed_ms=spec.cruise_speed_ms,
                           name=f"{scenario.name}-{spec.label}", options=dict(spec.options))
    if spec.camera_model is not None:   # gimbal down and video over the survey, as a scenario flight
        planned = dataclasses.replace(planned, mission=with_capture(planned.mission, spec.camera_model,
                                                                    Capture("video")))
    operation = plan_sorties(planned, proxy, constraints, list(op.homes), vehicle=scenario.sitl.vehicle,
                             reserve=op.reserve, k=op.sorties, vehicles=op.vehicles, name=scenario.name)
    return proxy, planned, operation


async def run_operation_scenario(scenario: Scenario, *, out: Path = Path("runs"),
                                 progress: bool = True, live=None) -> RunResult:
    """Plan, split, fly, review and judge the operation into a run folder."""
    await preflight(scenario)
    run_dir = make_run_dir(Path(out), scenario.name)
    write_text(run_dir / "scenario.json", json.dumps(scenario.as_dict(), indent=1))
    console = Console(stderr=True)
    started = time.monotonic()
    proxy, planned, operation = await asyncio.to_thread(plan_operation, scenario)
    files: dict = {"operation": write_operation(operation, run_dir)}
    map_path = run_dir / "map.json"
    write_text(map_path, dumps_map(proxy))
    console.print(f"{scenario.name}: {planned.mission.n} waypoints in {operation.k} sortie(s) on "
                  f"{scenario.operation.vehicles} vehicle(s) (lower bound {operation.lower_bound_k}); "
                  f"flying {scenario.operation.mode}", highlight=False)
    attachments = {"scenario.json": json.dumps(scenario.as_dict()).encode()}
    if scenario.targets:
        attachments["targets.json"] = json.dumps([t.record(proxy.origin) for t in scenario.targets]).encode()
    flights = [OperationFlight(s.file_stem, s.vehicle, s.mission, s.start_s) for s in operation.sorties]
    s = scenario.sitl
    display = OperationDisplay(console) if progress else None
    with display or _Quiet():
        flown = await fly_operation(
            flights, mode=scenario.operation.mode, out_dir=run_dir, backend=s.backend, speedup=s.speedup,
            vehicle_profile=s.vehicle, autopilot=s.autopilot, map_path=map_path, attachments=attachments,
            thresholds=Thresholds(scenario.operation.separation_horizontal_m,
                                  scenario.operation.separation_vertical_m),
            progress=display.progress if display else None, say=display.say if display else None,
            name=scenario.name, gcs=s.gcs, live=live)
    review = await asyncio.to_thread(review_operation, run_dir)
    outcomes = _outcomes(scenario, review, proxy, time.monotonic() - started)
    verdicts = [(o, tuple(judge(o, outcomes, (*scenario.criteria, *scenario.flights[0].criteria))))
                for o in outcomes]
    summary_row = FlightOutcome("operation", 0, planned.mission.algorithm,
                                "completed" if flown.passed else "failed", "; ".join(flown.failures), "operation")
    verdicts.append((summary_row, tuple(operation_verdicts(scenario, operation, review))))
    files.update(_reports(scenario, review, run_dir))
    result = RunResult(scenario.name, run_dir, tuple(outcomes), tuple(verdicts), files, flown.interrupted)
    files["verdicts"] = write_verdicts(result, run_dir / "verdicts.txt")
    files["run"] = write_run_json(result, run_dir / "run.json")
    return result


class _Quiet:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None


def _outcomes(scenario: Scenario, review, proxy, wall_s: float) -> list[FlightOutcome]:
    """Each sortie as a flight outcome, with the facts the scenario's criteria judge."""
    from logs.flightlog import read_flight

    spec = scenario.flights[0]
    outcomes = []
    for row in review.rows:
        f = row.flight
        facts: dict = {}
        if row.summary is not None:
            facts = facts_of(read_flight(f.mcap), row.summary)
        facts["battery_landing_pct"] = f.battery_landing_pct
        if row.coverage_pct is not None:
            facts["coverage_pct"] = row.coverage_pct
        outcomes.append(FlightOutcome(f"v{f.vehicle} {f.name}", 0, spec.planned_algorithm, f.status, "",
                                      "flying", f.mcap if f.mcap is not None and f.mcap.exists() else None,
                                      facts, row.summary,
                                      wall_time_s=wall_s))
    return outcomes


def operation_verdicts(scenario: Scenario, operation: Operation, review) -> list[Verdict]:
    """The operation's own checks: every sortie lands with the planned reserve, no two
    vehicles lose separation, every viewpoint is flown once, and the union coverage."""
    spec = scenario.operation
    reserve_pct = 100.0 * spec.reserve
    verdicts = []
    for row in review.rows:
        got = row.flight.battery_landing_pct
        ok = got is not None and got >= reserve_pct - BATTERY_SLACK_PCT
        verdicts.append(Verdict(f"{row.flight.name} battery at landing >= {reserve_pct:g} %", ok,
                                "no battery reading" if got is None else
                                f"{got:.1f} % (planned {row.planned_landing_pct:.1f} %)"
                                if row.planned_landing_pct is not None else f"{got:.1f} %"))
    visited = sorted(i for s in operation.sorties for i in s.viewpoints)
    verdicts.append(Verdict("every viewpoint in exactly one sortie", visited == sorted(set(visited)),
                            f"{len(visited)} visits of {len(set(visited))} viewpoints in {operation.k} sortie(s)"))
    t = review.totals
    least = t["least_separation_m"]
    verdicts.append(Verdict("no loss of separation", t["separation_losses"] == 0,
                            f"{t['separation_losses']} loss(es); least separation "
                            + ("— (never two in the air at once)" if least is None else f"{least:.1f} m")))
    if spec.coverage_min is not None:
        got = t["union_coverage_pct"]
        verdicts.append(Verdict(f"union coverage >= {spec.coverage_min:g} %",
                                got is not None and got >= spec.coverage_min,
                                "no camera poses" if got is None else f"{got:.2f} %"))
    return verdicts


def _reports(scenario: Scenario, review, run_dir: Path) -> dict:
    """The operation report, the side-by-side report of the sorties, one Rerun
    recording (a colour per vehicle) and the HTML page."""
    files: dict = {}
    flown = [r for r in review.rows if r.summary is not None]
    summaries = [r.summary for r in flown]
    try:
        files.update(write_operation_report(review, run_dir))
        if summaries:
            files.update(write_report(summaries, run_dir))
            files["rerun"] = write_rerun([s.path for s in summaries], save=run_dir / "flights.rrd",
                                         summaries=summaries,
                                         colours=[vehicle_colour(r.flight.vehicle) for r in flown])
            files["report.html"] = write_html(
                summaries, run_dir / "report.html", images=[p for p in files.values() if Path(p).suffix == ".png"],
                title=f"operation {scenario.name}", preface=format_operation(review))
    except Exception as exc:  # a broken report must not hide which sorties passed
        files["report_error"] = f"{type(exc).__name__}: {exc}"
    return files

