"""Flights side by side, in the shape of Table 5.3 (and targets as in Table 5.2).

Columns are the flights, grouped by camera field of view; the best value of each row
within a group is marked with `*` (lowest distance, time and battery; highest DRI
shares), as the seed marks it in bold.

A recording with holes in its telemetry (`telemetry_gap` events, or the outcome
`degraded`: docs/mcap-format.md) is flagged DEGRADED under the table, with its gaps:
its metrics interpolate across time nobody recorded.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from planner.geometry.proxy import ProxyMap
from planner.outfile import write_text, written
from planner.vehicle.camera import Camera

from .clearance import TrackClearance, track_clearance
from .dri import DRI_CLASSES, TargetResult, camera_views, dri_table
from .errors import LogError
from .flightlog import FlightLog, read_flight
from .flown_coverage import FlownCoverage, flown_coverage
from .metrics import FlightMetrics, flight_metrics, mmss
from .planned import planned_path, planned_visibility, planned_zones, rule_label
from .targets import Target
from .track import FlightSeries, flight_series, home_origin

# Table 5.3 of the seed, keyed like report columns: "<fov>/<algorithm>".
TABLE_5_3 = {
    "46/lawn": {"distance_m": 3130, "mission_time_s": 17 * 60 + 20, "avg_speed_ms": 2.92,
                "battery_used_pct": 66, "detectable_pct": 100, "recognizable_pct": 20,
                "identifiable_pct": 20},
    "46/vwsga": {"distance_m": 2141, "mission_time_s": 12 * 60 + 31, "avg_speed_ms": 1.22,
                 "battery_used_pct": 48, "detectable_pct": 100, "recognizable_pct": 10,
                 "identifiable_pct": 10},
    "46/vwsga+": {"distance_m": 1720, "mission_time_s": 10 * 60 + 59, "avg_speed_ms": 1.81,
                  "battery_used_pct": 42, "detectable_pct": 100, "recognizable_pct": 30,
                  "identifiable_pct": 20},
    "85/lawn": {"distance_m": 1792, "mission_time_s": 8 * 60 + 5, "avg_speed_ms": 3.69,
                "battery_used_pct": 31, "detectable_pct": 100, "recognizable_pct": 100,
                "identifiable_pct": 100},
    "85/vwsga": {"distance_m": 1300, "mission_time_s": 8 * 60 + 8, "avg_speed_ms": 1.75,
                 "battery_used_pct": 31, "detectable_pct": 100, "recognizable_pct": 100,
                 "identifiable_pct": 100},
    "85/vwsga+": {"distance_m": 1261, "mission_time_s": 7 * 60 + 20, "avg_speed_ms": 2.39,
                  "battery_used_pct": 28, "detectable_pct": 100, "recognizable_pct": 100,
                  "identifiable_pct": 100},
}
# The seed's lawnmower was QGroundControl's survey at 70 % side overlap and its VWSGA was
# capped at 245 m AMSL (Table 5.1): the columns named after what our flights ran match them.
TABLE_5_3.update({f"{fov}/{ours}": TABLE_5_3[f"{fov}/{seed}"] for fov in (46, 85)
                  for ours, seed in (("lawn70", "lawn"), ("vwsga-capped", "vwsga"))})


@dataclass(frozen=True)
class Row:
    key: str
    title: str
    best: str | None  # "min", "max" or None (not a goal)
    fmt: str = "{:.0f}"

    def show(self, value: float | None) -> str:
        if value is None:
            return "-"
        return mmss(value) if self.key == "mission_time_s" else self.fmt.format(value)


# Table 5.3's rows, then the Table 4.1 measures the recording allows.
ROWS = (
    Row("distance_m", "distance (m)", "min"),
    Row("mission_time_s", "time (mm:ss)", "min"),
    Row("avg_speed_ms", "avg speed (m/s)", None, "{:.2f}"),
    Row("battery_used_pct", "battery used (%)", "min"),
    Row("detectable_pct", "detectable (%)", "max"),
    Row("recognizable_pct", "recognizable (%)", "max"),
    Row("identifiable_pct", "identifiable (%)", "max"),
    Row("battery_used_wh", "battery used (Wh)", "min", "{:.1f}"),
    Row("energy_kj", "energy (kJ)", "min", "{:.1f}"),
    Row("thrust_kns", "thrust impulse (kN·s)", "min", "{:.2f}"),
    Row("max_alt_amsl_m", "max altitude (m AMSL)", None, "{:.1f}"),
    Row("min_clearance_m", "min clearance to trees (m)", None, "{:.2f}"),
    Row("inside_trees_s", "time inside trees (s)", None, "{:.1f}"),
    Row("visibility_rule", "planned to rule", None, "{}"),   # the plan's (docs/visibility.md)
    Row("planned_coverage_pct", "planned coverage (%)", None, "{:.1f}"),   # under that rule, as written
    Row("planned_coverable_pct", "  of coverable (%)", None, "{:.1f}"),
    Row("coverage_as_flown_pct", "coverage as flown (%)", "max", "{:.1f}"),   # logs/flown_coverage.py
)
# Rows read from the plan's visibility record (logs.planned.planned_visibility).
VISIBILITY_KEYS = {"planned_coverage_pct": "percent", "planned_coverable_pct": "coverable_percent"}
CLEARANCE_KEYS = ("min_clearance_m", "inside_trees_s")


@dataclass(frozen=True, eq=False)
class FlightSummary:
    """Metrics and DRI table of one recording, plus what the plots draw."""

    path: Path
    label: str
    algorithm: str
    camera: Camera | None
    metrics: FlightMetrics
    dri: tuple[TargetResult, ...]
    warnings: tuple[str, ...]
    series: FlightSeries
    planned: np.ndarray
    proxy: ProxyMap | None
    outcome: dict
    gaps: tuple[dict, ...] = ()   # the recording's telemetry_gap events (channel, from_s, to_s, length_s, ...)
    dri_source: str = ""          # the poses DRI judged: stills, the video's track or the whole track
    clearance: TrackClearance | None = None   # of the flown track from the map's trees (logs.clearance)
    flight: dict = dataclasses.field(default_factory=dict)   # the recording's `flight` metadata
    # What happened, in time order: (vehicle time, level, text) of the harness's events
    # ("event: detail", level "warn" for failures) and the autopilot's status texts.
    texts: tuple[tuple[float, str, str], ...] = ()
    parameters: dict = dataclasses.field(default_factory=dict)   # the autopilot's, as recorded
    flown: FlownCoverage | None = None   # coverage as flown (logs.flown_coverage), None without a map
    zones: tuple = ()   # the mission's geofence zones with local outlines (logs.planned.planned_zones)
    visibility: dict = dataclasses.field(default_factory=dict)   # the plan's promise (logs.planned.planned_visibility)
    part: str = ""   # "n/k": sortie n of a flight flown in k sorties (its plan's promise is the flight's)

    @property
    def status(self) -> str:
        """The flight's outcome as recorded ("completed", "degraded", "failed", "aborted"),
        or "no outcome" for a recording that ended without one (a killed recorder)."""
        return str(self.outcome.get("status") or "no outcome")

    @property
    def failed(self) -> bool:
        """The flight did not fly its mission to the end: its numbers are of a part of it,
        so it is marked in every table and plot and never ranked best."""
        return self.status not in ("completed", "degraded")

    @property
    def status_text(self) -> str:
        """FAILED / ABORTED / NO OUTCOME with the recorded reason, "" for a flown mission."""
        if not self.failed:
            return ""
        reason = self.outcome.get("reason") or ("the recording ended without an outcome (a killed recorder?)"
                                                if not self.outcome else "")
        return self.status.upper() + (f": {reason}" if reason else "")

    @property
    def degraded(self) -> bool:
        """The recording has holes nobody noticed: its numbers cover less than they seem to."""
        return bool(self.gaps) or self.outcome.get("status") == "degraded"

    def gap_lines(self) -> list[str]:
        """One line per gap (what DEGRADED rests on)."""
        lines = []
        for gap in self.gaps:
            length, channel = gap.get("length_s"), gap.get("channel") or "?"
            lines.append(f"{length:.2f} s without {channel} at t={gap.get('from_s', 0.0):.1f} s"
                         if isinstance(length, float) and math.isfinite(length) else str(gap.get("detail", "")))
        if not lines and self.degraded:
            lines.append(self.outcome.get("reason", ""))
        return lines

    @property
    def fov_key(self) -> str:
        return "none" if self.camera is None else f"{self.camera.fov_deg:g}"

    @property
    def group(self) -> str:
        return "no camera" if self.camera is None else f"{self.camera.fov_deg:g}° FOV ({self.camera.name})"

    @property
    def column_key(self) -> str:
        return f"{self.fov_key}/{self.label}"

    def dri_pct(self, at_least: str) -> float | None:
        """Share (%) of targets whose class is `at_least` or better."""
        if not self.dri:
            return None
        rank = DRI_CLASSES.index(at_least)
        return 100.0 * sum(DRI_CLASSES.index(r.dri_class) >= rank for r in self.dri) / len(self.dri)

    def value(self, key: str) -> float | None:
        if key.endswith("_pct") and key[:-4] in DRI_CLASSES:
            return self.dri_pct(key[:-4])
        if key == "coverage_as_flown_pct":
            return None if self.flown is None else self.flown.percent
        if key == "visibility_rule":
            return rule_label(self.visibility) or None
        if key in VISIBILITY_KEYS:
            value = self.visibility.get(VISIBILITY_KEYS[key])
            return float(value) if isinstance(value, (int, float)) else None
        if key in CLEARANCE_KEYS:
            value = None if self.clearance is None else self.clearance.as_dict()[key]
            return value
        return getattr(self.metrics, key)

    def as_dict(self) -> dict:
        return {"path": str(self.path), "label": self.label, "algorithm": self.algorithm,
                "group": self.group,
                "camera": None if self.camera is None else vars(self.camera),
                "metrics": self.metrics.as_dict(),
                **{f"{c}_pct": self.dri_pct(c) for c in DRI_CLASSES[1:]},
                "targets": [r.as_dict() for r in self.dri], "outcome": self.outcome,
                "status": self.status, "completed": not self.failed,
                "degraded": self.degraded, "telemetry_gaps": list(self.gaps), "dri_source": self.dri_source,
                "clearance": None if self.clearance is None else self.clearance.as_dict(),
                "coverage_as_flown": None if self.flown is None else self.flown.record(),
                "planned_visibility": {k: v for k, v in self.visibility.items() if k not in ("missed", "not_coverable")},
                "warnings": list(self.warnings)}


def summarize(path: str | Path, *, targets: Sequence[Target] | None = None,
              camera: Camera | None = None, proxy: ProxyMap | None = None,
              label: str | None = None, ceiling_amsl_m: float | None = None,
              log: FlightLog | None = None) -> FlightSummary:
    """Metrics and DRI for one file. Targets, camera and map default to the file's own
    (targets.json, flight.camera or the camera mission.plan records, map.json); DRI
    judges the poses the camera recorded (logs.dri.camera_views); what cannot be
    computed is a warning."""
    log = log or read_flight(path)
    warnings = list(log.warnings)
    targets = tuple(log.targets if targets is None else targets)
    camera = camera or log.camera
    proxy = proxy or log.proxy
    metrics = flight_metrics(log, ceiling_amsl_m=ceiling_amsl_m)
    warnings += metrics.warnings
    dri: tuple[TargetResult, ...] = ()
    dri_source = ""
    if camera is None:
        warnings.append("no camera (neither flight.camera metadata nor --camera): DRI skipped")
    elif not targets:
        warnings.append("no targets (neither targets.json attachment nor --targets): DRI skipped")
    else:
        try:
            origin = proxy.origin if proxy is not None else home_origin(log)
            views = camera_views(log, origin) if origin is not None else None
            dri = tuple(dri_table(log, targets, camera, proxy, views=views))
            dri_source = views.source if views is not None else ""
            if log.channel("/vehicle/attitude") is None:
                warnings.append("no attitude recorded: DRI assumed a level vehicle heading north")
        except LogError as exc:
            warnings.append(f"DRI skipped: {exc}")
    frame = proxy.origin if proxy is not None else home_origin(log)
    series = flight_series(log, frame)
    planned, zones = np.zeros((0, 3)), ()
    if frame is not None:
        try:
            planned = planned_path(log, frame)
            zones = planned_zones(log, frame)
        except LogError as exc:
            warnings.append(str(exc))
    algorithm = log.flight.get("algorithm", "")
    gaps = telemetry_gaps(log)
    clearance = track_clearance(log, proxy) if proxy is not None and proxy.polyhedra else None
    flown = _flown(log, proxy, warnings)
    summary = FlightSummary(Path(log.path), label or log.label, algorithm, camera, metrics, dri,
                            tuple(warnings), series, planned, proxy, log.outcome, gaps, dri_source, clearance,
                            dict(log.flight), flight_texts(log), dict(log.parameters), flown, zones,
                            planned_visibility(log))
    if summary.degraded:
        longest = max((g.get("length_s") or 0.0 for g in gaps), default=0.0)
        warnings.append(f"DEGRADED recording: {len(gaps)} telemetry gap(s)"
                        + (f", the longest {longest:.2f} s of vehicle time" if gaps else
                           f" ({log.outcome.get('reason', '')})"))
        summary = dataclasses.replace(summary, warnings=tuple(warnings))
    return summary


def _flown(log: FlightLog, proxy: ProxyMap | None, warnings: list[str]) -> FlownCoverage | None:
    """Coverage as flown (logs.flown_coverage), or None with a warning saying why not."""
    if proxy is None:
        warnings.append("no map (neither map.json attachment nor --map): coverage as flown skipped")
        return None
    try:
        flown = flown_coverage(log, proxy)
    except LogError as exc:
        warnings.append(f"coverage as flown skipped: {exc}")
        return None
    if flown is None:
        warnings.append("no camera FOV (neither the plan's alpha nor a camera): coverage as flown skipped")
    return flown


ALARMING_EVENTS = ("error", "failsafe", "collision", "geofence_breach", "link_lost", "telemetry_gap")
STATUS_LEVELS = {1: "debug", 2: "info", 3: "warn", 4: "error", 5: "critical"}   # foxglove.Log levels


def flight_texts(log: FlightLog) -> tuple[tuple[float, str, str], ...]:
    """The flight's events and status texts as (t, level, text), in time order."""
    rows = []
    events = log.channel("/flight/event")
    if events is not None and "event" in events:
        details = events["detail"] if "detail" in events else [""] * len(events.t)
        for t, name, detail in zip(events.t, events["event"], details):
            level = "warn" if name in ALARMING_EVENTS else "info"
            rows.append((float(t), level, f"{name}: {detail}" if detail else str(name)))
    texts = log.channel("/vehicle/status_text")
    if texts is not None and "message" in texts:
        levels = texts["level"] if "level" in texts else [2] * len(texts.t)
        for t, level, message in zip(texts.t, levels, texts["message"]):
            rows.append((float(t), STATUS_LEVELS.get(int(level) if level is not None else 2, "info"),
                         f"autopilot: {message}"))
    return tuple(sorted(rows, key=lambda r: r[0]))


def telemetry_gaps(log: FlightLog) -> tuple[dict, ...]:
    """The recording's telemetry_gap events as dicts (t, detail, channel, from_s, to_s,
    length_s, threshold_s), in time order."""
    ch = log.channel("/flight/event")
    if ch is None or "event" not in ch:
        return ()
    rows = np.flatnonzero(ch["event"] == "telemetry_gap")
    keys = [k for k in ("detail", "channel", "from_s", "to_s", "length_s", "threshold_s") if k in ch]
    return tuple({"t": float(ch.t[i]), **{k: _plain(ch[k][i]) for k in keys}} for i in rows)


def _plain(value):
    return float(value) if isinstance(value, (np.floating, float, int)) and not isinstance(value, bool) else value


def _columns(summaries: Sequence[FlightSummary]) -> list[FlightSummary]:
    """Flights grouped by FOV (narrow first), in the given order within a group."""
    first: dict[str, int] = {}
    for i, s in enumerate(summaries):
        first.setdefault(s.group, i)
    fov = lambda s: (float("inf") if s.camera is None else s.camera.fov_deg)  # noqa: E731
    return sorted(summaries, key=lambda s: (fov(s), first[s.group]))


def table_rows(summaries: Sequence[FlightSummary], seed_reference: dict | None = None) -> list[dict]:
    """One dict per row: title, and per column the value, its text and whether it is
    best in its FOV group. The first row is each flight's status; a flight that did not
    complete is never best (its numbers are of part of a mission)."""
    cols = _columns(summaries)
    out = [{"key": "status", "title": "status", "cells": [
        {"column": s.column_key, "group": s.group, "label": s.label, "value": s.status,
         "text": s.status.upper() if s.failed else s.status, "best": False, "failed": s.failed,
         "seed": None, "seed_text": None} for s in cols]}]
    for row in ROWS:
        values = [s.value(row.key) for s in cols]
        best = set()
        if row.best:
            for group in {s.group for s in cols}:
                idx = [i for i, s in enumerate(cols)
                       if s.group == group and values[i] is not None and not s.failed and not s.part]
                # A row where the whole group ties has no best.
                if len(idx) > 1 and not np.allclose([values[i] for i in idx], values[idx[0]]):
                    pick = min if row.best == "min" else max
                    target = pick(values[i] for i in idx)
                    best |= {i for i in idx if np.isclose(values[i], target)}
        cells = []
        for i, s in enumerate(cols):
            seed = (seed_reference or {}).get(s.column_key, {}).get(row.key)
            cells.append({"column": s.column_key, "group": s.group, "label": s.label,
                          "value": values[i], "text": row.show(values[i]), "best": i in best, "failed": s.failed,
                          "seed": seed, "seed_text": None if seed is None else row.show(seed)})
        out.append({"key": row.key, "title": row.title, "cells": cells})
    return out


def format_table(summaries: Sequence[FlightSummary], seed_reference: dict | None = None) -> str:
    """The Table 5.3-shaped text table."""
    cols = _columns(summaries)
    rows = table_rows(summaries, seed_reference)
    texts = [[c["text"] + ("*" if c["best"] else "") + (f" ({c['seed_text']})" if c["seed_text"] else "")
              for c in r["cells"]] for r in rows]
    width = max([len(s.label) for s in cols] + [len(t) for r in texts for t in r] + [6]) + 2
    first = max(len(r["title"]) for r in rows) + 2
    # Every column of a group is wide enough for the group's title to fit above them.
    size = {g: sum(s.group == g for s in cols) for g in {s.group for s in cols}}
    widths = [max(width, -(-(len(s.group) + 3) // size[s.group])) for s in cols]
    header, seen = "".ljust(first), set()
    for s in cols:
        if s.group not in seen:
            seen.add(s.group)
            header += s.group.ljust(sum(w for w, c in zip(widths, cols) if c.group == s.group))
    lines = [header, "".ljust(first) + "".join(s.label.ljust(w) for s, w in zip(cols, widths))]
    lines += [r["title"].ljust(first) + "".join(t.ljust(w) for t, w in zip(row_texts, widths))
              for r, row_texts in zip(rows, texts)]
    note = "* best in its FOV group (of the flights that completed)"
    if seed_reference:
        note += "; (n) the seed's Table 5.3 value"
    if any(c["value"] is not None for r in rows if r["key"] == "thrust_kns" for c in r["cells"]):
        note += ("\nthrust impulse = Σ thrust·dt (simulator truth); Table 4.1's \"thrust (kN)\" "
                 "is the same sum over its time steps without the dt")
    if any(c["value"] is not None for r in rows if r["key"] == "visibility_rule" for c in r["cells"]):
        note += ("\nplanned coverage: Eq. 4.1 of the mission as written, under the rule it was planned to "
                 "(seed: Eq. 4.1 at the exact viewpoints; robust: from every point of each viewpoint's "
                 "tolerance volume, faces from the front, docs/visibility.md); of coverable: of the elements "
                 "the altitude band can see under that rule")
    if any(s.part for s in cols):
        note += ("\nn/k: sortie n of a flight flown in k sorties, each on a charged battery, never ranked; its planned "
                 "coverage is the whole flight's, and the flight's totals are in the run's verdicts")
    return ("\n".join(line.rstrip() for line in lines) + "\n" + note + "\n" + format_failed(cols)
            + format_degraded(cols) + format_collisions(cols))


def format_failed(summaries: Sequence[FlightSummary]) -> str:
    """The FAILED flag of every flight that did not fly its mission to the end ("" if none)."""
    lines = [f"{s.status.upper()} {s.label} ({s.path.name}): {s.status_text.partition(': ')[2] or 'no reason recorded'}"
             " — its numbers are of the part it flew; not ranked" for s in summaries if s.failed]
    return "\n".join(lines) + "\n" if lines else ""


def format_collisions(summaries: Sequence[FlightSummary]) -> str:
    """The COLLISION flag of every flight whose track went inside a tree ("" if none)."""
    lines = [f"COLLISION {s.label} ({s.path.name}): {s.clearance.describe()}"
             for s in summaries if s.clearance is not None and s.clearance.penetrated]
    return "\n".join(lines) + "\n" if lines else ""


def format_degraded(summaries: Sequence[FlightSummary]) -> str:
    """The DEGRADED flag of every flight whose recording has telemetry gaps ("" if none)."""
    lines = []
    for s in summaries:
        if s.degraded:
            lines.append(f"DEGRADED {s.label} ({s.path.name}): telemetry gaps — metrics interpolate "
                         "across vehicle time nobody recorded")
            lines += [f"  {line}" for line in s.gap_lines()]
    return "\n".join(lines) + "\n" if lines else ""


def no_dri_reason(summaries: Sequence[FlightSummary]) -> str:
    """Why there are no DRI results, naming the flights: no camera recorded, or no
    ground targets (neither attached nor given)."""
    no_camera = [s.label for s in summaries if s.camera is None]
    no_targets = [s.label for s in summaries if s.camera is not None and not s.dri]
    parts = []
    if no_camera:
        parts.append(f"no camera recorded for {', '.join(no_camera)} (fly with a camera, or give --camera)")
    if no_targets:
        parts.append(f"no ground targets for {', '.join(no_targets)} (give --targets targets.json, or fly "
                     "with targets attached)")
    return "no DRI results: " + "; ".join(parts or ["no flights"])


def format_targets(summaries: Sequence[FlightSummary]) -> str:
    """Per-target pixels and DRI class per flight, like Table 5.2."""
    cols = [s for s in _columns(summaries) if s.dri]
    if not cols:
        return no_dri_reason(summaries) + "\n"
    names: list[str] = []
    for s in cols:
        names += [r.target.name for r in s.dri if r.target.name not in names]
    letter = {"undetectable": "-", "detectable": "D", "recognizable": "R", "identifiable": "I"}
    width = max([len(s.column_key) for s in cols] + [10]) + 2
    lines = ["target".ljust(16) + "occlusion".ljust(11) + "".join(s.column_key.ljust(width) for s in cols)]
    for name in names:
        cells, occlusion = [], ""
        for s in cols:
            r = next((r for r in s.dri if r.target.name == name), None)
            occlusion = occlusion or (r.target.occlusion if r else "")
            cells.append("n/a" if r is None else
                         f"{r.box_px[0]:.0f}x{r.box_px[1]:.0f} {letter[r.dri_class]}")
        lines.append(name[:15].ljust(16) + occlusion.ljust(11) + "".join(c.ljust(width) for c in cells))
    lines += [f"{s.column_key}: DRI from {s.dri_source}" for s in cols if s.dri_source]
    return "\n".join(line.rstrip() for line in lines) + (
        "\nimage box width x height (px) at the best sample; - undetectable, D detectable, "
        "R recognizable, I identifiable\n")


def parameter_table(summaries: Sequence[FlightSummary]) -> str:
    """The parameters that differ between the flights (logs.param_diff)."""
    from .param_diff import format_param_differences
    cols = _columns(summaries)
    labels = [s.label for s in cols]
    if len(set(labels)) < len(labels):   # the same mission flown twice: tell them by file
        labels = [s.path.stem for s in cols]
    return format_param_differences(labels, [s.parameters for s in cols])


def write_report(summaries: Sequence[FlightSummary], out_dir: Path, *,
                 seed_reference: dict | None = None, figures=None) -> dict[str, Path]:
    """table.txt / table.csv / table.json, targets.txt / targets.csv, and the plots
    (logs.figure_jobs; drawn by the FigurePool `figures`, else here) in `out_dir`;
    returns name -> path."""
    from .figure_jobs import draw_here, figure_jobs
    if not summaries:
        raise LogError("report: no flights to report")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"table.txt": out_dir / "table.txt", "table.csv": out_dir / "table.csv",
             "table.json": out_dir / "table.json", "targets.txt": out_dir / "targets.txt",
             "targets.csv": out_dir / "targets.csv"}
    rows = table_rows(summaries, seed_reference)
    # Each file through a temporary name (planner.outfile): a reader never finds half of one.
    write_text(paths["table.txt"], format_table(summaries, seed_reference))
    with written(paths["table.csv"], text=True) as f:
        w = csv.writer(f)
        w.writerow(["measure", "group", "flight", "value", "text", "best", "seed", "completed"])
        for r in rows:
            for c in r["cells"]:
                w.writerow([r["key"], c["group"], c["label"], c["value"], c["text"], c["best"], c["seed"],
                            not c["failed"]])
    write_text(paths["table.json"], json.dumps(
        {"rows": rows, "flights": [s.as_dict() for s in _columns(summaries)]}, indent=1, default=str))
    write_text(paths["targets.txt"], format_targets(summaries))
    paths["parameters.txt"] = out_dir / "parameters.txt"
    write_text(paths["parameters.txt"], parameter_table(summaries))
    with written(paths["targets.csv"], text=True) as f:
        w = csv.writer(f)
        w.writerow(["flight", "group", "target", "kind", "occlusion", "pixels", "box_w_px",
                    "box_h_px", "dri_class", "best_t_s", "best_range_m", "visible_fraction", "seen_s"])
        for s in _columns(summaries):
            for r in s.dri:
                w.writerow([s.label, s.group, r.target.name, r.target.kind, r.target.occlusion,
                            f"{r.pixels:.2f}", f"{r.box_px[0]:.2f}", f"{r.box_px[1]:.2f}",
                            r.dri_class, r.best_t_s, r.best_range_m, f"{r.visible_fraction:.3f}",
                            f"{r.seen_s:.2f}"])
    jobs = figure_jobs(_columns(summaries), out_dir)
    paths.update(figures.draw(jobs) if figures is not None else draw_here(jobs))
    return paths
