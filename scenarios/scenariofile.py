"""The declarative scenario form: a TOML file for users who do not write Python.

    name = "smoke"                       # required
    description = "one VWSGA+ flight on a generated map"
    trials = 1                           # generated maps: trial k uses seed + k
    launch = [0.0, 0.0]                  # local x, y of the launch point (m)
    targets = "meadowbrook"              # or [[targets]] tables (below)

    [map]                                # required
    source = "montecarlo"                # file | montecarlo | voronoi | canopy | meadowbrook
    seed = 7                             # generators and meadowbrook
    path = "area.json"                   # file (planner map) and canopy (CHM .tif / .laz); relative to this file,
                                         # or "lidar:NAME" for a file of the public LiDAR samples
    epsilon = 0.5                        # overrides the map's flat-ground tolerance (m)
    ground_amsl = 1200                   # canopy: the ground's altitude (m AMSL) of a height-normalised cloud or a CHM
    size = 200                           # montecarlo: the square's side (m; Sec. 4.2: 40)
    polyhedra = [40, 60]                 # montecarlo: how many polyhedra, fewest and most (Sec. 4.2: 4-10)

    [sitl]
    backend = "embedded"                 # embedded | px4 | ardupilot | a MAVSDK URL
    speedup = 40
    vehicle = "mavic2-ea"
    autopilot = "px4"                    # embedded: the persona it speaks as, px4 | ardupilot (ArduCopter)
    params = { RTL_RETURN_ALT = 40 }     # embedded: parameters the autopilot boots with
    wind = { speed_ms = 8, direction_deg = 270, gust_ms = 2 }
    faults = [{ kind = "battery_low", at_s = 60, value = 20 }]

    [defaults]                           # any [[flights]] key, for every flight
    camera = "thermal"                   # thermal (46°, 640x512) | visual (85°) | none (needs alpha_deg)
    altitude = "agl"                     # z_min, z_max, ceiling and cap: "agl" or "amsl"
    z_min = 20
    z_max = 40

    [criteria]                           # every flight must show these
    completed = true
    coverage_min = 99.0

    [[flights]]
    label = "vwsga+"                     # required, unique
    algorithm = "vwsga+"                 # required: vwsga | vwsga-capped | vwsga+ | lawn30 | lawn70 | optimal
    alpha_deg = 46                       # default: the camera's field of view
    z_sm = 0.5
    ceiling = 122                        # regulatory ceiling the mission is checked against
    cap = 118                            # VWSGA with waypoints clipped to this altitude (Sec. 5.1)
    transect_angle_deg = 48              # lawnmowers
    cruise_speed_ms = 5
    solver = "ils"                       # or "fast-tsp" (not repeatable), "2-opt"
    options = { time_limit = 10 }        # optimal only: time_limit (s), altitude_weight, route_weight
    wind = { ... }                       # override [sitl]
    params = "vehicle.params"            # a .params / .parm file set before upload (fly --params)
    faults = [ ... ]
    criteria = { battery_used_max = 60 } # in addition to [criteria]
    column = "vwsga+"                    # report column name (default: label)
    rule = "robust"                      # the visibility rule it plans to, or "seed" (Eq. 4.1)
    sorties = "auto"                     # past one battery: the fewest sorties that fit, flown in turn

    [operation]                          # the one flight as several sorties / vehicles (docs/operations.md)
    homes = [[-100, 0], [100, 0]]        # launch points, local x, y (m)
    sorties = "auto"                     # the fewest that each fit the battery, or a number
    vehicles = 2                         # flying at once ("concurrent"); 1 for "sequential"
    mode = "concurrent"                  # sequential (one vehicle, battery swaps) | concurrent
    reserve = 0.25                       # battery left at landing
    separation_horizontal_m = 10         # a loss: closer than both at once
    separation_vertical_m = 5
    coverage_min = 95                    # union Eq. 4.1 coverage of all flights' camera poses (%)

    [[targets]]
    name = "A"
    kind = "person"                      # person | object
    x = 12.0
    y = 30.0
    width_m = 0.6
    length_m = 1.7
    height_m = 0.3
    occlusion = "none"                   # none | partial | heavy
    description = "adult lying"

Criteria keys are those of scenarios.criteria.CRITERIA. Every error names the file,
the line and the field: tomllib reports syntax errors with their line; for a
semantic error the line of the offending key is found in the source text.
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from planner.geometry.proxy import ProxyError
from planner.jsontext import JsonTextError, read_text_bounded
from planner.maps.lidar.samples import ENV as LIDAR_ENV, sample_dir
from planner.maps.mapfile import load_map
from planner.viewpoints.algorithms import NAMES as ALGORITHM_NAMES

from .criteria import criterion_from
from flighttest.sim import Fault, SimConfigError, Wind
from flighttest.sim.config import FAULT_KINDS

from .definition import DEFAULT_RULE, FlightSpec, GroundTarget, MapSource, OperationSpec, Scenario, ScenarioError, SitlSpec


class ScenarioFileError(ScenarioError):
    """A scenario file that cannot be used: names the file, line and field."""

    def __init__(self, path: Path | str, line: int | None, field: str, message: str):
        self.path, self.line, self.field = str(path), line, field
        where = f"{self.path}:{line}" if line else self.path
        super().__init__(f"{where}: field {field!r}: {message}")


class SampleDataMissing(ScenarioFileError):
    """A scenario file whose map is one of the public LiDAR samples, on a machine
    without them: the file is sound, its data is not here."""


_FLIGHT_KEYS = {"label", "algorithm", "camera", "z_min", "z_max", "altitude", "alpha_deg", "z_sm", "ceiling",
                "cap", "transect_angle_deg", "cruise_speed_ms", "solver", "wind", "faults", "criteria", "column",
                "options", "params", "rule", "sorties"}
# An algorithm's own options a scenario may set (planner/viewpoints/optimal.py plan_optimal), all numbers.
_ALGORITHM_OPTIONS = {"optimal": {"time_limit", "altitude_weight", "route_weight"}}
_TOP_KEYS = {"name", "description", "trials", "launch", "targets", "map", "sitl", "defaults", "criteria",
             "flights", "operation"}
_OPERATION_KEYS = {"homes", "sorties", "vehicles", "mode", "reserve", "separation_horizontal_m",
                   "separation_vertical_m", "coverage_min"}
LIDAR_PREFIX = "lidar:"   # map.path "lidar:NAME": NAME in the public LiDAR sample folder
_MAP_KEYS = {"source", "seed", "path", "epsilon", "ground_amsl", "size", "polyhedra"}
_SITL_KEYS = {"backend", "speedup", "vehicle", "wind", "faults", "autopilot", "params", "gcs"}
_WIND_KEYS = {"speed_ms", "direction_deg", "gust_ms"}
_FAULT_KEYS = {"kind", "at_s", "duration_s", "value"}
_TARGET_KEYS = {"name", "kind", "x", "y", "width_m", "length_m", "height_m", "occlusion", "description"}
_ALGORITHMS = ALGORITHM_NAMES
_NUMERIC_FLIGHT = ("z_min", "z_max", "alpha_deg", "z_sm", "ceiling", "cap", "transect_angle_deg", "cruise_speed_ms")

MAX_SCENARIO_BYTES = 1 << 20   # a scenario is a page of TOML

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\"'.\s]+?)\s*=")


def _split_key(key: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in key.split("."))


def key_line(text: str, path: tuple) -> int | None:
    """The 1-based line of `path` (keys and array indices, e.g. ("flights", 1,
    "z_min")) in TOML source `text`: the line of that key, else of the nearest
    enclosing table or key that exists."""
    best_line, best_len = None, 0
    table: tuple = ()
    counts: dict[tuple, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            keys = _split_key(header.group(2))
            if header.group(1) == "[[":
                counts[keys] = counts.get(keys, -1) + 1
                table = (*keys, counts[keys])
            else:
                table = keys
            full = table
        else:
            key = _KEY.match(line)
            if not key or line.lstrip().startswith("#"):
                continue
            full = (*table, *_split_key(key.group(1)))
        n = 0
        while n < min(len(full), len(path)) and full[n] == path[n]:
            n += 1
        if n == len(full) and n > best_len:
            best_line, best_len = number, n
    return best_line


class _Reader:
    """Pulls typed values out of the parsed TOML, raising ScenarioFileError with the
    key's line on the first problem."""

    def __init__(self, path: Path, text: str):
        self.path, self.text = path, text

    def fail(self, where: tuple, message: str, error: type[ScenarioFileError] = ScenarioFileError) -> ScenarioFileError:
        field = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in where).replace(".[", "[")
        return error(self.path, key_line(self.text, where), field or "(top level)", message)

    def table(self, value: Any, where: tuple, allowed: set[str]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(where, f"must be a table, got {type(value).__name__}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise self.fail((*where, unknown[0]), f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return value

    def number(self, table: dict, key: str, where: tuple, default: Any = None, *, positive: bool = False):
        if key not in table:
            return default
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail((*where, key), f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail((*where, key), f"must be a finite number, got {value!r}")
        if positive and not value > 0:
            raise self.fail((*where, key), f"must be > 0, got {value!r}")
        return float(value)

    def build(self, where: tuple, cls, *args, **kwargs):
        """cls(*args, **kwargs), its ScenarioError reported at the offending key's line."""
        try:
            return cls(*args, **kwargs)
        except ScenarioError as exc:
            raise self.fail((*where, exc.key) if exc.key else where, str(exc)) from None

    def params(self, value: Any, where: tuple) -> tuple[tuple[str, float], ...]:
        """An autopilot parameter table: NAME = number."""
        if not isinstance(value, dict):
            raise self.fail(where, f"must be a table of NAME = number, got {type(value).__name__}")
        for name in value:
            if not name.replace("_", "").isalnum() or not name.upper() == name:
                raise self.fail((*where, name), "must be an autopilot parameter name (upper case, e.g. COM_LOW_BAT_ACT)")
        return tuple((name, self.number(value, name, where)) for name in sorted(value))

    def string(self, table: dict, key: str, where: tuple, default: Any = None, *, choices=None):
        if key not in table:
            if default is ...:
                raise self.fail((*where, key) if where else (key,), "is required")
            return default
        value = table[key]
        if not isinstance(value, str) or not value:
            raise self.fail((*where, key), f"must be a non-empty string, got {value!r}")
        if choices and value not in choices:
            raise self.fail((*where, key), f"{value!r} is not one of {', '.join(choices)}")
        return value

    def integer(self, table: dict, key: str, where: tuple, default: int) -> int:
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail((*where, key), f"must be an integer, got {value!r}")
        return value

    def wind(self, value: Any, where: tuple) -> Wind:
        t = self.table(value, where, _WIND_KEYS)
        try:
            return Wind(self.number(t, "speed_ms", where, 0.0), self.number(t, "direction_deg", where, 0.0),
                        self.number(t, "gust_ms", where, 0.0))
        except SimConfigError as exc:
            raise self.fail(where, str(exc)) from None

    def faults(self, value: Any, where: tuple) -> tuple[Fault, ...]:
        if not isinstance(value, list):
            raise self.fail(where, "must be a list of tables {kind, at_s, duration_s, value}")
        out = []
        for k, item in enumerate(value):
            w = (*where, k)
            t = self.table(item, w, _FAULT_KEYS)
            at_s = self.number(t, "at_s", w)
            if at_s is None:
                raise self.fail(w, "fault needs at_s (vehicle seconds after arming)")
            kind = self.string(t, "kind", w, ..., choices=FAULT_KINDS)
            try:
                out.append(Fault(kind, at_s, self.number(t, "duration_s", w), self.number(t, "value", w)))
            except SimConfigError as exc:
                raise self.fail(w, str(exc)) from None
        return tuple(out)

    def criteria(self, value: Any, where: tuple) -> tuple:
        if not isinstance(value, dict):
            raise self.fail(where, "must be a table of criteria")
        out = []
        for key, item in value.items():
            try:
                out.append(criterion_from(key, item))
            except ValueError as exc:
                raise self.fail((*where, key), str(exc)) from None
        return tuple(out)


def loads_scenario(text: str, path: Path | str = "<scenario>") -> Scenario:
    """Parse a TOML scenario (see the module docstring); relative paths are taken
    from `path`'s folder."""
    path = Path(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        raise ScenarioFileError(path, int(match.group(1)) if match else None, "(syntax)", str(exc)) from None
    except RecursionError:
        raise ScenarioFileError(path, None, "(syntax)", "arrays or tables nested too deeply") from None
    r = _Reader(path, text)
    r.table(doc, (), _TOP_KEYS)
    name = r.string(doc, "name", (), ...)

    if "map" not in doc:
        raise r.fail(("map",), "is required: a [map] table with a source")
    m = r.table(doc["map"], ("map",), _MAP_KEYS)
    kind = r.string(m, "source", ("map",), ..., choices=("file", "montecarlo", "voronoi", "canopy", "meadowbrook"))
    map_path = r.string(m, "path", ("map",))
    if map_path is not None and map_path.startswith(LIDAR_PREFIX):
        folder = sample_dir()
        if folder is None:
            raise r.fail(("map", "path"), f"{map_path}: the LiDAR sample folder is not there (set {LIDAR_ENV} "
                                          "or provide ../shared/data/lidar beside the repository)",
                         error=SampleDataMissing)
        map_path = str(folder / map_path[len(LIDAR_PREFIX):])
    if map_path is not None and not Path(map_path).is_absolute():
        map_path = str((path.parent / map_path).resolve())
    if kind in ("file", "canopy") and map_path is None:
        raise r.fail(("map", "path"), f"is required for source {kind!r}")
    if map_path is not None and not Path(map_path).is_file():
        raise r.fail(("map", "path"), f"{map_path}: no such file")
    if kind == "file":  # a broken map is bad input, not a flight that fails
        try:
            load_map(map_path)
        except ProxyError as exc:
            raise r.fail(("map", "path"), str(exc)) from None
    ground = r.number(m, "ground_amsl", ("map",))
    if ground is not None and kind != "canopy":
        raise r.fail(("map", "ground_amsl"), "applies to a canopy source only (other maps carry their ground)")
    if ground is not None and not -500.0 <= ground <= 9000.0:
        raise r.fail(("map", "ground_amsl"), f"must be within -500..9000 m AMSL, got {ground:g}")
    options = (("ground_amsl", ground),) if ground is not None else ()
    options += _montecarlo_options(r, m, kind)
    source = r.build(("map",), MapSource, kind, map_path, r.integer(m, "seed", ("map",), 0),
                     r.number(m, "epsilon", ("map",)), options)

    s = r.table(doc.get("sitl", {}), ("sitl",), _SITL_KEYS)
    backend = r.string(s, "backend", ("sitl",), "embedded")
    if backend not in ("embedded", "px4", "ardupilot") and "://" not in backend:
        raise r.fail(("sitl", "backend"), f"{backend!r} is not embedded, px4, ardupilot or a URL")
    autopilot = r.string(s, "autopilot", ("sitl",), "px4", choices=("px4", "ardupilot"))
    sitl = r.build(("sitl",), SitlSpec, backend, r.number(s, "speedup", ("sitl",), 30.0, positive=True),
                    r.string(s, "vehicle", ("sitl",), "mavic2-ea"),
                    r.wind(s["wind"], ("sitl", "wind")) if "wind" in s else Wind(),
                    r.faults(s["faults"], ("sitl", "faults")) if "faults" in s else (),
                    autopilot, r.params(s.get("params", {}), ("sitl", "params")),
                    r.string(s, "gcs", ("sitl",), None))

    defaults = r.table(doc.get("defaults", {}), ("defaults",), _FLIGHT_KEYS - {"label"})
    flights_raw = doc.get("flights")
    if not isinstance(flights_raw, list) or not flights_raw:
        raise r.fail(("flights",), "at least one [[flights]] table is required")
    flights = tuple(_flight(r, item, ("flights", k), defaults) for k, item in enumerate(flights_raw))
    labels = [f.label for f in flights]
    for k, label in enumerate(labels):
        if label in labels[:k]:
            raise r.fail(("flights", k, "label"), f"duplicate label {label!r}")

    targets = _targets(r, doc.get("targets", ()))
    launch = doc.get("launch", [0.0, 0.0])
    if (not isinstance(launch, list) or len(launch) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in launch)):
        raise r.fail(("launch",), f"must be [x, y] in metres, got {launch!r}")
    criteria = r.criteria(doc["criteria"], ("criteria",)) if "criteria" in doc else ()
    trials = r.integer(doc, "trials", (), 1)
    operation = _operation(r, doc["operation"]) if "operation" in doc else None
    return r.build((), Scenario, name=name, description=r.string(doc, "description", (), ""), map=source,
                   flights=flights, sitl=sitl, targets=targets, criteria=criteria, trials=trials,
                   launch_xy=(float(launch[0]), float(launch[1])), source=str(path), operation=operation)


def _montecarlo_options(r: _Reader, m: dict, kind: str) -> tuple:
    """[map] size (m, the square's side) and polyhedra ([fewest, most]) of a Sec. 4.2
    Monte Carlo map, scaled up from its 40 m, 4-10 polyhedra."""
    if not {"size", "polyhedra"} & set(m):
        return ()
    if kind != "montecarlo":
        raise r.fail(("map", "size" if "size" in m else "polyhedra"), "applies to a montecarlo source only")
    out = ()
    if "size" in m:
        size = r.number(m, "size", ("map",), positive=True)
        if not 10.0 <= size <= 2000.0:
            raise r.fail(("map", "size"), f"must be within 10..2000 m, got {size:g}")
        out += (("size", size),)
    if "polyhedra" in m:
        n = m["polyhedra"]
        if (not isinstance(n, list) or len(n) != 2 or not all(isinstance(v, int) and not isinstance(v, bool)
                                                              for v in n) or not 1 <= n[0] <= n[1] <= 5000):
            raise r.fail(("map", "polyhedra"), f"must be [fewest, most] whole numbers in 1..5000, got {n!r}")
        out += (("n_poly", (n[0], n[1])),)
    return out


def _operation(r: _Reader, value: Any) -> OperationSpec:
    """[operation]: homes = [[x, y], ...], sorties = "auto" | K, vehicles, mode, reserve,
    the separation thresholds and coverage_min (scenarios.definition.OperationSpec)."""
    w = ("operation",)
    t = r.table(value, w, _OPERATION_KEYS)
    homes = t.get("homes")
    if (not isinstance(homes, list) or not homes
            or not all(isinstance(h, list) and len(h) == 2 and all(isinstance(v, (int, float)) and not
                                                                   isinstance(v, bool) for v in h) for h in homes)):
        raise r.fail((*w, "homes"), f"must be a list of [x, y] launch points (m), got {homes!r}")
    sorties = t.get("sorties", "auto")
    if sorties != "auto" and (isinstance(sorties, bool) or not isinstance(sorties, int)):
        raise r.fail((*w, "sorties"), f'must be "auto" or a whole number, got {sorties!r}')
    kwargs = {key: r.number(t, key, w) for key in ("reserve", "separation_horizontal_m", "separation_vertical_m",
                                                   "coverage_min") if key in t}
    return r.build(w, OperationSpec, tuple((float(x), float(y)) for x, y in homes), sorties,
                   r.integer(t, "vehicles", w, 1), r.string(t, "mode", w, "sequential",
                                                            choices=("sequential", "concurrent")), **kwargs)


def _flight(r: _Reader, item: Any, where: tuple, defaults: dict) -> FlightSpec:
    """One [[flights]] table over [defaults]; a bad inherited value is reported at
    its line in [defaults]."""
    item = r.table(item, where, _FLIGHT_KEYS)
    t = {**defaults, **item}
    at = {key: (where if key in item else ("defaults",)) for key in t}
    label = r.string(t, "label", where, ...)
    kwargs: dict[str, Any] = {"label": label}
    for key, default, choices in (("algorithm", ..., _ALGORITHMS),
                                  ("camera", "thermal", ("thermal", "visual", "none")),
                                  ("altitude", "agl", ("agl", "amsl")), ("solver", "ils", ("ils", "fast-tsp", "2-opt")),
                                  ("column", None, None), ("rule", DEFAULT_RULE, ("seed", "robust"))):
        value = r.string(t, key, at.get(key, where), default, choices=choices)
        if value is not None:
            kwargs[key] = value
    for key in _NUMERIC_FLIGHT:
        value = r.number(t, key, at.get(key, where), positive=key in ("alpha_deg", "cruise_speed_ms"))
        if value is not None:
            kwargs[key] = value
    if "wind" in t:
        kwargs["wind"] = r.wind(t["wind"], (*at["wind"], "wind"))
    if "faults" in t:
        kwargs["faults"] = r.faults(t["faults"], (*at["faults"], "faults"))
    if "criteria" in t:
        kwargs["criteria"] = r.criteria(t["criteria"], (*at["criteria"], "criteria"))
    if "options" in t:
        kwargs["options"] = _options(r, t["options"], (*at["options"], "options"), kwargs["algorithm"])
    if "params" in t:
        kwargs["params_file"] = _params_file(r, t["params"], (*at["params"], "params"))
    if "sorties" in t:
        kwargs["sorties"] = t["sorties"]   # "auto" or a whole number, checked by FlightSpec
    if kwargs.get("camera") == "none":
        kwargs["camera"] = None
    try:
        return FlightSpec(**kwargs)
    except ScenarioError as exc:  # at the key's line, in [defaults] when inherited from there
        raise r.fail((*at.get(exc.key, where), exc.key) if exc.key else where, str(exc)) from None


def _params_file(r: _Reader, value: Any, where: tuple) -> str:
    """A flight's `params = "FILE"`: a QGroundControl .params or ArduPilot .parm file
    (relative to the scenario file) set on the vehicle before upload, read now so that a
    malformed one is refused at its line before anything flies."""
    from planner.vehicle.paramfile import ParamFileError, read_param_lines

    if not isinstance(value, str) or not value:
        raise r.fail(where, 'must be the path of a .params or .parm file, e.g. params = "vehicle.params"')
    path = Path(value) if Path(value).is_absolute() else (r.path.parent / value).resolve()
    if not path.is_file():
        raise r.fail(where, f"{path}: no such file")
    try:
        read_param_lines(path)
    except ParamFileError as exc:
        raise r.fail(where, str(exc)) from None
    return str(path)


def _options(r: _Reader, value: Any, where: tuple, algorithm: str) -> tuple[tuple[str, float], ...]:
    """A flight's algorithm options: a table of the algorithm's own numeric options,
    an unknown key refused by name with the ones it takes."""
    allowed = _ALGORITHM_OPTIONS.get(algorithm)
    if not allowed:
        raise r.fail(where, f"{algorithm} takes no options in a scenario file (only "
                            f"{', '.join(sorted(_ALGORITHM_OPTIONS))} does)")
    table = r.table(value, where, allowed)
    out = tuple((key, r.number(table, key, where, positive=key == "time_limit")) for key in sorted(table))
    for key, number in out:
        if number < 0:
            raise r.fail((*where, key), f"must not be negative, got {number:g}")
    return out


def _targets(r: _Reader, value: Any) -> tuple[GroundTarget, ...]:
    if value == "meadowbrook":
        from .meadowbrook import TARGET_SITES

        return TARGET_SITES
    if not isinstance(value, (list, tuple)):
        raise r.fail(("targets",), 'must be "meadowbrook" or [[targets]] tables')
    out = []
    for k, item in enumerate(value):
        w = ("targets", k)
        t = r.table(item, w, _TARGET_KEYS)
        nums = {}
        for key in ("x", "y", "width_m", "length_m", "height_m"):
            nums[key] = r.number(t, key, w, positive=key not in ("x", "y"))
            if nums[key] is None:
                raise r.fail((*w, key), "is required")
        out.append(r.build(w, GroundTarget, name=r.string(t, "name", w, ...),
                                kind=r.string(t, "kind", w, "person", choices=("person", "object")),
                                occlusion=r.string(t, "occlusion", w, "none", choices=("none", "partial", "heavy")),
                                description=t.get("description", "") if isinstance(t.get("description", ""), str)
                                else "", **nums))
    return tuple(out)


def load_scenario(path: Path | str) -> Scenario:
    """Read a TOML scenario file (ScenarioFileError naming line and field)."""
    path = Path(path)
    try:
        text = read_text_bounded(path, max_bytes=MAX_SCENARIO_BYTES, what="scenario file")
    except OSError as exc:
        raise ScenarioFileError(path, None, "(file)", f"cannot read: {exc.strerror or exc}") from None
    except JsonTextError as exc:  # too large, not UTF-8, a directory
        raise ScenarioFileError(path, None, "(file)", str(exc)) from None
    return loads_scenario(text, path)
