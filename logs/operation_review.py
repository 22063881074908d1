"""Review of an operation (several sorties or vehicles flown as one, issue 14): the
flights that `flighttest fly-operation` (or an operation scenario) recorded, read through
its `operation-summary.json` (docs/operations.md), with the planned operation
(`operation.json`, planner/operations/operation.py) beside it when it is in the same folder.

Per sortie and in total: Table 5.3's distance, time, battery and energy; planned
against flown time and battery at landing; the union coverage of every flight's camera
poses (Eq. 4.1 over the map, the nadir cone of the camera's FOV); every target's best
DRI over all flights; separation losses and the least separation. A map of the sorties
draws each vehicle in its own colour, the same colour `review` gives it in Rerun.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from planner.geometry.proxy import ProxyMap
from planner.jsontext import JsonTextError, read_text_bounded
from planner.outfile import write_text

from .dri import DRI_CLASSES, camera_views
from .errors import LogError
from .flightlog import read_flight
from .report import FlightSummary, summarize

SUMMARY_NAME = "operation-summary.json"
PLANNED_NAME = "operation.json"
MAX_SUMMARY_BYTES = 16 << 20   # a summary lists a few hundred flights
MAX_VIEWS_PER_FLIGHT = 4000   # camera poses per flight the coverage counts (evenly thinned)


@dataclass(frozen=True)
class OperationFlight:
    """One flight of the operation as the summary lists it."""

    name: str
    vehicle: int
    status: str
    mcap: Path | None          # None: never flown (its SITL did not start, or skipped)
    started_op_s: float | None
    ended_op_s: float | None
    battery_start_pct: float | None
    battery_landing_pct: float | None


@dataclass(frozen=True)
class OperationRun:
    """An operation-summary.json: how the operation flew."""

    path: Path
    mode: str
    passed: bool
    flights: tuple[OperationFlight, ...]
    separation: dict
    failures: tuple[str, ...] = ()


@dataclass(frozen=True)
class SortieRow:
    flight: OperationFlight
    summary: FlightSummary | None
    planned_time_s: float | None = None
    planned_landing_pct: float | None = None
    coverage_pct: float | None = None


@dataclass(frozen=True)
class OperationReview:
    run: OperationRun
    rows: tuple[SortieRow, ...]
    totals: dict = field(default_factory=dict)


def operation_summary_path(path: str | Path) -> Path | None:
    """The operation-summary.json that `path` is or holds (a run folder); None when it is
    neither (then it is a plain recording)."""
    path = Path(path)
    if path.is_dir():
        return path / SUMMARY_NAME if (path / SUMMARY_NAME).is_file() else None
    return path if path.name.endswith(".json") else None


def _number(value, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LogError(f"{where}: expected a number or null, got {value!r}")
    return float(value)


def read_operation_run(path: str | Path) -> OperationRun:
    """Read an operation-summary.json; LogError naming the file and field when broken."""
    path = Path(path)
    try:
        text = read_text_bounded(path, max_bytes=MAX_SUMMARY_BYTES, what="operation summary")
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except JsonTextError as exc:   # a FIFO, a device, too large, not UTF-8
        raise LogError(f"{path}: {exc}") from None
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise LogError(f"{path}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("flights"), list) or not doc["flights"]:
        raise LogError(f"{path}: not an operation summary: no 'flights' list (docs/operations.md)")
    flights = []
    for i, f in enumerate(doc["flights"]):
        where = f"{path.name}: flights[{i}]"
        if not isinstance(f, dict):
            raise LogError(f"{where}: expected an object")
        vehicle = f.get("vehicle")
        if isinstance(vehicle, bool) or not isinstance(vehicle, int) or vehicle < 1:
            raise LogError(f"{where}.vehicle: expected a vehicle number >= 1, got {vehicle!r}")
        mcap = f.get("mcap")
        if mcap is not None and (not isinstance(mcap, str) or not mcap):
            raise LogError(f"{where}.mcap: expected the recording's path or null, got {mcap!r}")
        mcap_path = None if mcap is None else Path(mcap)
        if mcap_path is not None and (not mcap_path.is_absolute() or not mcap_path.exists()):
            mcap_path = path.parent / mcap_path.name   # a run folder moved elsewhere (a CI artefact)
        flights.append(OperationFlight(
            name=str(f.get("name", f"flight {i + 1}")), vehicle=vehicle, status=str(f.get("status", "")),
            mcap=mcap_path, started_op_s=_number(f.get("started_op_s"), f"{where}.started_op_s"),
            ended_op_s=_number(f.get("ended_op_s"), f"{where}.ended_op_s"),
            battery_start_pct=_number(f.get("battery_start_pct"), f"{where}.battery_start_pct"),
            battery_landing_pct=_number(f.get("battery_landing_pct"), f"{where}.battery_landing_pct")))
    separation = doc.get("separation") if isinstance(doc.get("separation"), dict) else {}
    failures = tuple(str(x) for x in doc.get("failures", ()) if isinstance(x, str))
    return OperationRun(path, str(doc.get("mode", "")), bool(doc.get("passed", False)), tuple(flights),
                        separation, failures)


def planned_sorties(folder: Path) -> dict[str, dict]:
    """Mission name -> the planned sortie (expected time, battery at landing) from an
    operation.json beside the summary; {} when there is none or it is unreadable."""
    path = folder / PLANNED_NAME
    try:
        doc = json.loads(read_text_bounded(path, max_bytes=MAX_SUMMARY_BYTES, what="operation file"))
    except (OSError, ValueError):   # JsonTextError too: a FIFO or a device is no plan
        return {}
    out = {}
    for sortie in doc.get("sorties", []) if isinstance(doc, dict) else []:
        if isinstance(sortie, dict):
            for key in ("mission", "name", "plan"):
                if isinstance(sortie.get(key), str):
                    out[Path(sortie[key]).stem] = sortie
    return out


def flown_coverage(proxy: ProxyMap, summaries: Sequence[FlightSummary]) -> tuple[float | None, list[float | None]]:
    """Eq. 4.1 coverage (%) of the camera poses of all flights together, and of each
    flight alone (None where a flight has no camera or no poses)."""
    from planner.coverage.coverage import coverage   # scipy's spatial and sparse: only for an operation

    views_by_flight: list[np.ndarray | None] = []
    alpha = None
    for s in summaries:
        if s.camera is None:
            views_by_flight.append(None)
            continue
        alpha = alpha or s.camera.fov_deg
        try:
            views = camera_views(read_flight(s.path), proxy.origin).pos
        except LogError:
            views_by_flight.append(None)
            continue
        step = max(1, math.ceil(len(views) / MAX_VIEWS_PER_FLIGHT))
        airborne = views[::step]
        views_by_flight.append(airborne[airborne[:, 2] > 1.0])
    if alpha is None:
        return None, [None] * len(summaries)
    each = [None if v is None or not len(v) else coverage(proxy, v, alpha).percent for v in views_by_flight]
    present = [v for v in views_by_flight if v is not None and len(v)]
    union = coverage(proxy, np.vstack(present), alpha).percent if present else None
    return union, each


def review_operation(path: str | Path) -> OperationReview:
    """Read the operation at `path` (summary file or run folder) and every recording in it."""
    summary_path = operation_summary_path(path)
    if summary_path is None:
        raise LogError(f"{path}: not an operation (no {SUMMARY_NAME})")
    run = read_operation_run(summary_path)
    planned = planned_sorties(summary_path.parent)
    summaries = []
    for f in run.flights:
        flew = f.mcap is not None and f.mcap.is_file()
        summaries.append(summarize(f.mcap, label=f"v{f.vehicle} {f.name}") if flew else None)
    flown = [s for s in summaries if s is not None]
    proxy = next((s.proxy for s in flown if s.proxy is not None), None)
    union, each = flown_coverage(proxy, flown) if proxy is not None else (None, [None] * len(flown))
    coverage_of = dict(zip((id(s) for s in flown), each))
    rows = []
    for f, s in zip(run.flights, summaries):
        plan = planned.get(f.name, {})
        landing = plan.get("battery_at_landing")
        rows.append(SortieRow(f, s, planned_time_s=_maybe(plan.get("expected_time_s")),
                              planned_landing_pct=None if _maybe(landing) is None else 100.0 * float(landing),
                              coverage_pct=coverage_of.get(id(s)) if s is not None else None))
    return OperationReview(run, tuple(rows), _totals(run, flown, union))


def _maybe(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value) else None


def _sum(values) -> float | None:
    present = [v for v in values if v is not None]
    return float(sum(present)) if present else None


def _totals(run: OperationRun, flown: Sequence[FlightSummary], union: float | None) -> dict:
    starts = [f.started_op_s for f in run.flights if f.started_op_s is not None]
    ends = [f.ended_op_s for f in run.flights if f.ended_op_s is not None]
    best: dict[str, tuple[int, float, str]] = {}
    for s in flown:
        for r in s.dri:
            rank = DRI_CLASSES.index(r.dri_class)
            if r.target.name not in best or (rank, r.pixels) > best[r.target.name][:2]:
                best[r.target.name] = (rank, r.pixels, s.label)
    used = [f.battery_start_pct - f.battery_landing_pct for f in run.flights
            if f.battery_start_pct is not None and f.battery_landing_pct is not None]
    least = run.separation.get("least") if isinstance(run.separation.get("least"), dict) else None
    return {
        "flights": len(run.flights), "vehicles": len({f.vehicle for f in run.flights}),
        "completed": sum(f.status == "completed" for f in run.flights),
        "distance_m": _sum(s.metrics.distance_m for s in flown),
        "flight_time_s": _sum(s.metrics.mission_time_s for s in flown),
        "operation_time_s": (max(ends) - min(starts)) if starts and ends else None,
        "battery_used_pct": float(sum(used)) if used else None,
        "energy_kj": _sum(s.metrics.energy_kj for s in flown),
        "union_coverage_pct": union,
        "targets": {name: {"dri_class": DRI_CLASSES[rank], "pixels": px, "flight": label}
                    for name, (rank, px, label) in sorted(best.items())},
        "separation_losses": int(run.separation.get("losses", 0) or 0),
        "least_separation_m": _maybe(least.get("distance_m")) if least else None,
        "least_separation_horizontal_m": _maybe(least.get("horizontal_m")) if least else None,
        "least_separation_vertical_m": _maybe(least.get("vertical_m")) if least else None,
    }


def _fmt(value, spec: str, unit: str = "") -> str:
    return "—" if value is None else f"{value:{spec}}{unit}"


def _mmss(seconds: float | None) -> str:
    return "—" if seconds is None else f"{int(seconds // 60)}:{int(round(seconds % 60)):02d}"


def format_operation(review: OperationReview) -> str:
    """The sortie table and the operation's totals, as text."""
    head = ("sortie", "vehicle", "status", "distance (m)", "time", "planned time", "battery at landing (%)",
            "planned (%)", "energy (kJ)", "coverage (%)")
    lines = []
    for r in review.rows:
        m = r.summary.metrics if r.summary is not None else None
        lines.append((r.flight.name, str(r.flight.vehicle), r.flight.status,
                      _fmt(m and m.distance_m, ".0f"), _mmss(m and m.mission_time_s), _mmss(r.planned_time_s),
                      _fmt(r.flight.battery_landing_pct, ".1f"), _fmt(r.planned_landing_pct, ".1f"),
                      _fmt(m and m.energy_kj, ".1f"), _fmt(r.coverage_pct, ".2f")))
    widths = [max(len(h), *(len(row[i]) for row in lines)) for i, h in enumerate(head)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in lines]
    t = review.totals
    out.append("")
    out.append(f"operation ({review.run.mode}): {t['flights']} flight(s) on {t['vehicles']} vehicle(s), "
               f"{t['completed']} completed; {'PASSED' if review.run.passed else 'FAILED'}")
    out.append(f"total distance {_fmt(t['distance_m'], ',.0f', ' m')}, flight time {_mmss(t['flight_time_s'])}, "
               f"operation time {_mmss(t['operation_time_s'])}, battery used {_fmt(t['battery_used_pct'], '.1f', ' %')}"
               f" (sum over sorties), energy {_fmt(t['energy_kj'], '.1f', ' kJ')}")
    out.append(f"union coverage (Eq. 4.1, camera poses of every flight): {_fmt(t['union_coverage_pct'], '.2f', ' %')}")
    if t["targets"]:
        out.append("best DRI over all flights: " + ", ".join(
            f"{name} {d['dri_class']} ({d['pixels']:.0f} px, {d['flight']})" for name, d in t["targets"].items()))
    least = t["least_separation_m"]
    out.append(f"separation: {t['separation_losses']} loss(es); least "
               + ("— (never two vehicles in the air at once)" if least is None else
                  f"{least:.1f} m ({t['least_separation_horizontal_m']:.1f} m horizontal, "
                  f"{t['least_separation_vertical_m']:.1f} m vertical)"))
    out += [f"FAIL {f}" for f in review.run.failures]
    return "\n".join(out) + "\n"


def review_json(review: OperationReview) -> dict:
    return {"summary": str(review.run.path), "mode": review.run.mode, "passed": review.run.passed,
            "sorties": [{"name": r.flight.name, "vehicle": r.flight.vehicle, "status": r.flight.status,
                         "mcap": None if r.flight.mcap is None else str(r.flight.mcap),
                         "metrics": r.summary.metrics.as_dict() if r.summary is not None else None,
                         "planned_time_s": r.planned_time_s, "battery_landing_pct": r.flight.battery_landing_pct,
                         "planned_landing_pct": r.planned_landing_pct, "coverage_pct": r.coverage_pct}
                        for r in review.rows],
            "totals": review.totals, "failures": list(review.run.failures)}


def write_operation_report(review: OperationReview, out: Path) -> dict[str, Path]:
    """operation.txt, operation-review.json and sorties.png into `out`; file name -> path."""
    from .plots import operation_map   # matplotlib: only once a report is written

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        paths = {"operation.txt": out / "operation.txt", "operation-review.json": out / "operation-review.json"}
        write_text(paths["operation.txt"], format_operation(review))
        write_text(paths["operation-review.json"], json.dumps(review_json(review), indent=1))
        flown = [(r.summary, r.flight.vehicle) for r in review.rows if r.summary is not None]
        if flown:
            paths["sorties.png"] = operation_map(flown, out / "sorties.png")
    except OSError as exc:
        raise LogError(f"report --out {out}: cannot write: {exc.strerror or exc}") from None
    return paths
