"""What a flight reports while it flies, and how the command line shows it."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d
from rich.console import Console
from rich.live import Live
from rich.table import Table
from rich.text import Text

from .recorder import Recording, read_recording


@dataclass(frozen=True)
class ProgressEvent:
    """A snapshot for progress displays: the step under way and the vehicle's state."""

    step: str                 # the flight-story step being waited for (e.g. "mission_finished")
    t_s: float                # vehicle time
    mode: str                 # the autopilot's own name for its flight mode
    waypoint: int             # waypoints passed so far
    total: int                # waypoints in the mission
    battery_pct: float
    alt_rel_m: float
    armed: bool
    status_text: str
    phase: str = ""           # what the vehicle is doing (flighttest.phase), "" before it is heard
    flown_m: float = math.nan       # along the reported track so far
    remaining_m: float = math.nan   # still to fly along the plan (in the air only)
    remaining_s: float = math.nan   # estimated time left

    @property
    def doing(self) -> str:
        """The phase, or before the vehicle is heard the step the harness is at."""
        return self.phase or self.step.replace("_", " ")


def _num(value: float, fmt: str) -> str:
    return "?" if value is None or math.isnan(value) else format(value, fmt)


def mmss(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60:02d}:{seconds % 60:02d}"


def distance_text(metres: float) -> str:
    return "?" if metres is None or math.isnan(metres) else (
        f"{metres / 1000:.1f} km" if metres >= 1000 else f"{metres:.0f} m")


def left_text(event: ProgressEvent) -> str:
    """'to go 1.2 km (~03:10)' while in the air, '' otherwise."""
    if math.isnan(event.remaining_m):
        return ""
    return f"to go {distance_text(event.remaining_m)} (~{mmss(event.remaining_s)})"


def progress_line(event: ProgressEvent) -> str:
    left = left_text(event)
    return (f"{event.doing} ({event.mode}), {_num(event.alt_rel_m, '.1f')} m above home, "
            f"bat {_num(event.battery_pct, '.0f')} %, flown {distance_text(event.flown_m)}"
            + (f", {left}" if left else "") + f", t {mmss(event.t_s)}")


class ProgressDisplay:
    """A live one-line status (rich) fed with ProgressEvents."""

    def __init__(self, console: Console):
        self._status = console.status("connecting…")

    def __enter__(self) -> "ProgressDisplay":
        self._status.start()
        return self

    def __exit__(self, *exc) -> None:
        self._status.stop()

    def __call__(self, event: ProgressEvent) -> None:
        self._status.update(progress_line(event))


def distance_flown_m(recording: Recording) -> float:
    """3D length of the recorded track (global positions)."""
    fixes = recording.topic("/vehicle/global_position")
    if len(fixes) < 2:
        return 0.0
    lla = np.array([[f["lat_deg"], f["lon_deg"], f["alt_amsl_m"]] for f in fixes], dtype=float)
    enu = np.column_stack(pymap3d.geodetic2enu(lla[:, 0], lla[:, 1], lla[:, 2], *lla[0]))
    return float(np.linalg.norm(np.diff(enu, axis=0), axis=1).sum())


def battery_used_pct(recording: Recording) -> float:
    levels = [b["remaining_pct"] for b in recording.topic("/vehicle/battery")
              if b["remaining_pct"] is not None]
    # The lowest level, not the last: PX4 SITL's battery refills once disarmed.
    return levels[0] - min(levels) if levels else math.nan


def link_outages(recording: Recording) -> list[tuple[float, float | None]]:
    """(lost, regained or None) vehicle times of each recorded link loss."""
    outages: list[tuple[float, float | None]] = []
    for event in recording.topic("/flight/event"):
        if event["event"] == "link_lost":
            outages.append((event["t"], None))
        elif event["event"] == "link_regained" and outages and outages[-1][1] is None:
            outages[-1] = (outages[-1][0], event["t"])
    return outages


def _outage(lost: float, regained: float | None) -> str:
    return f"at {mmss(lost)}, " + (f"back after {regained - lost:.0f} s" if regained is not None
                                   else "never regained")


def flight_summary(result) -> list[tuple[str, str]]:
    """The one-screen summary of a FlightResult, with figures read from its MCAP."""
    recording = read_recording(result.mcap_path)
    status = result.status + (f" — {result.reason}" if result.reason else "")
    ratio = result.vehicle_time_s / result.wall_time_s if result.wall_time_s > 0 else math.nan
    outages = link_outages(recording)
    return [
        ("status", status),
        ("autopilot", result.autopilot),
        ("waypoints reached", f"{result.waypoints_reached} of {result.waypoints_total}"),
        ("vehicle time", mmss(result.vehicle_time_s)),
        ("wall time", f"{result.wall_time_s:.1f} s ({_num(ratio, '.1f')}x real time)"),
        ("distance", f"{distance_flown_m(recording):.0f} m"),
        ("battery used", f"{_num(battery_used_pct(recording), '.1f')} %"),
        *([("link lost", "; ".join(_outage(*o) for o in outages))] if outages else []),
        ("recording", str(result.mcap_path)),
    ]


def summary_table(rows: list[tuple[str, str]], *, title: str) -> Table:
    table = Table(title=title, show_header=False, title_justify="left")
    table.add_column(style="bold", no_wrap=True)
    table.add_column(overflow="fold")  # paths and reasons wrap rather than vanish
    for key, value in rows:
        table.add_row(key, value)
    return table


class OperationDisplay:
    """Progress of an operation (flighttest.operation_flight): one live line per vehicle
    on a terminal, with the operation's news printed above them; elsewhere (CI logs) the
    news and a line each time a vehicle's phase changes."""

    def __init__(self, console: Console):
        self.console = console
        self.lines: dict[int, str] = {}
        self._phases: dict[int, str] = {}
        self._live = Live(console=console, refresh_per_second=4, transient=True) if console.is_terminal else None

    def __enter__(self) -> "OperationDisplay":
        if self._live:
            self._live.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._live:
            self._live.stop()

    def progress(self, flight, event: ProgressEvent) -> None:
        """`flight`: an OperationFlight; the line is its vehicle's."""
        line = f"vehicle {flight.vehicle} {flight.name}: {progress_line(event)}"
        self.lines[flight.vehicle] = line
        if self._live:
            self._live.update(Text("\n".join(self.lines[v] for v in sorted(self.lines))))
        elif self._phases.get(flight.vehicle) != event.doing:
            self._phases[flight.vehicle] = event.doing
            self.console.print(line, highlight=False, markup=False, soft_wrap=True)

    def say(self, line: str) -> None:
        self.console.print(line, highlight=False, markup=False, soft_wrap=True)
