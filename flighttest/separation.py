"""Separation between the vehicles of one operation: every vehicle's live position on
one board, and a `separation` event whenever two of them come too close.

A loss of separation is two vehicles closer than both thresholds at once: less than
`horizontal_m` apart over the ground and less than `vertical_m` apart in height
(default 10 m and 5 m). Vehicles in different altitude layers, or apart over the
ground, are separated. Positions are the vehicles' own telemetry (lat, lon, altitude
AMSL) put into the operation's shared local frame (planner.geometry.geodesy); each new fix of a
vehicle is compared with every other vehicle's latest fix while that one is fresh, and
a pair counts while at least one of the two is in the air (vehicles parked on the
ground meet nobody).

A loss is one encounter: recorded once as it begins (`separation`, in both vehicles'
recordings), followed to its closest approach, and ended (`separation_regained`) once
the pair is apart by RESTORE_MARGIN more than a threshold, so that a pass along the
boundary is one encounter rather than one per sample. The least separation of the
operation (the closest two vehicles came, in 3D) is kept whether or not it was a loss.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone

from planner.geometry.geodesy import point_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.operations.separation import HORIZONTAL_M as DEFAULT_HORIZONTAL_M, VERTICAL_M as DEFAULT_VERTICAL_M

from .telemetry import VehicleState

# An encounter ends once the pair is this much farther apart than a threshold (x 1.1:
# 11 m or 5.5 m by default): position noise at the boundary does not split it in two.
RESTORE_MARGIN = 1.1
# Another vehicle's fix older than this (vehicle seconds, at the speed-up) is not
# compared: it has stopped reporting (landed and gone, link lost) and the position may
# be far from where it is now. Never under STALE_MIN_WALL_S of wall time (a busy host).
STALE_S = 1.0
STALE_MIN_WALL_S = 0.25

# Records an event in one vehicle's recording: Telemetry.event(name, detail, **fields).
EventSink = Callable[..., None]


class SeparationError(ValueError):
    """Thresholds that are no positive distance."""


@dataclass(frozen=True)
class Thresholds:
    """What counts as a loss of separation: closer than both, at once."""

    horizontal_m: float = DEFAULT_HORIZONTAL_M
    vertical_m: float = DEFAULT_VERTICAL_M

    def __post_init__(self):
        for name in ("horizontal_m", "vertical_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0):
                raise SeparationError(f"separation threshold {name} must be a positive number of metres, "
                                      f"got {value!r}")

    def lost(self, horizontal_m: float, vertical_m: float) -> bool:
        return horizontal_m < self.horizontal_m and vertical_m < self.vertical_m

    def regained(self, horizontal_m: float, vertical_m: float) -> bool:
        return (horizontal_m >= self.horizontal_m * RESTORE_MARGIN
                or vertical_m >= self.vertical_m * RESTORE_MARGIN)

    def as_dict(self) -> dict:
        return {"horizontal_m": self.horizontal_m, "vertical_m": self.vertical_m}


@dataclass(frozen=True)
class Fix:
    """One vehicle's position as its telemetry reported it."""

    vehicle: int
    flight: str
    t_s: float                      # the vehicle's own clock
    op_s: float                     # the operation's clock when it arrived
    wall_s: float                   # monotonic, when it arrived
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    xyz: tuple[float, float, float]  # the operation's local frame (x east, y north, z up)
    in_air: bool

    def as_dict(self) -> dict:
        x, y, z = self.xyz
        return {"vehicle": self.vehicle, "flight": self.flight, "t_s": round(self.t_s, 3),
                "lat_deg": self.lat_deg, "lon_deg": self.lon_deg, "alt_amsl_m": round(self.alt_amsl_m, 3),
                "x_m": round(x, 3), "y_m": round(y, 3), "z_m": round(z, 3), "in_air": self.in_air}


@dataclass(frozen=True)
class Sample:
    """Two vehicles' fixes compared (`a` the lower vehicle number)."""

    a: Fix
    b: Fix
    utc: str

    @property
    def horizontal_m(self) -> float:
        return math.hypot(self.a.xyz[0] - self.b.xyz[0], self.a.xyz[1] - self.b.xyz[1])

    @property
    def vertical_m(self) -> float:
        return abs(self.a.xyz[2] - self.b.xyz[2])

    @property
    def distance_m(self) -> float:
        return math.hypot(self.horizontal_m, self.vertical_m)

    @property
    def op_s(self) -> float:
        return max(self.a.op_s, self.b.op_s)

    @property
    def vehicles(self) -> tuple[int, int]:
        return self.a.vehicle, self.b.vehicle

    def as_dict(self) -> dict:
        return {"vehicles": list(self.vehicles), "op_s": round(self.op_s, 2), "utc": self.utc,
                "horizontal_m": round(self.horizontal_m, 2), "vertical_m": round(self.vertical_m, 2),
                "distance_m": round(self.distance_m, 2), "positions": [self.a.as_dict(), self.b.as_dict()]}


@dataclass
class Encounter:
    """One loss of separation between a pair, from its first sample to its end."""

    first: Sample
    closest: Sample
    last: Sample
    ended: bool = False

    @property
    def vehicles(self) -> tuple[int, int]:
        return self.first.vehicles

    def as_dict(self) -> dict:
        return {"vehicles": list(self.vehicles), "flights": [self.first.a.flight, self.first.b.flight],
                "began_op_s": round(self.first.op_s, 2), "began_utc": self.first.utc,
                "ended_op_s": round(self.last.op_s, 2) if self.ended else None,
                "first": self.first.as_dict(), "closest": self.closest.as_dict()}


@dataclass
class SeparationMonitor:
    """The shared board: `join` a vehicle to get the position watcher its flight's
    telemetry feeds; `leave` once its flight has ended. Runs in one event loop."""

    origin: GeoOrigin
    thresholds: Thresholds = Thresholds()
    clock: Callable[[], float] = time.monotonic   # the operation's clock, seconds
    speedup: float = 1.0
    on_encounter: Callable[[Encounter], None] | None = None   # told as each one begins
    encounters: list[Encounter] = field(default_factory=list, init=False)
    least: Sample | None = field(default=None, init=False)
    _fixes: dict[int, Fix] = field(default_factory=dict, init=False, repr=False)   # each vehicle's latest
    _sinks: dict[int, EventSink] = field(default_factory=dict, init=False, repr=False)
    _open: dict[tuple[int, int], Encounter] = field(default_factory=dict, init=False, repr=False)

    @property
    def stale_wall_s(self) -> float:
        return max(STALE_MIN_WALL_S, STALE_S / self.speedup)

    def join(self, vehicle: int, flight: str, sink: EventSink) -> Callable[[VehicleState], None]:
        """Put `vehicle` (flying `flight`) on the board; `sink` records events in its
        recording. Returns the watcher to call with each new position fix."""
        self._sinks[vehicle] = sink
        return lambda state: self.update(vehicle, flight, state)

    def leave(self, vehicle: int) -> None:
        """The vehicle's flight has ended: off the board; its open encounters end there."""
        self._fixes.pop(vehicle, None)
        self._sinks.pop(vehicle, None)
        for pair in [p for p in self._open if vehicle in p]:
            self._open.pop(pair).ended = True

    def update(self, vehicle: int, flight: str, state: VehicleState) -> None:
        here = (state.lat_deg, state.lon_deg, state.alt_amsl_m)
        if not all(map(math.isfinite, here)):
            return
        wall = time.monotonic()
        xyz = point_to_enu(self.origin, *here)
        fix = Fix(vehicle, flight, state.t_s, self.clock(), wall, *here, xyz, state.in_air)
        self._fixes[vehicle] = fix
        for other in list(self._fixes.values()):
            if other.vehicle == vehicle or wall - other.wall_s > self.stale_wall_s:
                continue
            if fix.in_air or other.in_air:
                a, b = sorted((fix, other), key=lambda f: f.vehicle)
                self._judge(Sample(a, b, datetime.now(timezone.utc).isoformat(timespec="milliseconds")))

    def _judge(self, sample: Sample) -> None:
        if self.least is None or sample.distance_m < self.least.distance_m:
            self.least = sample
        h, v = sample.horizontal_m, sample.vertical_m
        encounter = self._open.get(sample.vehicles)
        if encounter is None:
            if self.thresholds.lost(h, v):
                encounter = Encounter(sample, sample, sample)
                self._open[sample.vehicles] = encounter
                self.encounters.append(encounter)
                self._record("separation", sample, encounter)
                if self.on_encounter is not None:
                    self.on_encounter(encounter)
            return
        encounter.last = sample
        if sample.distance_m < encounter.closest.distance_m:
            encounter.closest = sample
        if self.thresholds.regained(h, v):
            encounter.ended = True
            del self._open[sample.vehicles]
            self._record("separation_regained", sample, encounter)

    def _record(self, name: str, sample: Sample, encounter: Encounter) -> None:
        """The event in both vehicles' recordings, each told from its own side."""
        t = self.thresholds
        closest = encounter.closest
        for own, other in ((sample.a, sample.b), (sample.b, sample.a)):
            sink = self._sinks.get(own.vehicle)
            if sink is None:
                continue
            if name == "separation":
                detail = (f"loss of separation with vehicle {other.vehicle} ({other.flight}): "
                          f"{sample.horizontal_m:.1f} m apart horizontally, {sample.vertical_m:.1f} m "
                          f"vertically (thresholds {t.horizontal_m:g} m and {t.vertical_m:g} m)")
            else:
                detail = (f"separated again from vehicle {other.vehicle} ({other.flight}); closest "
                          f"{closest.horizontal_m:.1f} m horizontally, {closest.vertical_m:.1f} m vertically "
                          f"at operation time {closest.op_s:.1f} s")
            sink(name, detail, other_vehicle=other.vehicle, other_flight=other.flight,
                 horizontal_m=sample.horizontal_m, vertical_m=sample.vertical_m, op_s=sample.op_s,
                 lat_deg=own.lat_deg, lon_deg=own.lon_deg, alt_amsl_m=own.alt_amsl_m,
                 other_lat_deg=other.lat_deg, other_lon_deg=other.lon_deg, other_alt_amsl_m=other.alt_amsl_m,
                 closest_horizontal_m=closest.horizontal_m, closest_vertical_m=closest.vertical_m,
                 threshold_horizontal_m=t.horizontal_m, threshold_vertical_m=t.vertical_m)

    def report(self) -> dict:
        """The operation summary's `separation` section."""
        return {"thresholds": self.thresholds.as_dict(), "rule": "a loss is closer than both thresholds at once",
                "losses": len(self.encounters), "events": [e.as_dict() for e in self.encounters],
                "least": self.least.as_dict() if self.least else None}
