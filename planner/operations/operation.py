"""An operation: one coverage plan flown as several sorties (one battery each), by one
vehicle after another or by several at once, and its files.

write_operation puts one QGroundControl `.plan` and one WPL 110 `.waypoints` per sortie
(sortie-01.plan, ...) beside `operation.json`, which lists the homes (local x, y and
lat / lon / AMSL), the sorties (vehicle, home, start time, files, the plan's viewpoints
each visits, expected time, energy and battery at landing), the budget and the totals.
read_operation reads it back, the missions through the .plan reader.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..jsontext import JsonTextError, parse_json, read_text_bounded
from ..mission.mission import Mission
from ..mission.missionfile import MissionError, read_plan, write_plan, write_wpl
from ..outfile import write_text

FORMAT = "flighttest-operation"
VERSION = 1
FILE_NAME = "operation.json"
MAX_OPERATION_BYTES = 16 << 20


class OperationError(MissionError):
    """An operation that cannot be planned, written or read; the message names the file
    and field (or the option) at fault."""


@dataclass(frozen=True)
class Home:
    """A launch and recovery point H^k (Eq. B.3): local x, y (m) and where that is."""

    name: str
    x: float
    y: float
    lat_deg: float
    lon_deg: float
    amsl_m: float


@dataclass(frozen=True)
class Sortie:
    """One flight on one battery. `viewpoints`: indices of the parent mission's
    waypoints it visits, in flying order; `start_s`: seconds after the operation's
    start at which it takes off; expected figures from planner/operations/budget.py."""

    index: int
    vehicle: int
    home: str
    start_s: float
    mission: Mission
    viewpoints: tuple[int, ...]
    expected_time_s: float
    expected_energy_wh: float
    battery_at_landing: float
    distance_m: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.expected_time_s

    @property
    def file_stem(self) -> str:
        return f"sortie-{self.index:02d}"


@dataclass(frozen=True)
class Operation:
    """The sorties covering one plan. t_max_s: the budget as flight time at cruise
    (the usable energy over cruise power, Eq. B.4's T_max); energy_budget_wh: what a
    sortie may draw and still land with `reserve`; lower_bound_k: ceil(total work /
    budget); least_separation_m: the least horizontal distance between two vehicles
    airborne at once within 5 m of each other vertically (None: never)."""

    name: str
    algorithm: str
    homes: tuple[Home, ...]
    vehicles: int
    sorties: tuple[Sortie, ...]
    t_max_s: float
    reserve: float
    lower_bound_k: int
    solver: str
    solve_s: float
    least_separation_m: float | None
    vehicle_profile: str = "mavic2-ea"
    cruise_speed_ms: float = 5.0
    transit_speed_ms: float = 5.0
    energy_budget_wh: float = 0.0

    @property
    def k(self) -> int:
        return len(self.sorties)

    @property
    def total_time_s(self) -> float:
        """Eq. B.5's objective: the sum of the sorties' times."""
        return sum(s.expected_time_s for s in self.sorties)

    @property
    def longest_s(self) -> float:
        return max((s.expected_time_s for s in self.sorties), default=0.0)

    @property
    def makespan_s(self) -> float:
        """From the first takeoff to the last landing."""
        return max((s.end_s for s in self.sorties), default=0.0)


def write_operation(op: Operation, directory: str | Path) -> Path:
    """Write every sortie's .plan and .waypoints and operation.json into `directory`
    (created); returns the operation file's path."""
    folder = Path(directory)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OperationError(f"{folder}: cannot create the operation folder: {exc.strerror or exc}") from None
    for s in op.sorties:
        write_plan(s.mission, folder / f"{s.file_stem}.plan")
        write_wpl(s.mission, folder / f"{s.file_stem}.waypoints")
    path = folder / FILE_NAME
    try:
        write_text(path, json.dumps(operation_document(op), indent=1, allow_nan=False) + "\n")
    except OSError as exc:
        raise OperationError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return path


def operation_document(op: Operation) -> dict:
    """operation.json's content."""
    return {
        "format": FORMAT, "version": VERSION, "name": op.name, "algorithm": op.algorithm,
        "solver": op.solver, "solve_s": op.solve_s, "vehicle_profile": op.vehicle_profile,
        "vehicles": op.vehicles, "reserve": op.reserve, "t_max_s": op.t_max_s,
        "energy_budget_wh": op.energy_budget_wh, "cruise_speed_ms": op.cruise_speed_ms,
        "transit_speed_ms": op.transit_speed_ms, "lower_bound_k": op.lower_bound_k,
        "least_separation_m": op.least_separation_m,
        "homes": [{"name": h.name, "x": h.x, "y": h.y, "lat_deg": h.lat_deg, "lon_deg": h.lon_deg,
                   "amsl_m": h.amsl_m} for h in op.homes],
        "sorties": [{"index": s.index, "vehicle": s.vehicle, "home": s.home, "start_s": s.start_s,
                     "plan": f"{s.file_stem}.plan", "waypoints": f"{s.file_stem}.waypoints",
                     "viewpoints": list(s.viewpoints), "expected_time_s": s.expected_time_s,
                     "expected_energy_wh": s.expected_energy_wh, "battery_at_landing": s.battery_at_landing,
                     "distance_m": s.distance_m} for s in op.sorties],
        "totals": {"sorties": op.k, "time_s": op.total_time_s, "longest_s": op.longest_s,
                   "makespan_s": op.makespan_s,
                   "energy_wh": sum(s.expected_energy_wh for s in op.sorties),
                   "distance_m": sum(s.distance_m for s in op.sorties),
                   "viewpoints": sum(len(s.viewpoints) for s in op.sorties)},
    }


def read_operation(path: str | Path) -> Operation:
    """The Operation in `path` (operation.json, or the folder holding it), each sortie's
    mission read from its .plan file beside it."""
    path = Path(path)
    if path.is_dir():
        path = path / FILE_NAME
    try:
        doc = parse_json(read_text_bounded(path, max_bytes=MAX_OPERATION_BYTES, what="operation file"))
    except OSError as exc:
        raise OperationError(f"{path}: cannot read the operation file: {exc.strerror or exc}") from None
    except JsonTextError as exc:
        raise OperationError(f"{path}: {exc}") from None
    field = _Fields(path)
    if not isinstance(doc, dict):
        raise OperationError(f"{path}: not an operation file (a JSON object with format {FORMAT!r})")
    if doc.get("format") != FORMAT:
        raise OperationError(f"{path}: format: expected {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise OperationError(f"{path}: version: this reader knows version {VERSION}, got {doc.get('version')!r}")
    homes = tuple(Home(field.text(h, f"homes[{i}]", "name"),
                       *(field.number(h, f"homes[{i}]", key) for key in ("x", "y", "lat_deg", "lon_deg", "amsl_m")))
                  for i, h in enumerate(field.items(doc, "homes")))
    names = {h.name for h in homes}
    sorties = []
    for i, s in enumerate(field.items(doc, "sorties")):
        where = f"sorties[{i}]"
        home = field.text(s, where, "home")
        if home not in names:
            raise OperationError(f"{path}: {where}.home: {home!r} is none of the homes ({', '.join(sorted(names))})")
        plan = path.parent / field.text(s, where, "plan")
        try:
            mission = read_plan(plan)
        except MissionError as exc:
            raise OperationError(f"{path}: {where}.plan: {exc}") from None
        viewpoints = s.get("viewpoints")
        if not (isinstance(viewpoints, list) and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                                     for v in viewpoints)):
            raise OperationError(f"{path}: {where}.viewpoints: expected a list of waypoint indices, got {viewpoints!r}")
        sorties.append(Sortie(
            index=field.integer(s, where, "index"), vehicle=field.integer(s, where, "vehicle"), home=home,
            start_s=field.number(s, where, "start_s"), mission=mission, viewpoints=tuple(viewpoints),
            expected_time_s=field.number(s, where, "expected_time_s"),
            expected_energy_wh=field.number(s, where, "expected_energy_wh"),
            battery_at_landing=field.number(s, where, "battery_at_landing"),
            distance_m=field.number(s, where, "distance_m")))
    least = doc.get("least_separation_m")
    return Operation(
        name=field.text(doc, "", "name"), algorithm=field.text(doc, "", "algorithm"), homes=homes,
        vehicles=field.integer(doc, "", "vehicles"), sorties=tuple(sorties), t_max_s=field.number(doc, "", "t_max_s"),
        reserve=field.number(doc, "", "reserve"), lower_bound_k=field.integer(doc, "", "lower_bound_k"),
        solver=field.text(doc, "", "solver"), solve_s=field.number(doc, "", "solve_s"),
        least_separation_m=None if least is None else field.number(doc, "", "least_separation_m"),
        vehicle_profile=field.text(doc, "", "vehicle_profile"), cruise_speed_ms=field.number(doc, "", "cruise_speed_ms"),
        transit_speed_ms=field.number(doc, "", "transit_speed_ms"),
        energy_budget_wh=field.number(doc, "", "energy_budget_wh"))


class _Fields:
    """Typed fields of the operation file, each refusal naming the file and the field."""

    def __init__(self, path: Path):
        self.path = path

    def _get(self, obj, where: str, key: str):
        name = f"{where}.{key}" if where else key
        if not isinstance(obj, dict) or key not in obj:
            raise OperationError(f"{self.path}: {name}: missing")
        return obj[key], name

    def number(self, obj, where: str, key: str) -> float:
        value, name = self._get(obj, where, key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise OperationError(f"{self.path}: {name}: expected a finite number, got {value!r}")
        return float(value)

    def integer(self, obj, where: str, key: str) -> int:
        value, name = self._get(obj, where, key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise OperationError(f"{self.path}: {name}: expected a non-negative integer, got {value!r}")
        return value

    def text(self, obj, where: str, key: str) -> str:
        value, name = self._get(obj, where, key)
        if not isinstance(value, str) or not value:
            raise OperationError(f"{self.path}: {name}: expected a non-empty string, got {value!r}")
        return value

    def items(self, obj, key: str) -> list:
        value, name = self._get(obj, "", key)
        if not isinstance(value, list) or not value:
            raise OperationError(f"{self.path}: {name}: expected a non-empty list, got {value!r}")
        return value
