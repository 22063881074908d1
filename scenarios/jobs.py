"""One flight of a scenario as a self-contained job: plan it, fly it on its own SITL
instance, record it to MCAP and summarise it with logs.

A `FlightJob` carries everything it needs (no live objects), so an executor can run
it in this event loop, in another process, or on another machine (`run_job_blocking`
is the plain function a process pool or a Dask/Ray worker calls).
"""
from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from flighttest.backends import backend_name, simulator_log, sitl
from flighttest.flight import fly_mission
from flighttest.obstacles import body_radius_m
from flighttest.param_sync import ParamRequest
from flighttest import interrupts
from flighttest.interrupts import stop_signal_of
from logs.flightlog import read_flight
from logs.report import summarize
from logs.targets import target_from_dict
from logs.track import flight_window, home_origin, positions_enu
from planner.coverage.visibility import rule_named
from planner.maps.mapfile import dumps_map
from planner.mission.mission import with_capture
from planner.mission.missionfile import FIRMWARE_ARDUPILOT, FIRMWARE_PX4, write_plan, write_wpl
from planner.operations.budget import predicted_flight
from planner.operations.sorties import DEFAULT_RESERVE, plan_sorties
from planner.outfile import write_bytes
from planner.pipeline import plan_mission
from planner.vehicle.camera import Capture
from planner.vehicle.vehicle import VEHICLES

from .definition import FlightSpec, GroundTarget, MapSource, SitlSpec
from .mapsource import resolve_map

# Stages a job reports through its progress callback.
PLANNING, FLYING, SUMMARISING = "planning", "flying", "summarising"


@dataclass(frozen=True)
class FlightJob:
    """Flight `spec` of trial `trial` of scenario `scenario`; the MCAP goes to
    `run_dir`/`file_stem`.mcap."""

    scenario: str
    trial: int
    spec: FlightSpec
    map: MapSource
    sitl: SitlSpec
    targets: tuple[GroundTarget, ...]
    launch_xy: tuple[float, float]
    run_dir: Path
    scenario_json: str
    sortie: int = 0   # the sortie (1, 2, ...) of a flight flown in sorties (FlightSpec.sorties); 0: the flight

    @property
    def key(self) -> str:
        return f"{self.spec.label}#{self.trial}"

    @property
    def file_stem(self) -> str:
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in self.spec.label.replace("+", "plus"))
        return f"t{self.trial:03d}-{safe}" + (f"-s{self.sortie}" if self.sortie else "")

    @property
    def mcap_path(self) -> Path:
        return Path(self.run_dir) / f"{self.file_stem}.mcap"


@dataclass(frozen=True)
class FlightOutcome:
    """What became of one job. `status` is the flight's ("completed", "degraded" —
    flown, but its recording has telemetry gaps —, "failed", "aborted") or "error" when it never flew (planning or SITL start failed, `stage`
    says which); `facts` are the measured values criteria judge (see `facts_of`);
    `summary` is logs' FlightSummary when the MCAP could be read."""

    label: str
    trial: int
    algorithm: str
    status: str
    reason: str
    stage: str
    mcap_path: Path | None = None
    facts: dict = field(default_factory=dict)
    summary: Any = None
    plan: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    # A flight flown in sorties: each sortie's outcome (its recording, summary and facts);
    # this outcome's facts are then the flight's as a whole (sortie_facts).
    sorties: tuple = ()

    @property
    def flew(self) -> bool:
        return self.mcap_path is not None and self.status != "error"

    @property
    def summaries(self) -> tuple:
        """logs' FlightSummary of each recording of this flight: its own, or its sorties'."""
        if self.sorties:
            return tuple(part.summary for part in self.sorties if part.summary is not None)
        return () if self.summary is None else (self.summary,)


ProgressFn = Callable[[str, str, Any], None]  # (job key, stage, detail)


async def run_job(job: FlightJob, *, instance: int = 0, progress: ProgressFn | None = None,
                  stream_share: float = 1.0, live=None) -> FlightOutcome:
    """Plan, fly and summarise one flight; never raises for a failure of the flight
    or its planning (the outcome says what happened) so that other flights go on.
    `stream_share`: this flight's part of the process's telemetry intake (1/K for K
    flights flown at once in one event loop; `flighttest.backends.sitl`); `live` a
    flighttest.live tap the recording is also streamed to."""
    started = time.monotonic()
    say = progress or (lambda key, stage, detail: None)
    stage, result = PLANNING, None
    spec = job.spec
    try:
        say(job.key, PLANNING, None)
        proxy, planned = await asyncio.to_thread(plan_job, job)
        sorties = await asyncio.to_thread(split_job, job, proxy, planned)
        if len(sorties) > 1:
            return await fly_sorties(job, proxy, planned, sorties, instance=instance, say=say,
                                     stream_share=stream_share, live=live, started=started)
        if sorties:   # one sortie: the plan re-routed to land with the reserve
            planned = dataclasses.replace(planned, mission=sorties[0])
        stage = FLYING
        say(job.key, FLYING, None)
        result = await fly_job(job, proxy, planned.mission, instance=instance, stream_share=stream_share,
                               live=live, progress=lambda ev: say(job.key, FLYING, ev))
        stage = SUMMARISING
        say(job.key, SUMMARISING, None)
        summary, facts = await asyncio.to_thread(summarise_job, job, proxy, result.mcap_path)
        facts.update(_coverage_facts(planned))
        facts.update(_predicted_facts(job, planned.mission))
        return FlightOutcome(spec.label, job.trial, spec.algorithm, result.status, result.reason, stage,
                             Path(result.mcap_path), facts, summary, _plan_facts(planned),
                             time.monotonic() - started)
    except Exception as exc:  # one flight's failure is reported, the others go on
        why = f"{type(exc).__name__}: {exc}"
        if result is not None:  # flown and recorded, but the recording could not be summarised
            return FlightOutcome(spec.label, job.trial, spec.algorithm, result.status,
                                 f"{stage}: {why}", stage, Path(result.mcap_path),
                                 wall_time_s=time.monotonic() - started)
        return FlightOutcome(spec.label, job.trial, spec.algorithm, "error", why, stage,
                             wall_time_s=time.monotonic() - started)


def interrupted_reason(cancelled: BaseException) -> str:
    """"interrupted by SIGTERM" for a stop signal's cancellation (flighttest.interrupts)."""
    name = stop_signal_of(cancelled)
    return f"interrupted by {name}" if name else "cancelled"


def interrupted_outcome(job: FlightJob, cancelled: BaseException) -> FlightOutcome:
    """A job stopped part way: aborted, with its recording if it had begun to fly (the
    flight closed it with outcome aborted after commanding the vehicle home)."""
    flown = [job.mcap_path] if job.mcap_path.exists() else sorted(
        Path(job.run_dir).glob(f"{job.file_stem}-s*.mcap"))   # a flight in sorties: the first one's
    return FlightOutcome(job.spec.label, job.trial, job.spec.algorithm, "aborted", interrupted_reason(cancelled),
                         FLYING if flown else PLANNING, flown[0] if flown else None)


def unstarted_outcome(job: FlightJob, why: str) -> FlightOutcome:
    """A job the run never got to (it was interrupted first)."""
    return FlightOutcome(job.spec.label, job.trial, job.spec.algorithm, "aborted", f"not flown: the run was {why}",
                         "queued")


def run_job_blocking(job: FlightJob, instance: int = 0) -> FlightOutcome:
    """`run_job` in a fresh event loop: what a worker process or a remote worker
    (Dask, Ray) runs. A stop signal to the worker (SIGTERM from the runner's pool when
    the run is stopped) brings its vehicle home and closes its recording, as in the runner."""
    return interrupts.run(run_job(job, instance=instance))


def plan_job(job: FlightJob):
    """(proxy, PlanResult) of a job's flight (Constraints above ground, Sec. 3.1.2)."""
    proxy = resolve_map(job.map, job.trial)
    spec = job.spec
    planned = plan_mission(proxy, spec.constraints(proxy), spec.planned_algorithm, solver=spec.solver,
                           launch_xy=job.launch_xy, transect_angle_deg=spec.transect_angle_deg,
                           cruise_speed_ms=spec.cruise_speed_ms, name=f"{job.scenario}-{job.file_stem}",
                           options=dict(spec.options), rule=rule_named(spec.rule))
    if spec.camera_model is not None:
        # The gimbal down and video over the whole survey, as `flighttest plan` writes a
        # viewpoint mission: DRI then judges the track while the camera recorded.
        planned = dataclasses.replace(planned, mission=with_capture(planned.mission, spec.camera_model,
                                                                    Capture("video")))
    return proxy, planned


def _coverage_facts(planned) -> dict:
    """The plan's coverage: Eq. 4.1 as the seed counts it (Table 4.1's figure), and under
    the rule it was planned to, over all elements and over the coverable ones."""
    visibility = planned.stats.get("visibility") or {}
    rule = (visibility.get("rule") or {}).get("name", "seed")
    return {"coverage_pct": float(planned.coverage.percent), "coverage_rule": rule,
            "coverage_rule_pct": float(visibility.get("percent", planned.coverage.percent)),
            "coverage_coverable_pct": float(visibility.get("coverable_percent", planned.coverage.percent))}


def _predicted_facts(job: FlightJob, mission) -> dict:
    """The mission's flight as the SITL vehicle profile's energy model predicts it (what
    `plan` prints and `fly` warns of): criteria.PredictedReserve judges it."""
    f = predicted_flight(mission, VEHICLES[job.sitl.vehicle])
    if "unavailable" in f:
        return {"predicted_unavailable": f["unavailable"]}
    return {"predicted_battery_at_landing": float(f["battery_at_landing"]), "predicted_time_s": float(f["time_s"])}


def _plan_facts(planned) -> dict:
    mission = planned.mission
    alts = [w.alt_amsl_m for w in mission.waypoints]
    return {"waypoints": mission.n, "route_length_m": float(planned.route_length_m),
            "coverage_pct": float(planned.coverage.percent),
            "max_alt_amsl_m": max(alts) if alts else None, "min_alt_amsl_m": min(alts) if alts else None}


def split_job(job: FlightJob, proxy, planned) -> tuple:
    """The missions of the sorties (planner/operations/sorties.py) a flight with
    `sorties` set is flown as: () when it is flown as planned (not asked, or "auto" and
    the plan lands with the reserve on one battery, by the same energy model); one
    mission when the plan re-routed as one sortie lands with the reserve. Each carries
    the whole plan's coverage record (meta "visibility"), which the report shows."""
    spec = job.spec
    if spec.sorties is None:
        return ()
    if spec.sorties == "auto":
        one = predicted_flight(planned.mission, VEHICLES[job.sitl.vehicle])
        if "unavailable" not in one and one["battery_at_landing"] >= DEFAULT_RESERVE:
            return ()
    operation = plan_sorties(planned, proxy, spec.constraints(proxy), [job.launch_xy], vehicle=job.sitl.vehicle,
                             k=spec.sorties, name=f"{job.scenario}-{job.file_stem}")
    promise = {k: v for k, v in planned.mission.meta.items() if k in ("visibility", "coverage_percent")}
    return tuple(dataclasses.replace(s.mission, meta={**s.mission.meta, **promise}) for s in operation.sorties)


async def fly_sorties(job: FlightJob, proxy, planned, sorties, *, instance: int, say: ProgressFn,
                      stream_share: float, live, started: float) -> FlightOutcome:
    """Fly a flight's sorties one after another, each on a SITL of its own (a charged
    battery: the swap between sorties), each recorded and summarised as a flight; a
    sortie that does not complete ends the flight (the rest are not flown). The flight's
    outcome is the sorties' together (sortie_facts)."""
    spec, parts = job.spec, []
    for n, mission in enumerate(sorties, 1):
        part = dataclasses.replace(job, sortie=n)
        label = f"{spec.report_label} {n}/{len(sorties)}"
        say(job.key, FLYING, None)
        result = await fly_job(part, proxy, mission, instance=instance, stream_share=stream_share,
                               live=live, progress=lambda ev: say(job.key, FLYING, ev))
        say(job.key, SUMMARISING, None)
        summary, facts = await asyncio.to_thread(summarise_job, part, proxy, result.mcap_path, label)
        summary = dataclasses.replace(summary, part=f"{n}/{len(sorties)}")
        facts.update(_predicted_facts(job, mission))
        parts.append(FlightOutcome(label, job.trial, spec.algorithm, result.status, result.reason, SUMMARISING,
                                   Path(result.mcap_path), facts, summary, wall_time_s=time.monotonic() - started))
        if result.status not in ("completed", "degraded"):
            break
    status = next((p.status for p in parts if p.status not in ("completed", "degraded")),
                  "degraded" if any(p.status == "degraded" for p in parts) else "completed")
    reason = "; ".join(f"sortie {p.label.rsplit(' ', 1)[-1]}: {p.reason}" for p in parts if p.reason)
    if len(parts) < len(sorties):
        reason += f"; sorties {len(parts) + 1}-{len(sorties)} not flown"
    facts = {**sortie_facts(parts, proxy), **_coverage_facts(planned), "sorties": len(sorties)}
    return FlightOutcome(spec.label, job.trial, spec.algorithm, status, reason, SUMMARISING, parts[0].mcap_path,
                         facts, None, {**_plan_facts(planned), "sorties": len(sorties)},
                         time.monotonic() - started, tuple(parts))


# Facts of a flight flown in sorties: sums, the worst sortie, or the last one's.
_SUMMED = ("time_s", "distance_m", "battery_used_pct", "energy_kj", "thrust_kns")


def sortie_facts(parts: list[FlightOutcome], proxy) -> dict:
    """The flight as a whole from its sorties' facts: time, distance, energy and battery
    summed (battery used in packs' worth: 140 % is 1.4 batteries; each pack's draw in
    battery_used_per_sortie_pct), each target at its best DRI class over the sorties,
    coverage as flown of all their camera positions together, the lowest predicted
    landing, and the last sortie's landing and home distance."""
    from logs.dri import DRI_CLASSES
    from logs.errors import LogError
    from logs.flown_coverage import flown_coverage_of

    facts: dict[str, Any] = {}
    for key in _SUMMED:
        values = [p.facts.get(key) for p in parts]
        facts[key] = None if any(v is None for v in values) else float(sum(values))
    facts["battery_used_per_sortie_pct"] = [p.facts.get("battery_used_pct") for p in parts]
    facts["avg_speed_ms"] = (facts["distance_m"] / facts["time_s"]
                             if facts["distance_m"] is not None and facts["time_s"] else None)
    alts = [p.facts["max_alt_amsl_m"] for p in parts if p.facts.get("max_alt_amsl_m") is not None]
    facts["max_alt_amsl_m"] = max(alts) if alts else None
    classes: dict[str, str] = {}
    pixels: dict[str, float] = {}
    for p in parts:
        for name, cls in p.facts.get("target_classes", {}).items():
            if name not in classes or DRI_CLASSES.index(cls) > DRI_CLASSES.index(classes[name]):
                classes[name] = cls
        for name, px in p.facts.get("target_pixels", {}).items():
            pixels[name] = max(px, pixels.get(name, 0.0))
    facts["target_classes"], facts["target_pixels"] = classes, pixels
    facts["events"] = sorted({e for p in parts for e in p.facts.get("events", ())})
    facts["status_texts"] = [t for p in parts for t in p.facts.get("status_texts", ())]
    facts["failsafe_modes"] = sorted({m for p in parts for m in p.facts.get("failsafe_modes", ())})
    for key in ("recorded_after_s", "home_distance_m"):
        facts[key] = parts[-1].facts.get(key)
    facts["landed"] = all(p.facts.get("landed") for p in parts)
    try:
        flown = flown_coverage_of([read_flight(p.mcap_path) for p in parts], proxy)
        facts["coverage_as_flown_pct"] = None if flown is None else float(flown.percent)
    except LogError:   # a sortie without camera positions: the flight has no coverage as flown
        facts["coverage_as_flown_pct"] = None
    predicted = [p.facts for p in parts if p.facts.get("predicted_battery_at_landing") is not None]
    if predicted:
        worst = min(predicted, key=lambda f: f["predicted_battery_at_landing"])
        facts["predicted_battery_at_landing"] = worst["predicted_battery_at_landing"]
        facts["predicted_time_s"] = worst["predicted_time_s"]
    return facts


async def fly_job(job: FlightJob, proxy, mission, *, instance: int, progress=None, stream_share: float = 1.0,
                  live=None):
    """Fly `mission` (the job's plan, or one sortie of it) on the job's SITL and record
    it (flighttest)."""
    spec, s = job.spec, job.sitl
    wind = s.wind if spec.wind is None else spec.wind
    faults = s.faults if spec.faults is None else spec.faults
    camera = spec.camera_model
    targets = [t.record(proxy.origin) for t in job.targets]
    attachments = {"map.json": dumps_map(proxy).encode(), "scenario.json": job.scenario_json.encode()}
    if targets:
        attachments["targets.json"] = json.dumps(targets, indent=1).encode()
    metadata = {"scenario": job.scenario, "flight_label": spec.label, "trial": str(job.trial),
                "backend": backend_name(s.backend), "vehicle_profile": s.vehicle if s.backend == "embedded" else ""}
    if camera is not None:
        metadata["camera"] = json.dumps({"name": camera.name, "fov_deg": camera.fov_deg,
                                         "width_px": camera.width_px, "height_px": camera.height_px})
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    out = job.mcap_path
    # Beside the recording: the map (the embedded simulator makes its trees solid) and
    # the mission as QGroundControl and MAVProxy open it, ready to fly for real.
    map_path = out.with_name(out.stem + ".map.json")
    map_path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(map_path, attachments["map.json"])
    write_plan(mission, out.with_name(out.stem + ".plan"),
               firmware_type=FIRMWARE_ARDUPILOT if s.autopilot == "ardupilot" else FIRMWARE_PX4)
    write_wpl(mission, out.with_name(out.stem + ".waypoints"))
    async with sitl(s.backend, home=home, speedup=s.speedup, instance=instance, vehicle=s.vehicle,
                    wind=wind, faults=faults, autopilot=s.autopilot, params=s.params,
                    log_path=simulator_log(out), map_path=map_path, stream_share=stream_share, gcs=s.gcs) as url:
        return await fly_mission(mission, url=url, out=out, attachments=attachments, metadata=metadata,
                                 speedup=s.speedup, progress=progress, process_exit=url.process_exit,
                                 trees=proxy, body_radius_m=body_radius_m(s.backend, s.vehicle),
                                 params=ParamRequest.from_file(Path(spec.params_file)) if spec.params_file else None,
                                 live=live)


def summarise_job(job: FlightJob, proxy, mcap_path, label: str | None = None) -> tuple[Any, dict]:
    """logs' FlightSummary of the recording (its report column `label`, default the
    flight's) and the facts criteria judge."""
    log = read_flight(mcap_path)
    targets = [target_from_dict(t.record(proxy.origin)) for t in job.targets] or None
    summary = summarize(mcap_path, targets=targets, camera=job.spec.camera_model, proxy=proxy,
                        label=label or job.spec.report_label, log=log)
    return summary, facts_of(log, summary)


def facts_of(log, summary) -> dict:
    """Plain numbers and names from one recording, for the criteria: Table 5.3
    measures, each target's DRI class, the flight modes after the mission started
    when it never finished (failsafes; a finished mission's own final return does
    not count), the events and status texts recorded, whether and how far from
    home it landed, and for how long positions kept coming after each event."""
    m = summary.metrics
    facts: dict[str, Any] = {
        "time_s": _num(m.mission_time_s), "distance_m": _num(m.distance_m),
        "battery_used_pct": _num(m.battery_used_pct), "energy_kj": _num(m.energy_kj),
        "avg_speed_ms": _num(m.avg_speed_ms), "thrust_kns": _num(m.thrust_kns),
        "max_alt_amsl_m": _num(m.max_alt_amsl_m),
        "coverage_as_flown_pct": None if getattr(summary, "flown", None) is None else _num(summary.flown.percent),
        "target_classes": {r.target.name: r.dri_class for r in summary.dri},
        "target_pixels": {r.target.name: round(float(r.pixels), 1) for r in summary.dri},
    }
    ev = log.channel("/flight/event")
    events = [] if ev is None else [(float(t), str(e)) for t, e in zip(ev.t, ev["event"])]
    facts["events"] = sorted({e for _, e in events})
    st = log.channel("/vehicle/status_text")
    facts["status_texts"] = [] if st is None else [str(m) for m in st["message"]]
    started = log.events("mission_started")
    fm = log.channel("/vehicle/flight_mode")
    interrupted = len(started) and not len(log.events("mission_finished"))
    modes = [str(x) for t, x in zip(fm.t, fm["mode"]) if t > started[0]] if fm is not None and interrupted else []
    facts["failsafe_modes"] = sorted(set(modes) - {"MISSION"})
    t_pos, xyz = positions_enu(log, home_origin(log))
    last_t = float(t_pos[-1]) if len(t_pos) else None
    facts["recorded_after_s"] = {e: last_t - t for t, e in reversed(events)} if last_t is not None else {}
    window = flight_window(log)
    facts["landed"] = bool(window and window.landed)
    facts["home_distance_m"] = float(np.hypot(*xyz[-1, :2])) if len(xyz) else None
    return facts


def _num(value) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else float(value)
