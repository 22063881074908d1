"""Rehearsal fidelity: how closely one flight of a mission (the candidate, e.g. the
embedded simulator) matches another flight of the same mission (the reference, e.g. a
PX4 SIH or ArduCopter SITL), phase by phase. Pure: it reads two recordings, it flies
nothing.

Each recording is cut where its vehicle reached a mission item: takeoff (leaving the
ground -> the takeoff item reached), leg k (waypoint k-1 reached -> waypoint k reached;
leg 1 starts where the takeoff ended), RTL (last waypoint reached -> the final descent
at home begins), landing (that descent -> landed). These tile the whole mission, which
is the window logs.metrics measures mission time over (takeoff -> landing); "waypoint
legs" is the span of all the legs together.

When was an item reached? /mission/progress says when the autopilot moved past it, but
MISSION_CURRENT arrives at the autopilot's pace (the embedded simulator's up to ~1 s
after the vehicle got there), so the moment is pinned on the track: the first sample
within the item's acceptance radius between the previous item's moment and that
progress step. Where the track never comes that close, the progress step itself is used.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from planner.mission.missionfile import NAV_LAND, NAV_RTL, NAV_TAKEOFF, NAV_WAYPOINT

from .flightlog import FlightLog
from .metrics import flight_metrics
from .planned import PlannedItem, planned_items
from .track import FlightWindow, flight_window, home_origin, integrate, local_track, positions_enu

# Where an item sets no acceptance radius (the takeoff; waypoints with param2 0) both
# flights are timed on a 2 m sphere around it: tighter than an autopilot's own default
# (PX4's NAV_ACC_RAD is 10 m), so the moment is where the vehicle got there, not where
# the autopilot gave up on it.
DEFAULT_ACCEPTANCE_M = 2.0
# The final descent starts at the last moment the vehicle was this close below the
# highest point of its return.
DESCENT_MARGIN_M = 1.0
# The leg fit needs the shortest and longest leg this far apart (share of the longest).
LEG_FIT_MIN_SPREAD = 0.2
WHOLE, TAKEOFF, LEGS, RTL, LANDING = "whole mission", "takeoff", "waypoint legs", "rtl", "landing"
# The parts of RTL (climb: to the return's height; return: along it to over home) and of
# the landing (descent: down to DESCEND_ALT_M above the landing point, RTL_DESCEND_ALT /
# LAND_ALT_LOW_M where recorded; touchdown: the slow rest), and the time spent within
# DEFAULT_ACCEPTANCE_M of the waypoints (braking, holds, acceptance): shown, not judged.
RTL_CLIMB, RTL_RETURN, RTL_DESCENT, TOUCHDOWN, ACCEPTANCE = (
    "rtl climb", "rtl return", "rtl descent", "touchdown", "waypoint acceptance")
DESCEND_ALT_M = 10.0
# What each phase depends on, in each autopilot's parameters (the embedded model reads
# these; flighttest.sim.autopilot and .arducopter).
PHASE_PARAMETERS = {
    TAKEOFF: {"px4": ("MIS_TAKEOFF_ALT", "MPC_TKO_SPEED", "MPC_TKO_RAMP_T", "COM_SPOOLUP_TIME", "NAV_MC_ALT_RAD"),
              "ardupilot": ("PILOT_TKOFF_ALT", "WPNAV_SPEED_UP", "WPNAV_ACCEL_Z", "MOT_SPOOL_TIME",
                            "TKOFF_SLEW_TIME", "PSC_JERK_D")},
    LEGS: {"px4": ("MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_TRAJ_P", "MPC_Z_V_AUTO_UP",
                   "MPC_Z_V_AUTO_DN", "MPC_YAWRAUTO_MAX"),
           "ardupilot": ("WPNAV_SPEED", "WPNAV_ACCEL", "WPNAV_JERK", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN",
                         "WPNAV_ACCEL_Z")},
    ACCEPTANCE: {"px4": ("NAV_ACC_RAD", "NAV_MC_ALT_RAD", "MIS_YAW_ERR"),
                 "ardupilot": ("WPNAV_RADIUS", "WP_RADIUS_M")},
    RTL_CLIMB: {"px4": ("RTL_RETURN_ALT", "RTL_CONE_ANG", "RTL_MIN_DIST", "MPC_Z_V_AUTO_UP"),
                "ardupilot": ("RTL_ALT_M", "RTL_CLIMB_MIN_M", "RTL_CONE_SLOPE", "WPNAV_SPEED_UP")},
    RTL_RETURN: {"px4": ("MPC_XY_CRUISE", "MPC_ACC_HOR", "NAV_ACC_RAD"),
                 "ardupilot": ("RTL_SPEED_MS", "WPNAV_SPEED", "WPNAV_ACCEL")},
    RTL_DESCENT: {"px4": ("RTL_DESCEND_ALT", "MPC_Z_V_AUTO_DN", "RTL_LAND_DELAY"),
                  "ardupilot": ("RTL_LOIT_TIME", "WPNAV_SPEED_DN", "LAND_SPD_HIGH_MS", "LAND_ALT_LOW_M")},
    TOUCHDOWN: {"px4": ("MPC_LAND_SPEED", "MPC_LAND_ALT1", "MPC_LAND_ALT2", "MPC_LAND_ALT3", "MPC_LAND_CRWL",
                        "COM_DISARM_LAND"),
                "ardupilot": ("LAND_SPD_MS", "LAND_ALT_LOW_M", "DISARM_DELAY")},
}
PHASE_PARAMETERS[RTL] = {a: PHASE_PARAMETERS[RTL_CLIMB][a] + PHASE_PARAMETERS[RTL_RETURN][a]
                         for a in ("px4", "ardupilot")}
PHASE_PARAMETERS[LANDING] = {a: PHASE_PARAMETERS[RTL_DESCENT][a] + PHASE_PARAMETERS[TOUCHDOWN][a]
                             for a in ("px4", "ardupilot")}
# ArduCopter 4.6's names (cm, cm/s) of the 4.7 ones above, for a parameter set of 4.6 that
# has no 4.7 name: the report shows what that firmware has (RTL_ALT 1500, not "RTL_ALT_M ?").
FORMER_NAMES = {"ardupilot": {"RTL_ALT_M": "RTL_ALT", "RTL_CLIMB_MIN_M": "RTL_CLIMB_MIN",
                              "RTL_SPEED_MS": "RTL_SPEED", "LAND_SPD_MS": "LAND_SPEED",
                              "LAND_SPD_HIGH_MS": "LAND_SPEED_HIGH", "LAND_ALT_LOW_M": "LAND_ALT_LOW",
                              "PSC_JERK_D": "PSC_JERK_Z"}}
BATTERY_TOL_POINTS = 1.0   # battery left at landing, percentage points
# What within() judges at the phase tolerance; single legs (a few seconds each, timed
# at the telemetry rate) only when asked for with leg_tol.
JUDGED_PHASES = (TAKEOFF, LEGS, RTL, LANDING)


@dataclass(frozen=True)
class Phase:
    """A stretch of one flight, vehicle time (s); `source` says what decided its end."""

    name: str
    start_s: float
    end_s: float
    source: str

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class LegFit:
    """Least squares over the legs: time_s = overhead_s + length_m / speed_ms.
    `speed_ms` is None when time does not grow with length; `rms_s` is the residual."""

    overhead_s: float
    speed_ms: float | None
    rms_s: float
    legs: int


@dataclass(frozen=True)
class FlightFidelity:
    """The fidelity measures of one recording. Per-waypoint tuples run over the
    mission's waypoints in order (None where nothing was recorded)."""

    path: str
    label: str
    phases: tuple[Phase, ...]
    distance_m: float | None
    peak_ground_speed_ms: float | None
    mean_ground_speed_ms: float | None
    leg_lengths_m: tuple[float, ...]
    leg_fit: LegFit | None
    closest_approach_m: tuple[float | None, ...]
    cross_track_rms_m: float | None
    cross_track_max_m: float | None
    warnings: tuple[str, ...] = ()
    battery_landed_pct: float | None = None   # battery left at landing (the last sample by then)

    def phase(self, name: str) -> Phase | None:
        return next((p for p in self.phases if p.name == name), None)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["phases"] = [{**asdict(p), "duration_s": p.duration_s} for p in self.phases]
        return d


@dataclass(frozen=True)
class Comparison:
    """One row: a measure in each flight and their ratio candidate / reference."""

    name: str
    unit: str
    reference: float | None
    candidate: float | None

    @property
    def ratio(self) -> float | None:
        if self.reference is None or self.candidate is None or self.reference == 0:
            return None
        return self.candidate / self.reference

    def as_dict(self) -> dict:
        return {**asdict(self), "ratio": self.ratio}


@dataclass(frozen=True)
class FidelityReport:
    reference: FlightFidelity
    candidate: FlightFidelity
    warnings: tuple[str, ...] = ()
    # The autopilots' parameters (recorded; the reference's may come from beside it).
    reference_params: dict = field(default_factory=dict)
    candidate_params: dict = field(default_factory=dict)
    autopilot: str = "px4"

    def phase_parameters(self) -> list[tuple[str, list[tuple[str, float | None, float | None]]]]:
        """Each phase with the parameters it depends on: (name, reference, candidate)."""
        rows = []
        for row in self.phases:
            names = PHASE_PARAMETERS.get(row.name, {}).get(self.autopilot, ())
            if names:
                rows.append((row.name, [self._parameter(n) for n in dict.fromkeys(names)]))
        return rows

    def _parameter(self, name: str) -> tuple[str, float | None, float | None]:
        """(name, reference value, candidate value); the firmware's former name where
        neither set has `name` but one has that."""
        sets = (self.reference_params, self.candidate_params)
        former = FORMER_NAMES.get(self.autopilot, {}).get(name)
        if former and not any(name in s for s in sets) and any(former in s for s in sets):
            name = former
        return name, self.reference_params.get(name), self.candidate_params.get(name)

    @property
    def phases(self) -> tuple[Comparison, ...]:
        """Phase durations (s), in the reference's order, then any the candidate alone has."""
        names = [p.name for p in self.reference.phases]
        names += [p.name for p in self.candidate.phases if p.name not in names]
        return tuple(Comparison(n, "s", _duration(self.reference, n), _duration(self.candidate, n))
                     for n in names)

    @property
    def measures(self) -> tuple[Comparison, ...]:
        r, c = self.reference, self.candidate
        rows = [Comparison("distance", "m", r.distance_m, c.distance_m),
                Comparison("peak ground speed", "m/s", r.peak_ground_speed_ms, c.peak_ground_speed_ms),
                Comparison("mean ground speed", "m/s", r.mean_ground_speed_ms, c.mean_ground_speed_ms),
                Comparison("leg fit overhead", "s", *(f.overhead_s if f else None for f in (r.leg_fit, c.leg_fit))),
                Comparison("leg fit speed", "m/s", *(f.speed_ms if f else None for f in (r.leg_fit, c.leg_fit))),
                Comparison("battery at landing", "%", r.battery_landed_pct, c.battery_landed_pct),
                Comparison("cross-track RMS", "m", r.cross_track_rms_m, c.cross_track_rms_m),
                Comparison("cross-track max", "m", r.cross_track_max_m, c.cross_track_max_m)]
        n = max(len(r.closest_approach_m), len(c.closest_approach_m))
        rows += [Comparison(f"closest approach wp {k + 1}", "m", _at(r.closest_approach_m, k),
                            _at(c.closest_approach_m, k)) for k in range(n)]
        return tuple(rows)

    def within(self, whole_time_tol: float = 0.05, distance_tol: float = 0.02,
               phase_tol: float = 0.10, leg_tol: float | None = None,
               battery_points: float = BATTERY_TOL_POINTS) -> list[str]:
        """What is off by more than its tolerance (a relative one: 0.05 = ±5 %), one
        line each; empty when the candidate flew the mission like the reference. The
        whole mission, takeoff, waypoint legs (together), RTL and landing are judged;
        each single leg too when `leg_tol` is given; the battery left at landing within
        `battery_points` percentage points."""
        by_name = {row.name: row for row in self.measures}
        tolerances = {WHOLE: whole_time_tol, **{name: phase_tol for name in JUDGED_PHASES}}
        checks = [(row, tolerances.get(row.name, leg_tol)) for row in self.phases]
        checks = [(row, tol) for row, tol in checks if tol is not None]
        checks.append((by_name["distance"], distance_tol))
        failures = [line for row, tol in checks if (line := _failure(row, tol))]
        battery = by_name["battery at landing"]
        if battery.reference is not None and battery.candidate is not None \
                and abs(battery.candidate - battery.reference) > battery_points:
            failures.append(f"battery at landing: candidate {battery.candidate:.1f} % vs reference "
                            f"{battery.reference:.1f} % (tolerance ±{battery_points:g} point)")
        return failures

    def as_dict(self) -> dict:
        return {"reference": self.reference.as_dict(), "candidate": self.candidate.as_dict(),
                "phases": [row.as_dict() for row in self.phases],
                "measures": [row.as_dict() for row in self.measures],
                "failures": self.within(), "warnings": list(self.warnings),
                "phase_parameters": [{"phase": name, "parameters": [
                    {"name": n, "reference": a, "candidate": b} for n, a, b in params]}
                    for name, params in self.phase_parameters()]}

    def table(self) -> str:
        """Side by side: phase | reference s | candidate s | ratio, then the other measures."""
        legs = dict(zip((f"leg {k + 1}" for k in range(len(self.reference.leg_lengths_m))),
                        self.reference.leg_lengths_m))
        lines = [f"reference: {self.reference.label}  ({self.reference.path})",
                 f"candidate: {self.candidate.label}  ({self.candidate.path})", "",
                 _row("phase", "reference s", "candidate s", "ratio")]
        for row in self.phases:
            name = f"{row.name} ({legs[row.name]:.0f} m)" if row.name in legs else row.name
            lines.append(_row(name, _num(row.reference, 1), _num(row.candidate, 1), _num(row.ratio, 3)))
        lines += ["", _row("measure", "reference", "candidate", "ratio")]
        for row in self.measures:
            lines.append(_row(f"{row.name} ({row.unit})", _num(row.reference, 2), _num(row.candidate, 2),
                              _num(row.ratio, 3)))
        by_phase = self.phase_parameters()
        if by_phase:
            lines += ["", "what each phase depends on (reference / candidate parameter values):"]
            for name, params in by_phase:
                cells = [f"{n} {_value(a)}" + ("" if a == b else f"/{_value(b)}") for n, a, b in params]
                lines.append(f"  {name}: " + ", ".join(cells))
        failures = self.within()
        lines += ["", "within default tolerances" if not failures else
                  f"outside default tolerances ({len(failures)}):", *(f"  {f}" for f in failures)]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _value(value: float | None) -> str:
    return "?" if value is None else f"{value:g}"


def _row(name: str, a: str, b: str, c: str) -> str:
    return f"{name:<28} {a:>12} {b:>12} {c:>8}"


def _num(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _at(values: tuple, k: int):
    return values[k] if k < len(values) else None


def _duration(flight: FlightFidelity, name: str) -> float | None:
    phase = flight.phase(name)
    return None if phase is None else phase.duration_s


def _failure(row: Comparison, tol: float) -> str | None:
    if row.reference is None and row.candidate is None:
        return None
    if row.reference is None or row.candidate is None:
        which = "reference" if row.reference is None else "candidate"
        return f"{row.name}: not measured in the {which} flight"
    if row.ratio is None:  # a zero reference
        return None if row.candidate == 0 else f"{row.name}: reference 0 {row.unit}, candidate {row.candidate:.2f}"
    if abs(row.ratio - 1.0) <= tol:
        return None
    return (f"{row.name}: candidate {row.candidate:.1f} {row.unit} vs reference {row.reference:.1f} "
            f"{row.unit} (ratio {row.ratio:.3f}, tolerance ±{100 * tol:g} %)")


# ----------------------------------------------------------------------------- one flight

def describe(log: FlightLog) -> str:
    """Where a flight was flown, for table headers: "embedded generic-quad (px4)"."""
    f = log.flight
    where = " ".join(part for part in (f.get("backend", ""), f.get("vehicle_profile", "")) if part)
    return f"{where or log.path.stem} ({f.get('autopilot') or 'unknown autopilot'})"


def progress_passed(log: FlightLog, seq: int, after_s: float = -math.inf) -> float | None:
    """When /mission/progress first moved past uploaded item `seq` after `after_s` (an
    earlier sample may be a previous mission's: ArduPilot keeps it until the next starts)."""
    progress = log.channel("/mission/progress")
    if progress is None or "current" not in progress:
        return None
    past = np.flatnonzero((progress["current"] > seq) & (progress.t > after_s))
    return float(progress.t[past[0]]) if len(past) else None


def home_item_offset(log: FlightLog, n_items: int) -> int:
    """Uploaded seq minus .plan index: 1 where the autopilot keeps home as item 0
    (ArduPilot: progress counts one item more than the plan has), else 0."""
    progress = log.channel("/mission/progress")
    if progress is None or not progress.has_values("total"):
        return 0
    extra = int(np.nanmax(progress["total"])) - n_items
    return extra if extra in (0, 1) else 0


def first_within(t: np.ndarray, xyz: np.ndarray, target, radius_m: float, after_s: float,
                 until_s: float) -> float | None:
    """The first time in (after_s, until_s] the track is within `radius_m` of `target`."""
    window = (t > after_s) & (t <= until_s)
    close = np.flatnonzero(window & (np.linalg.norm(xyz - np.asarray(target), axis=1) <= radius_m))
    return float(t[close[0]]) if len(close) else None


def _reached(log: FlightLog, t, xyz, item: PlannedItem, seq: int, after_s: float) -> tuple[float, str] | None:
    """When `item` (uploaded as `seq`) was reached: see the module docstring."""
    passed = progress_passed(log, seq, after_s)
    if passed is None:
        return None
    radius = item.acceptance_m if item.acceptance_m else DEFAULT_ACCEPTANCE_M
    if item.xyz is not None:
        entered = first_within(t, xyz, item.xyz, radius, after_s, passed)
        if entered is not None:
            return entered, f"within {radius:g} m of item {item.index}"
    return max(passed, after_s), f"mission progress past item {item.index}"


def _descent_start(log: FlightLog, after_s: float, landing_s: float) -> tuple[float, str]:
    """Where the final descent at home begins: the last moment near the highest point
    of the return. Geometry, not the autopilot's LANDING state: PX4 reports that only
    below RTL_DESCEND_ALT, ArduCopter at its own stage, so the phases would differ by
    definition between autopilots."""
    t, xyz = local_track(log)
    inside = np.flatnonzero((t > after_s) & (t < landing_s))
    if not len(inside):
        return landing_s, "no track during the return"
    z = xyz[inside, 2]
    top = inside[np.flatnonzero(z >= z.max() - DESCENT_MARGIN_M)[-1]]
    return float(t[top]), f"last moment within {DESCENT_MARGIN_M:g} m of the return's highest point"


def _phases(log: FlightLog, window: FlightWindow, items: tuple[PlannedItem, ...],
            warnings: list[str]) -> tuple[list[Phase], list[tuple[float, float]]]:
    """The phases, and the (start, end) of each leg flown."""
    whole = Phase(WHOLE, window.takeoff_s, window.landing_s, window.source)
    offset = home_item_offset(log, len(items))
    t, xyz = positions_enu(log, home_origin(log))
    waypoints = [i for i in items if i.command == NAV_WAYPOINT]
    takeoff = next((i for i in items if i.command == NAV_TAKEOFF), None)
    if not waypoints or takeoff is None:
        warnings.append("the mission has no takeoff or no waypoint: only the whole mission is timed")
        return [whole], []
    # The takeoff ends where leg 1 starts: the vehicle at the takeoff item, progress
    # past every item before the first waypoint (takeoff, speed change).
    reached = _reached(log, t, xyz, takeoff, waypoints[0].index + offset - 1, window.takeoff_s)
    if reached is None:
        warnings.append("mission progress never reached the first waypoint: no takeoff or legs")
        return [whole], []
    phases = [Phase(TAKEOFF, window.takeoff_s, *reached)]
    legs = []
    for k, wp in enumerate(waypoints):
        start = phases[-1].end_s
        reached = _reached(log, t, xyz, wp, wp.index + offset, start)
        if reached is None:
            warnings.append(f"waypoint {k + 1} of {len(waypoints)} was never passed: legs stop there")
            return [*phases, whole], legs
        phases.append(Phase(f"leg {k + 1}", start, *reached))
        legs.append((start, reached[0]))
    last = phases[-1].end_s
    phases.append(Phase(LEGS, phases[1].start_s, last, "first leg's start -> last leg's end"))
    if not window.landed:
        warnings.append("no landing recorded: no RTL or landing phase")
    elif items[-1].command == NAV_RTL:
        descent_s, source = _descent_start(log, last, window.landing_s)
        climbed_s = _climb_end(log, last, descent_s)
        low_s = _below(log, descent_s, window.landing_s, descend_alt_m(log))
        phases += [Phase(RTL, last, descent_s, source),
                   Phase(RTL_CLIMB, last, climbed_s, "to within 1 m of the return's highest point"),
                   Phase(RTL_RETURN, climbed_s, descent_s, source),
                   Phase(LANDING, descent_s, window.landing_s, window.source),
                   Phase(RTL_DESCENT, descent_s, low_s, f"down to {descend_alt_m(log):g} m above the landing"),
                   Phase(TOUCHDOWN, low_s, window.landing_s, window.source)]
    elif items[-1].command == NAV_LAND:
        low_s = _below(log, last, window.landing_s, descend_alt_m(log))
        phases += [Phase(LANDING, last, window.landing_s, window.source),
                   Phase(RTL_DESCENT, last, low_s, f"down to {descend_alt_m(log):g} m above the landing"),
                   Phase(TOUCHDOWN, low_s, window.landing_s, window.source)]
    dwell = _acceptance_s(t, xyz, waypoints, legs)
    if dwell is not None:
        phases.append(Phase(ACCEPTANCE, 0.0, dwell, f"time within {DEFAULT_ACCEPTANCE_M:g} m of the waypoints"))
    return [*phases, whole], legs


def descend_alt_m(log: FlightLog) -> float:
    """Where the final descent slows: the recorded RTL_DESCEND_ALT (PX4) or
    LAND_ALT_LOW_M (ArduCopter), else DESCEND_ALT_M."""
    params = log.parameters
    for name in ("RTL_DESCEND_ALT", "LAND_ALT_LOW_M"):
        if params.get(name, 0.0) > 0:
            return float(params[name])
    return DESCEND_ALT_M


def _climb_end(log: FlightLog, after_s: float, until_s: float) -> float:
    """The first moment of the return within DESCENT_MARGIN_M of its highest point."""
    t, xyz = local_track(log)
    inside = np.flatnonzero((t > after_s) & (t <= until_s))
    if not len(inside):
        return until_s
    z = xyz[inside, 2]
    return float(t[inside[np.flatnonzero(z >= z.max() - DESCENT_MARGIN_M)[0]]])


def _below(log: FlightLog, after_s: float, until_s: float, height_m: float) -> float:
    """The first moment after `after_s` within `height_m` above where it landed."""
    t, xyz = local_track(log)
    inside = np.flatnonzero((t > after_s) & (t <= until_s))
    if not len(inside):
        return until_s
    ground = xyz[inside[-1], 2]
    low = inside[np.flatnonzero(xyz[inside, 2] - ground <= height_m)]
    return float(t[low[0]]) if len(low) else until_s


def _acceptance_s(t, xyz, waypoints, legs) -> float | None:
    """Seconds spent within DEFAULT_ACCEPTANCE_M of each waypoint during its leg and the
    next (the vehicle braking into it, holding and leaving it), summed."""
    if not legs:
        return None
    total = 0.0
    for k, (start, end) in enumerate(legs):
        wp = waypoints[k]
        if wp.xyz is None:
            continue
        stop = legs[k + 1][1] if k + 1 < len(legs) else end
        window = (t > start) & (t <= stop)
        near = window & (np.linalg.norm(xyz - np.asarray(wp.xyz), axis=1) <= DEFAULT_ACCEPTANCE_M)
        idx = np.flatnonzero(near)
        if len(idx) > 1:
            dt = np.diff(t)
            total += float(np.sum(dt[idx[:-1]][near[idx[:-1] + 1]]))
    return total


def ground_speed(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """(t, horizontal speed m/s): the autopilot's velocity estimate, else the track's slope."""
    lp = log.channel("/vehicle/local_position")
    if lp is not None and lp.has_values("vn_ms") and lp.has_values("ve_ms"):
        speed = np.hypot(lp["vn_ms"], lp["ve_ms"])
        ok = np.isfinite(speed)
        return lp.t[ok], speed[ok]
    t, xyz = local_track(log)
    t, first = np.unique(t, return_index=True)
    if len(t) < 3:
        return np.zeros(0), np.zeros(0)
    return t, np.linalg.norm(np.gradient(xyz[first, :2], t, axis=0), axis=1)


def fit_legs(lengths_m, times_s) -> LegFit | None:
    """time = overhead + length / speed by least squares; None with fewer than two
    legs or lengths within LEG_FIT_MIN_SPREAD of each other (then the two terms
    cannot be told apart: timing noise alone swings the slope)."""
    lengths, times = np.asarray(lengths_m, dtype=float), np.asarray(times_s, dtype=float)
    if len(lengths) < 2 or np.ptp(lengths) < LEG_FIT_MIN_SPREAD * lengths.max():
        return None
    design = np.column_stack([np.ones_like(lengths), lengths])
    (overhead, per_metre), *_ = np.linalg.lstsq(design, times, rcond=None)
    rms = float(np.sqrt(np.mean((design @ (overhead, per_metre) - times) ** 2)))
    return LegFit(float(overhead), float(1.0 / per_metre) if per_metre > 0 else None, rms, len(lengths))


def segment_distance(points: np.ndarray, a, b) -> np.ndarray:
    """Distance of each point from the segment a-b (3D)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = b - a
    length2 = float(ab @ ab)
    u = np.zeros(len(points)) if length2 == 0 else np.clip((points - a) @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(points - (a + u[:, None] * ab), axis=1)


def analyse(log: FlightLog) -> FlightFidelity:
    """The fidelity measures of one recording (see the module docstring)."""
    warnings = list(log.warnings)
    origin = home_origin(log)
    items = planned_items(log, origin) if origin is not None else ()
    if not items:
        warnings.append("no mission attachment (mission.plan) or no position: no phases, legs or waypoints")
    metrics = flight_metrics(log)  # mission time and distance over the same window
    warnings += metrics.warnings
    window = flight_window(log)
    if window is None:
        return FlightFidelity(str(log.path), describe(log), (), None, None, None, (), None, (), None, None,
                              tuple(warnings))
    phases, legs = _phases(log, window, items, warnings) if items else ([Phase(
        WHOLE, window.takeoff_s, window.landing_s, window.source)], [])

    st, speed = ground_speed(log)
    airborne = window.mask(st)
    peak = float(speed[airborne].max()) if airborne.any() else None
    mean = integrate(st, speed, window) / window.duration_s if airborne.any() and window.duration_s > 0 else None

    # Planned legs: from the takeoff item (launch point at takeoff height) through every waypoint.
    path = [i.xyz for i in items if i.command in (NAV_TAKEOFF, NAV_WAYPOINT) and i.xyz is not None]
    lengths = tuple(float(math.dist(a, b)) for a, b in zip(path, path[1:]))
    fit = fit_legs(lengths[:len(legs)], [end - start for start, end in legs])

    t, xyz = positions_enu(log, origin) if origin is not None else (np.zeros(0), np.zeros((0, 3)))
    flown = xyz[window.mask(t)]
    closest = tuple(float(np.linalg.norm(flown - p, axis=1).min()) if len(flown) else None
                    for p in path[1:])
    off_track = np.concatenate([segment_distance(xyz[(t > start) & (t <= end)], path[k], path[k + 1])
                                for k, (start, end) in enumerate(legs)]) if legs else np.zeros(0)
    rms = float(np.sqrt(np.mean(off_track ** 2))) if len(off_track) else None
    worst = float(off_track.max()) if len(off_track) else None
    return FlightFidelity(str(log.path), describe(log), tuple(phases), metrics.distance_m, peak, mean,
                          lengths, fit, closest, rms, worst, tuple(warnings), battery_at_landing(log, window))


def battery_at_landing(log: FlightLog, window: FlightWindow) -> float | None:
    """The battery's remaining percentage at landing: the lowest reported in the air (it
    only falls there; PX4 SITL's simulated battery jumps back to full at disarming, which
    can be the landing's own sample)."""
    ch = log.channel("/vehicle/battery")
    if ch is None or "remaining_pct" not in ch:
        return None
    pct = np.asarray(ch["remaining_pct"], dtype=float)
    ok = np.isfinite(pct) & (ch.t >= window.takeoff_s) & (ch.t <= window.landing_s)
    return float(pct[ok].min()) if ok.any() else None


def compare(reference: FlightLog, candidate: FlightLog, *,
            reference_params: dict[str, float] | None = None) -> FidelityReport:
    """How `candidate` flew the mission compared with `reference` (ratios candidate /
    reference). `reference_params`: the reference autopilot's parameters where the
    recording has none of its own."""
    ref, cand = analyse(reference), analyse(candidate)
    warnings = [f"reference: {w}" for w in ref.warnings] + [f"candidate: {w}" for w in cand.warnings]
    if len(ref.leg_lengths_m) != len(cand.leg_lengths_m) or not np.allclose(
            ref.leg_lengths_m, cand.leg_lengths_m, atol=0.5):
        warnings.append("the two recordings carry different missions: legs compared by number only")
    autopilot = "ardupilot" if reference.flight.get("autopilot", "").lower() == "ardupilot" else "px4"
    return FidelityReport(ref, cand, tuple(warnings), reference.parameters or dict(reference_params or {}),
                          candidate.parameters, autopilot)
