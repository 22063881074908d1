"""`flighttest compare REHEARSAL.mcap REAL`: the rehearsal (a flight of the mission on a
simulator, before the real one) beside the real flight (the autopilot's own log, or our
recording of it), phase by phase as `fidelity` does (logs.fidelity.compare, the real
flight as the reference), with a verdict on mission time, battery at landing and
coverage as flown.

Coverage as flown comes from a hook: a function of a FlightLog giving the share (%) of
the map the camera saw as flown, or None (no map or field of view: the verdict then
says coverage is not judged, and why); by default logs.flown_coverage.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from planner.outfile import save_figure, write_text

from .errors import LogError
from .fidelity import WHOLE, FidelityReport, compare as fidelity_compare
from .flightlog import FlightLog, read_flight
from .metrics import flight_metrics
from .track import flight_window, home_origin, positions_enu, series_at

CoverageHook = Callable[[FlightLog], Optional[float]]
TIME_TOL = 0.05          # whole mission time, relative (fidelity's default)
BATTERY_TOL_PCT = 5.0    # battery at landing, percentage points
COVERAGE_TOL_PCT = 5.0   # coverage as flown, percentage points


def default_coverage_hook() -> tuple[CoverageHook | None, str]:
    """Coverage as flown (logs.flown_coverage) of a flight over the map it carries: None
    for a log without a map or a field of view."""
    from .flown_coverage import flown_coverage

    def hook(log: FlightLog) -> float | None:
        flown = flown_coverage(log)
        return None if flown is None else flown.percent
    return hook, ""


@dataclass(frozen=True)
class Check:
    """One line of the verdict: the measure in each flight, and whether it agrees."""

    name: str
    unit: str
    rehearsal: float | None
    real: float | None
    tolerance: str
    ok: bool | None            # None: not judged (`note` says why)
    note: str = ""

    def line(self) -> str:
        def num(v):
            return "-" if v is None else f"{v:.1f}"
        state = {True: "ok", False: "OUTSIDE", None: "not judged"}[self.ok]
        text = (f"{self.name:<22} rehearsal {num(self.rehearsal):>8} {self.unit:<4} real {num(self.real):>8} "
                f"{self.unit:<4} ({self.tolerance}): {state}")
        return text + (f" — {self.note}" if self.note else "")


@dataclass(frozen=True)
class Comparison:
    rehearsal: str
    real: str
    fidelity: FidelityReport
    checks: tuple[Check, ...]
    warnings: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """Every judged check agrees, and at least the mission time was judged."""
        judged = [c for c in self.checks if c.ok is not None]
        return bool(judged) and all(c.ok for c in judged) and self.checks[0].ok is not None

    def text(self) -> str:
        lines = [f"rehearsal: {self.rehearsal}", f"real:      {self.real}", "", self.fidelity.table(), "",
                 "verdict:"]
        lines += [f"  {c.line()}" for c in self.checks]
        lines.append("  the rehearsal " + ("predicted the real flight" if self.passed else
                                           "did NOT predict the real flight within tolerance"))
        lines += [f"warning: {w}" for w in self.warnings if w not in self.fidelity.warnings]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"rehearsal": self.rehearsal, "real": self.real, "passed": self.passed,
                "checks": [asdict(c) for c in self.checks], "fidelity": self.fidelity.as_dict(),
                "warnings": list(self.warnings)}


def battery_at_landing(log: FlightLog) -> float | None:
    """Battery remaining (%) at the end of the flight window, None when not in the log."""
    w = flight_window(log)
    bat = log.channel("/vehicle/battery")
    if w is None or bat is None or not bat.has_values("remaining_pct"):
        return None
    return float(series_at(np.array([w.landing_s]), bat.t, bat["remaining_pct"])[0])


def _relative(name: str, unit: str, rehearsal, real, tol: float) -> Check:
    if rehearsal is None or real is None:
        which = "rehearsal" if rehearsal is None else "real flight"
        return Check(name, unit, rehearsal, real, f"±{100 * tol:g} %", None, f"not measured in the {which}")
    ok = real > 0 and abs(rehearsal / real - 1.0) <= tol
    return Check(name, unit, rehearsal, real, f"±{100 * tol:g} %", ok,
                 f"ratio {rehearsal / real:.3f}" if real > 0 else "real value 0")


def _points(name: str, rehearsal, real, tol: float, missing: str = "") -> Check:
    if rehearsal is None or real is None:
        which = "rehearsal" if rehearsal is None else "real flight"
        return Check(name, "%", rehearsal, real, f"±{tol:g} points", None, missing or f"not in the {which}'s log")
    return Check(name, "%", rehearsal, real, f"±{tol:g} points", abs(rehearsal - real) <= tol,
                 f"difference {rehearsal - real:+.1f} points")


def compare_flights(rehearsal: FlightLog, real: FlightLog, *, time_tol: float = TIME_TOL,
                    battery_tol: float = BATTERY_TOL_PCT, coverage_tol: float = COVERAGE_TOL_PCT,
                    coverage: CoverageHook | None = None) -> Comparison:
    """The comparison of two flights of one mission (see the module docstring)."""
    warnings = []
    if "mission.plan" not in real.attachments and "mission.plan" in rehearsal.attachments:
        # A ULog holds no mission items: the real flight flew the rehearsal's mission.
        real = replace(real, attachments={**real.attachments, "mission.plan": rehearsal.attachments["mission.plan"]})
        warnings.append("the real flight's log holds no mission: its phases are cut at the rehearsal's mission items")
    report = fidelity_compare(real, rehearsal)   # the real flight is the reference
    a, b = flight_metrics(rehearsal), flight_metrics(real)
    whole = next((row for row in report.phases if row.name == WHOLE), None)
    checks = [_relative("mission time", "s", a.mission_time_s if whole is None else whole.candidate,
                        b.mission_time_s if whole is None else whole.reference, time_tol),
              _points("battery at landing", battery_at_landing(rehearsal), battery_at_landing(real), battery_tol)]
    why = ""
    if coverage is None:
        coverage, why = default_coverage_hook()
    if coverage is None:
        checks.append(Check("coverage as flown", "%", None, None, f"±{coverage_tol:g} points", None,
                            why))
    else:
        checks.append(_points("coverage as flown", coverage(rehearsal), coverage(real), coverage_tol,
                              "no coverage for one of the flights (no camera or map)"))
    warnings += report.warnings
    apart = homes_apart_m(rehearsal, real)
    if apart is not None and apart > SAME_PLACE_M:
        warnings.append(f"the two flights started {apart / 1000:.1f} km apart: not the same mission's launch point")
    if b.mission_time_s is None:
        warnings.append(f"real flight: {b.warnings[0] if b.warnings else 'no flight window'}")
    return Comparison(describe(rehearsal), describe(real), report, tuple(checks), tuple(warnings))


SAME_PLACE_M = 1000.0   # launch points further apart than this are not one mission's


def homes_apart_m(a: FlightLog, b: FlightLog) -> float | None:
    """Horizontal distance between the two flights' launch points."""
    ha, hb = home_origin(a), home_origin(b)
    if ha is None or hb is None:
        return None
    xyz = positions_enu_of_point(ha, hb)
    return float(np.hypot(xyz[0], xyz[1]))


def positions_enu_of_point(origin, point) -> np.ndarray:
    from planner.geometry.geodesy import geodetic_to_enu
    return geodetic_to_enu(origin, np.array([[point.lat_deg, point.lon_deg, point.ground_amsl_m]]))[0]


def describe(log: FlightLog) -> str:
    f = log.flight
    if f.get("backend") == "log":
        kind = {"ulog": "ULog", "dataflash": "DataFlash log", "tlog": "tlog"}.get(f.get("source", ""), "log")
        return f"{log.path.name} ({f.get('autopilot')} {kind}, {f.get('firmware', '')})"
    return f"{log.path.name} ({f.get('backend', '?')} {f.get('vehicle_profile', '')}, {f.get('autopilot', '')})"


def overlay_map(rehearsal: FlightLog, real: FlightLog, path: Path) -> Path:
    """Both tracks from above in one frame (the real flight's home), height and battery
    over time since each takeoff: the PNG at `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    origin = home_origin(real) or home_origin(rehearsal)
    apart = homes_apart_m(rehearsal, real)
    own = apart is not None and apart > SAME_PLACE_M   # far apart: each about its own home
    fig = plt.figure(figsize=(12, 6.5))
    top = fig.add_subplot(1, 2, 1)
    height = fig.add_subplot(2, 2, 2)
    battery = fig.add_subplot(2, 2, 4, sharex=height)
    for log, colour, role in ((real, "C0", "real"), (rehearsal, "C3", "rehearsal")):
        frame = home_origin(log) if own else origin
        t, xyz = positions_enu(log, frame) if frame is not None else (np.zeros(0), np.zeros((0, 3)))
        w = flight_window(log)
        t0 = w.takeoff_s if w is not None else (t[0] if len(t) else 0.0)
        label = f"{role}: {log.path.parent.name}/{log.path.name}"
        if len(t):
            top.plot(xyz[:, 0], xyz[:, 1], color=colour, linewidth=1.2, label=label)
            top.plot(xyz[0, 0], xyz[0, 1], "o", color=colour, markersize=5)
            height.plot(t - t0, xyz[:, 2], color=colour, linewidth=1.2, label=label)
        bat = log.channel("/vehicle/battery")
        if bat is not None and bat.has_values("remaining_pct"):
            battery.plot(bat.t - t0, bat["remaining_pct"], color=colour, linewidth=1.2)
        if w is not None:
            for ax in (height, battery):
                ax.axvline(w.duration_s, color=colour, linestyle=":", linewidth=0.9)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("east of each flight's own home (m)" if own else "east of the real flight's home (m)")
    top.set_ylabel("north (m)")
    top.set_title(f"tracks from above, each about its own home: they started {apart / 1000:.0f} km apart"
                  if own else "tracks from above (dot: first fix)", fontsize=10)
    top.legend(fontsize=8)
    height.set_ylabel("height above home (m)")
    battery.set_ylabel("battery remaining (%)")
    battery.set_xlabel("time since takeoff (s); dotted: landing")
    for ax in (top, height, battery):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def write_compare(rehearsal_path: Path, real_path: Path, out: Path, *, rrd: bool = True,
                  **tolerances) -> tuple[Comparison, dict[str, Path]]:
    """Read both, compare, and write compare.txt, compare.json, overlay.png, phases.png
    and (with `rrd`) compare.rrd (both tracks in one Rerun recording, in the rehearsal's
    map frame when it has a map) into `out`."""
    import json

    from .fidelity_plot import overlay_plot
    from .report import summarize

    rehearsal, real = read_flight(rehearsal_path), read_flight(real_path)
    result = compare_flights(rehearsal, real, **tolerances)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"compare.txt": out / "compare.txt", "compare.json": out / "compare.json"}
    write_text(paths["compare.txt"], result.text() + "\n")
    write_text(paths["compare.json"], json.dumps(result.as_dict(), indent=1, default=str))
    paths["overlay.png"] = overlay_map(rehearsal, real, out / "overlay.png")
    paths["phases.png"] = overlay_plot(result.fidelity, real, rehearsal, out / "phases.png")
    if rrd:
        from .review import write_rerun

        from dataclasses import replace as with_field

        from .planned import planned_path
        from .track import flight_series

        first = summarize(rehearsal_path, log=rehearsal, label="rehearsal")
        second = summarize(real_path, log=real, label="real", proxy=first.proxy)
        origin = first.series.origin
        if first.proxy is None and origin is not None:
            # No map: both tracks about the rehearsal's home, so they overlay in 3D too.
            try:
                planned = planned_path(real, origin)
            except LogError:
                planned = second.planned
            second = with_field(second, series=flight_series(real, origin), planned=planned)
        paths["compare.rrd"] = write_rerun([rehearsal_path, real_path], save=out / "compare.rrd",
                                           summaries=[first, second])
    return result, paths
