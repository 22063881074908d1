"""What a scenario is: a map source, the flights to plan and fly on it, the ground
targets, the SITL setup and the pass/fail criteria.

Everything here is a frozen dataclass so a scenario can be hashed, printed, sent to
a remote worker and written next to its flights as `scenario.json`. Altitudes are
stored as the user wrote them together with their reference ("agl" or "amsl"): Table
5.1 gives AMSL figures while the planner works above ground, so the conversion
happens once, in `FlightSpec.constraints`, against the resolved map's ground level.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flighttest.sim import Fault, Wind
from flighttest.sim.config import SPEEDUP_RANGE, VEHICLES
from planner.constraints import FAA_CEILING_AGL_M, Constraints
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin, ProxyMap
from planner.maps.mapfile import MAX_EXTENT_M
from planner.pipeline import CRUISE_SPEED_RANGE_MS
from planner.vehicle.camera import CAMERAS, Camera
from planner.viewpoints.algorithms import algorithm as registered

if TYPE_CHECKING:
    from .criteria import Criterion

MAP_KINDS = ("file", "montecarlo", "voronoi", "canopy", "meadowbrook")
ALTITUDE_REFERENCES = ("agl", "amsl")
BACKENDS = ("embedded", "px4", "ardupilot")


# Ranges of a scenario's numbers (README, "Scenario files"): beyond them a value is a
# typo, not a rehearsal. Local coordinates as in a map file (docs/map-format.md).
MAX_TRIALS = 1_000

MAX_SORTIES = 20   # a flight's sorties (FlightSpec.sorties), flown one after another
DEFAULT_RULE = "robust"   # a scenario flight plans to the robust visibility rule unless it says rule = "seed"


class ScenarioError(ValueError):
    """A scenario that cannot be run as written; the message names the field, and
    `key` is the offending key where one is (for the file reader's line number)."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


def check_range(where: str, key: str, value, low: float, high: float, *, open_low: bool = False,
                open_high: bool = False) -> None:
    """ScenarioError unless `value` is a finite number within low..high (ends open
    where asked); None (not given) passes."""
    if value is None:
        return
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = (number and math.isfinite(value) and (value > low if open_low else value >= low)
          and (value < high if open_high else value <= high))
    if not ok:
        span = f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise ScenarioError(f"{where}.{key}: must be a number in {span}, got {value!r}", key)


@dataclass(frozen=True)
class MapSource:
    """Where the geometric proxy comes from. kind "file" (path to a planner map
    file), "montecarlo" / "voronoi" (planner generators, `seed`; trial k uses
    seed + k), "canopy" (a CHM raster or LiDAR cloud at `path`, through
    planner.maps.lidar) or "meadowbrook" (the synthetic Chapter 5 forest, `seed`).
    `epsilon`, when set, overrides the map's flat-ground tolerance."""

    kind: str
    path: str | None = None
    seed: int = 0
    epsilon: float | None = None
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in MAP_KINDS:
            raise ScenarioError(f"map.source: unknown kind {self.kind!r} (one of {', '.join(MAP_KINDS)})")
        if self.kind in ("file", "canopy") and not self.path:
            raise ScenarioError(f"map.path: a {self.kind!r} map source needs a path")
        check_range("map", "seed", self.seed, 0, 2**31 - 1)
        check_range("map", "epsilon", self.epsilon, 0.0, 1000.0)


TARGET_KINDS = ("person", "object")
OCCLUSIONS = ("none", "partial", "heavy")


@dataclass(frozen=True)
class GroundTarget:
    """A person or object on the ground at local (x, y) of the scenario's map; its
    latitude/longitude follow once the map (and so its origin) is known. Fields as
    in the targets.json contract of docs/mcap-format.md."""

    name: str
    kind: str
    x: float
    y: float
    width_m: float
    length_m: float
    height_m: float
    occlusion: str = "none"
    description: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TARGET_KINDS:
            raise ScenarioError(f"targets[{self.name}].kind: {self.kind!r} is not one of {', '.join(TARGET_KINDS)}")
        if self.occlusion not in OCCLUSIONS:
            raise ScenarioError(f"targets[{self.name}].occlusion: {self.occlusion!r} is not one of "
                                f"{', '.join(OCCLUSIONS)}")
        where = f"targets[{self.name}]"
        for key in ("x", "y"):
            check_range(where, key, getattr(self, key), -MAX_EXTENT_M, MAX_EXTENT_M)
        for key in ("width_m", "length_m", "height_m"):
            check_range(where, key, getattr(self, key), 0.0, 100.0, open_low=True)

    def record(self, origin: GeoOrigin) -> dict:
        """This target as a targets.json entry, geolocated on `origin`."""
        lat, lon, _ = enu_to_geodetic(origin, np.array([[self.x, self.y, 0.0]]))[0]
        return {"name": self.name, "kind": self.kind, "x": self.x, "y": self.y,
                "lat_deg": float(lat), "lon_deg": float(lon), "width_m": self.width_m,
                "length_m": self.length_m, "height_m": self.height_m, "occlusion": self.occlusion,
                "description": self.description}


@dataclass(frozen=True)
class FlightSpec:
    """One flight of a scenario: an algorithm with its camera and altitude window.

    `z_min`, `z_max`, `ceiling` and `cap` are in the `altitude` reference. `cap` flies
    the original VWSGA with every waypoint above it clipped to it (what the seed did
    with the FAA 245 m AMSL limit in Sec. 5.1); it is planned as "vwsga-capped" at
    that altitude. `alpha_deg` defaults to the camera's field of view; `camera`
    None plans on `alpha_deg` alone and skips the DRI table (the Sec. 4.2 study). `wind` and
    `faults` (flighttest.sim's Wind and Fault: vehicle seconds after arming)
    override the scenario's. `criteria` add to the scenario's criteria.
    `column` names the flight in the side-by-side report (default: `label`); the
    report groups columns by field of view, so "lawn" can head a column in each."""

    label: str
    algorithm: str
    camera: str | None = "thermal"
    z_min: float = 20.0
    z_max: float = 40.0
    altitude: str = "agl"
    alpha_deg: float | None = None
    z_sm: float = 0.5
    ceiling: float | None = None
    cap: float | None = None
    transect_angle_deg: float = 0.0
    cruise_speed_ms: float = 5.0
    solver: str = "ils"
    wind: Wind | None = None
    faults: tuple[Fault, ...] | None = None
    criteria: tuple[Criterion, ...] = ()
    column: str | None = None
    options: tuple[tuple[str, float], ...] = ()   # the algorithm's own options (optimal's time_limit, ...)
    params_file: str | None = None   # a .params / .parm file set on the vehicle before upload (fly --params)
    # the visibility rule it plans to (planner/coverage/visibility.py, docs/visibility.md): "robust" or "seed"
    rule: str = DEFAULT_RULE
    # A viewpoint plan longer than one battery: "auto" flies it as the fewest sorties that each
    # land with the reserve (planner/operations/sorties.py), one after another on the one vehicle
    # with a battery swap between them; K: exactly K; None: one flight whatever it needs.
    sorties: int | str | None = None

    def __post_init__(self) -> None:
        if self.camera is None and self.alpha_deg is None:
            raise ScenarioError(f"flights[{self.label}].alpha_deg: needed when the flight has no camera", "alpha_deg")
        if self.camera is not None and self.camera not in CAMERAS:
            raise ScenarioError(f"flights[{self.label}].camera: unknown camera {self.camera!r} "
                                f"(one of {', '.join(CAMERAS)})", "camera")
        if self.altitude not in ALTITUDE_REFERENCES:
            raise ScenarioError(f"flights[{self.label}].altitude: {self.altitude!r} is not 'agl' or 'amsl'", "altitude")
        where = f"flights[{self.label}]"
        # Heights above ground, or AMSL from the Dead Sea shore to above Everest.
        low, high = (0.0, 1_000.0) if self.altitude == "agl" else (-500.0, 10_000.0)
        for key in ("z_min", "z_max", "ceiling", "cap"):
            check_range(where, key, getattr(self, key), low, high, open_low=key in ("ceiling", "cap"))
        if self.z_max <= self.z_min:
            raise ScenarioError(f"{where}.z_max: {self.z_max:g} must be above z_min {self.z_min:g}", "z_max")
        check_range(where, "alpha_deg", self.alpha_deg, 0.0, 180.0, open_low=True, open_high=True)
        check_range(where, "z_sm", self.z_sm, 0.0, 100.0)
        check_range(where, "transect_angle_deg", self.transect_angle_deg, -360.0, 360.0)
        check_range(where, "cruise_speed_ms", self.cruise_speed_ms, *CRUISE_SPEED_RANGE_MS)
        if self.sorties not in (None, "auto") and (isinstance(self.sorties, bool) or not isinstance(self.sorties, int)
                                                  or not 1 <= self.sorties <= MAX_SORTIES):
            raise ScenarioError(f"{where}.sorties: 'auto' or an integer in 1..{MAX_SORTIES}, got {self.sorties!r}",
                                "sorties")
        if self.sorties is not None and registered(self.planned_algorithm).ordered:
            raise ScenarioError(f"{where}.sorties: {self.algorithm} flies its transects in order; sorties split "
                                "viewpoint plans (vwsga, vwsga-capped, vwsga+, optimal)", "sorties")

    @property
    def camera_model(self) -> Camera | None:
        return None if self.camera is None else CAMERAS[self.camera]

    @property
    def report_label(self) -> str:
        return self.column or self.label

    @property
    def planned_algorithm(self) -> str:
        return "vwsga-capped" if self.cap is not None else self.algorithm

    def agl(self, value: float, proxy: ProxyMap) -> float:
        """An altitude of this spec in metres above the map's ground."""
        return value - proxy.origin.ground_amsl_m if self.altitude == "amsl" else value

    def constraints(self, proxy: ProxyMap) -> Constraints:
        """Planner constraints above ground (the planner's frame) for this map."""
        z_max = self.cap if self.cap is not None else self.z_max
        ceiling = FAA_CEILING_AGL_M if self.ceiling is None else self.agl(self.ceiling, proxy)
        return Constraints(
            alpha_deg=self.camera_model.fov_deg if self.alpha_deg is None else self.alpha_deg,
            z_min=self.agl(self.z_min, proxy),
            z_max=self.agl(z_max, proxy),
            z_sm=self.z_sm,
            ceiling_agl=ceiling,
        )


@dataclass(frozen=True)
class SitlSpec:
    """The autopilot the flights run on: "embedded", "px4", "ardupilot" or a MAVSDK
    URL; `speedup` sim seconds per wall second; `vehicle` the simulator's profile;
    `autopilot` the embedded simulator's persona ("px4", or "ardupilot": ArduCopter);
    `params` parameters the embedded autopilot boots with; `gcs` where its
    ground-station link pushes (default UDP 127.0.0.1:14550, as PX4 SITL's; "none")."""

    backend: str = "embedded"
    speedup: float = 30.0
    vehicle: str = "mavic2-ea"
    wind: Wind = Wind()
    faults: tuple[Fault, ...] = ()
    autopilot: str = "px4"
    # Parameters the embedded autopilot boots with, e.g. (("COM_LOW_BAT_ACT", 0),).
    params: tuple[tuple[str, float], ...] = ()
    # Where the embedded simulators' ground-station link pushes: "udp://HOST:PORT",
    # "none", or None for PX4 SITL's UDP 14550 (flighttest.sim.gcs_link).
    gcs: str | None = None

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS and "://" not in self.backend:
            raise ScenarioError(f"sitl.backend: {self.backend!r} is not one of {', '.join(BACKENDS)} or a URL")
        check_range("sitl", "speedup", self.speedup, *SPEEDUP_RANGE)
        if self.autopilot not in ("px4", "ardupilot"):
            raise ScenarioError(f"sitl.autopilot: {self.autopilot!r} is not px4 or ardupilot", "autopilot")
        if self.vehicle not in VEHICLES:
            raise ScenarioError(f"sitl.vehicle: {self.vehicle!r} is not a vehicle profile "
                                f"(one of {', '.join(VEHICLES)})", "vehicle")
        for name, value in self.params:
            check_range("sitl.params", name, value, -1e9, 1e9)
        if self.gcs is not None:
            from flighttest.sim.gcs_link import parse_gcs
            try:
                parse_gcs(self.gcs)
            except ValueError as exc:
                raise ScenarioError(f"sitl.gcs: {exc}", "gcs") from None


OPERATION_MODES = ("sequential", "concurrent")


@dataclass(frozen=True)
class OperationSpec:
    """An operation bigger than one battery (issue 14): the scenario's one flight is
    planned, split into sorties from `homes` (local x, y of the map) that each land with
    `reserve` of the battery (planner/operations/sorties.py; `sorties` "auto" for the fewest, or a
    number), and flown as one operation (flighttest/operation_flight.py): "sequential"
    on one vehicle with a battery swap between sorties, or "concurrent" on `vehicles`
    vehicles at once, each on its own SITL, watched for separation (closer than
    `separation_horizontal_m` and `separation_vertical_m` at once is a loss).
    `coverage_min`: the union Eq. 4.1 coverage of every flight's camera poses (%) the
    operation must reach; None: not judged."""

    homes: tuple[tuple[float, float], ...]
    sorties: int | str = "auto"
    vehicles: int = 1
    mode: str = "sequential"
    reserve: float = 0.25
    separation_horizontal_m: float = 10.0
    separation_vertical_m: float = 5.0
    coverage_min: float | None = None

    def __post_init__(self) -> None:
        if not self.homes:
            raise ScenarioError("operation.homes: at least one home (launch point) is needed", "homes")
        for i, home in enumerate(self.homes):
            if len(home) != 2:
                raise ScenarioError(f"operation.homes[{i}]: expected [x, y], got {home!r}", "homes")
            for key, value in zip(("x", "y"), home):
                check_range(f"operation.homes[{i}]", key, value, -MAX_EXTENT_M, MAX_EXTENT_M)
        if self.sorties != "auto" and (isinstance(self.sorties, bool) or not isinstance(self.sorties, int)
                                       or not 1 <= self.sorties <= 100):
            raise ScenarioError(f"operation.sorties: 'auto' or an integer in 1..100, got {self.sorties!r}", "sorties")
        if isinstance(self.vehicles, bool) or not isinstance(self.vehicles, int) or not 1 <= self.vehicles <= 16:
            raise ScenarioError(f"operation.vehicles: an integer in 1..16, got {self.vehicles!r}", "vehicles")
        if self.mode not in OPERATION_MODES:
            raise ScenarioError(f"operation.mode: {self.mode!r} is not one of {', '.join(OPERATION_MODES)}", "mode")
        if self.mode == "sequential" and self.vehicles != 1:
            raise ScenarioError(f"operation.vehicles: a sequential operation flies one vehicle, got {self.vehicles}",
                                "vehicles")
        check_range("operation", "reserve", self.reserve, 0.0, 0.9)
        check_range("operation", "separation_horizontal_m", self.separation_horizontal_m, 0.0, 1000.0,
                    open_low=True)
        check_range("operation", "separation_vertical_m", self.separation_vertical_m, 0.0, 1000.0, open_low=True)
        check_range("operation", "coverage_min", self.coverage_min, 0.0, 100.0)


@dataclass(frozen=True)
class Scenario:
    """A rehearsal: every flight in `flights` is planned on the map of each trial,
    flown on the SITL, recorded, summarised and judged by `criteria` (which apply
    to every flight) plus the flight's own criteria (scenarios.runner.run_scenario
    runs it).

    `reference` is the seed's table for the report (see logs.write_report);
    `launch_xy` the local launch point of every flight. `operation` makes the one
    flight an operation of several sorties or vehicles (OperationSpec)."""

    name: str
    description: str
    map: MapSource
    flights: tuple[FlightSpec, ...]
    sitl: SitlSpec = SitlSpec()
    targets: tuple[GroundTarget, ...] = ()
    criteria: tuple[Criterion, ...] = ()
    trials: int = 1
    reference: dict | None = None
    launch_xy: tuple[float, float] = (0.0, 0.0)
    source: str = "builtin"
    operation: OperationSpec | None = None

    def __post_init__(self) -> None:
        if not self.flights:
            raise ScenarioError(f"scenario {self.name!r}: no flights")
        if self.operation is not None and (len(self.flights) != 1 or self.trials != 1):
            raise ScenarioError(f"scenario {self.name!r}: an operation plans one flight ([[flights]]) on one "
                                f"trial, got {len(self.flights)} flight(s) x {self.trials} trial(s)", "operation")
        labels = [f.label for f in self.flights]
        dupes = sorted({x for x in labels if labels.count(x) > 1})
        if dupes:
            raise ScenarioError(f"flights: duplicate label(s) {', '.join(dupes)}")
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or not 1 <= self.trials <= MAX_TRIALS:
            raise ScenarioError(f"trials: must be an integer in 1..{MAX_TRIALS}, got {self.trials!r}", "trials")
        try:
            for key, value in zip(("x", "y"), self.launch_xy):
                check_range("launch", key, value, -MAX_EXTENT_M, MAX_EXTENT_M)
        except ScenarioError as exc:
            raise ScenarioError(str(exc), "launch") from None

    def with_options(self, *, trials: int | None = None, speedup: float | None = None,
                     backend: str | None = None, gcs: str | None = None, rule: str | None = None) -> Scenario:
        """The same scenario with the command line's overrides (`rule`: every flight's
        visibility rule)."""
        sitl = self.sitl
        if gcs is not None:
            sitl = dataclasses.replace(sitl, gcs=gcs)
        if speedup is not None:
            sitl = dataclasses.replace(sitl, speedup=speedup)
        if backend is not None:
            sitl = dataclasses.replace(sitl, backend=backend)
        flights = self.flights if rule is None else tuple(dataclasses.replace(f, rule=rule) for f in self.flights)
        return dataclasses.replace(self, sitl=sitl, flights=flights,
                                   trials=self.trials if trials is None else trials)

    @property
    def trial_count(self) -> int:
        """How many trials (maps) the run flies; campaigns multiply by their cells."""
        return self.trials

    def flights_for(self, trial: int) -> tuple[FlightSpec, ...]:
        """The flights of one trial (the same every trial here; campaigns vary the
        constraints by trial)."""
        return self.flights

    def write_extra_report(self, outcomes: list, run_dir: Path) -> dict[str, Path]:
        """Scenario-specific report files beside the side-by-side report (none here;
        campaigns override it)."""
        return {}

    def as_dict(self) -> dict:
        """JSON-friendly form, attached to every flight as scenario.json."""
        return _jsonable(self)


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
        kind = getattr(value, "kind_name", None)
        if kind:
            out = {"criterion": kind, **out}
        return out
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value
