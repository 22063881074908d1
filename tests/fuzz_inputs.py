"""Seeded fuzz cases for every kind of input `flighttest` takes (issue 11, item 6).

A case is a command line plus the files it reads, made from one integer seed by
mutating a known-good input: a map JSON, `plan` options, a .plan or .waypoints
mission, `fly` options, a scenario TOML, an MCAP recording, a LAS point cloud.
`expect_refusal` marks cases whose input is certainly bad (NaN, a truncated file,
latitude 95, ...): exit 0 for one of those is a wrong success (for a mission: an
impossible mission flown). Every case, good or bad, must end in an exit code of the
contract (0, 1, 2; never 3) with no traceback on the terminal.

Used by tests/test_fuzz.py (hypothesis drives the seeds, in-process) and
bench/fuzz.py (hundreds of seeds per kind, as real processes, printed as a table).
"""
from __future__ import annotations

import copy
import json
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
REFERENCE_MCAP = REPO / "tests" / "data" / "reference" / "px4" / "land-vwsgaplus.mcap"
PLAN_ARGS = ["--algorithm", "vwsga+", "--alpha", "46", "--z-min", "10", "--z-max", "40"]
FLY_ARGS = ["--speedup", "40"]

# Values that replace a field: each either certainly bad for a number field (True)
# or possibly fine somewhere (False).
NUMBER_POISON: tuple[tuple[str, bool], ...] = (
    ("NaN", True), ("Infinity", True), ("-Infinity", True), ("1" + "0" * 400, True),
    ("null", True), ('"12"', True), ("true", True), ("[]", True), ("{}", True),
    ("1e308", True), ("-1e308", True), ("1e9", False), ("-5", False), ("0", False),
    ("-0.0", False), ("1e-9", False), ("95", False), ("-91", False), ("200", False),
)


@dataclass(frozen=True)
class Case:
    """One fuzz input: `files` (name -> bytes) are written into a fresh folder, and
    `argv` (with {dir} standing for that folder) is run there."""

    kind: str
    seed: int
    argv: tuple[str, ...]
    files: dict[str, bytes] = field(default_factory=dict)
    expect_refusal: bool = False
    what: str = ""

    def command(self, folder: Path) -> list[str]:
        return [a.replace("{dir}", str(folder)) for a in self.argv]

    def write(self, folder: Path) -> None:
        for name, data in self.files.items():
            (folder / name).write_bytes(data)


# ----------------------------------------------------------------------------- seeds

def good_map_text() -> str:
    from planner.maps.generators import monte_carlo_map
    from planner.maps.mapfile import dumps_map
    return dumps_map(monte_carlo_map(3))


def good_mission_texts() -> tuple[str, str]:
    """A tiny flyable mission (two waypoints near home) as .plan and WPL text."""
    import tempfile

    from flight_fixtures import local_mission
    from planner.geometry.proxy import GeoOrigin
    from planner.mission.missionfile import plan_document, write_wpl

    mission = local_mission(GeoOrigin(47.4815, -121.8253, 130.0), [(15.0, 0.0, 12.0), (15.0, 15.0, 12.0)],
                            name="fuzz", takeoff_alt_agl=12.0, cruise_speed_ms=8.0)
    with tempfile.TemporaryDirectory() as folder:
        write_wpl(mission, Path(folder) / "m.waypoints")
        wpl = (Path(folder) / "m.waypoints").read_text()
    return json.dumps(plan_document(mission), indent=1), wpl


GOOD_SCENARIO = """\
name = "fuzz"
description = "one lawnmower flight on a small generated map"
trials = 1
launch = [0.0, 0.0]

[map]
source = "montecarlo"
seed = 4

[sitl]
backend = "embedded"
speedup = 40
vehicle = "mavic2-ea"
wind = { speed_ms = 2, direction_deg = 270 }

[criteria]
completed = true

[[flights]]
label = "lawn"
algorithm = "lawn30"
camera = "none"
alpha_deg = 85
z_min = 35
z_max = 40
cruise_speed_ms = 12
"""


# ----------------------------------------------------------------------------- mutations

def _paths(doc, prefix=()):
    """Every (path, value) in a JSON document, containers included."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _set(doc, path, value):
    target = doc
    for p in path[:-1]:
        target = target[p]
    target[path[-1]] = value


_MARK = "@@POISON@@"


def mutate_json(text: str, rng: random.Random) -> tuple[bytes, bool, str]:
    """A mutated JSON document: (bytes, certainly invalid for a number field?, what)."""
    choice = rng.random()
    if choice < 0.12:  # damage the text itself
        return _damage_text(text.encode(), rng)
    doc = json.loads(text)
    paths = [(p, v) for p, v in _paths(doc) if p]
    path, value = rng.choice(paths)
    if choice < 0.22 and isinstance(_parent(doc, path), dict):
        _delete(doc, path)
        return json.dumps(doc).encode(), False, f"delete {_name(path)}"
    if choice < 0.28:
        _set(doc, path, json.loads("[" * 200 + "]" * 200))
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool) and "meta" not in path
        return json.dumps(doc).encode(), numeric, f"nest {_name(path)}"
    if choice < 0.32 and isinstance(value, list):
        _set(doc, path, value * rng.choice((50, 2000)))
        return json.dumps(doc).encode(), False, f"repeat {_name(path)}"
    poison, bad = rng.choice(NUMBER_POISON)
    _set(doc, path, _MARK)
    # Every number of our formats is checked, except free-form provenance (`meta`).
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool) and "meta" not in path
    return (json.dumps(doc).replace(f'"{_MARK}"', poison).encode(), bad and numeric,
            f"{_name(path)} = {poison[:20]}")


def _damage_text(data: bytes, rng: random.Random) -> tuple[bytes, bool, str]:
    how = rng.choice(("truncate", "flip", "utf8", "empty", "deep"))
    if how == "truncate":
        cut = rng.randrange(0, max(1, len(data.rstrip()) - 1))
        return data[:cut], True, f"truncated at {cut}"
    if how == "flip":
        i = rng.randrange(len(data))
        return data[:i] + bytes([data[i] ^ (1 << rng.randrange(8))]) + data[i + 1:], False, f"byte {i} flipped"
    if how == "utf8":
        i = rng.randrange(len(data))
        return data[:i] + b"\xff\xfe" + data[i:], True, "non-UTF-8 bytes"
    if how == "empty":
        return b"", True, "empty file"
    depth = rng.choice((100, 1500, 100_000))
    return b"[" * depth + b"]" * depth, True, f"nested {depth} deep"


def _parent(doc, path):
    for p in path[:-1]:
        doc = doc[p]
    return doc


def _delete(doc, path):
    del _parent(doc, path)[path[-1]]


def _name(path) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


# ----------------------------------------------------------------------------- kinds

def map_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    data, bad, what = mutate_json(seeds["map"], rng)
    return Case("map", seed, ("plan", "{dir}/map.json", *PLAN_ARGS, "--out", "{dir}/m.plan"),
                {"map.json": data}, bad, what)


# option -> (values tried, the certainly bad ones among them)
_PLAN_OPTIONS = {
    "--alpha": (("46", "0", "180", "-5", "nan", "inf", "1e308", "179.99", "x"), {"0", "180", "-5", "nan", "inf",
                                                                                "1e308", "x"}),
    "--z-min": (("10", "-5", "0", "nan", "inf", "1e9", "-1e308"), {"-5", "nan", "inf", "1e9", "-1e308"}),
    "--z-max": (("40", "5", "nan", "inf", "1e9", "200"), {"nan", "inf"}),
    "--z-sm": (("0.5", "-1", "nan", "1e9"), {"-1", "nan"}),
    "--epsilon": (("0", "-1", "nan", "inf", "1e9"), {"-1", "nan", "inf", "1e9"}),
    "--ceiling": (("122", "0", "-1", "nan", "inf", "5"), {"0", "-1", "nan", "5"}),
    "--launch": (("0,0", "1e308,1e308", "1e9,1e9", "nan,0", "5", "a,b", "-5,3", "20,20", "inf,0"),
                 {"1e308,1e308", "1e9,1e9", "nan,0", "5", "a,b", "inf,0"}),
    "--speed": (("5", "0", "-1", "nan", "inf", "1e9", "1e-9"), {"0", "-1", "nan", "inf", "1e9", "1e-9"}),
    "--overlap": (("0.3", "1", "-0.1", "nan", "0.999999"), {"1", "-0.1", "nan"}),
    "--transect-angle": (("0", "nan", "inf", "1e308", "-720"), {"nan", "inf", "1e308"}),
    "--solver": (("ils", "fast-tsp", "2-opt", "z3"), {"z3"}),
    "--generate": (("montecarlo:1", "voronoi:2", "montecarlo:-1", "montecarlo:1e9", "x:1", "montecarlo:99999999999"),
                   {"montecarlo:1e9", "x:1"}),
    "--out": (("{dir}/m.plan", "{dir}", "/dev/full", "{dir}/no/such/dir/m.plan", "/proc/m.plan"),
              {"{dir}", "/dev/full", "/proc/m.plan"}),
}


def plan_options_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    options = {"--generate": "montecarlo:1", "--algorithm": rng.choice(("vwsga", "vwsga+", "lawn30")),
               "--alpha": "46", "--z-min": "10", "--z-max": "40", "--out": "{dir}/m.plan"}
    changed = rng.sample(sorted(_PLAN_OPTIONS), k=rng.choice((1, 1, 2, 3)))
    for name in changed:
        options[name] = rng.choice(_PLAN_OPTIONS[name][0])
    if options["--algorithm"] != "lawn30":
        options.pop("--overlap", None)
        options.pop("--transect-angle", None)
    argv = ["plan"] + [f"{k}={v}" for k, v in options.items()]
    bad = any(options.get(n) in _PLAN_OPTIONS[n][1] for n in changed)
    return Case("plan options", seed, tuple(argv), {}, bad, " ".join(f"{n}={options.get(n)}" for n in changed))


# Mission mutations by (command, param index): a value that no flyable mission holds.
_NAV = {16, 21, 22}
_MISSION_POISON = ("NaN", "null", "95", "-91", "200", "1e6", "-5", "-1", "0", "1e-9", "1e308", "1" + "0" * 400)


def _mission_value_bad(command: int, index: int, value: str) -> bool:
    """Certainly unflyable: a non-finite or out-of-range position or altitude, a negative
    hold or radius, a speed <= 0."""
    if value in ("NaN", "1e308", "1" + "0" * 400):
        return index in (4, 5, 6) and command in _NAV or (command == 178 and index == 1)
    number = float(value) if value != "null" else None
    if command in _NAV:
        if index == 4:
            return number is None or abs(number) > 90
        if index == 5:
            return number is None or abs(number) > 180
        if index == 6:
            return number is None or number > 1e5
        if command == 16 and index in (0, 1):
            return number is not None and number < 0
    if command == 178 and index == 1:
        return number is None or number <= 0
    return False


def mission_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    plan_text, wpl = seeds["mission"]
    if rng.random() < 0.3:  # a WPL file
        lines = wpl.splitlines()
        k = rng.randrange(1, len(lines))
        fields = lines[k].split("\t")
        how = rng.random()
        if how < 0.15:
            data, bad, what = _damage_text(wpl.encode(), rng)
            bad = bad and what != "empty file" or what == "empty file"
        elif how < 0.25:
            lines = [lines[0]] + [lines[1]] * 10_001
            data, bad, what = "\n".join(lines).encode(), True, "10,001 items"
        else:
            index = rng.randrange(7)
            value = rng.choice(("nan", "95", "-91", "200", "1e6", "-5", "0", "1e308", "x"))
            fields[4 + index] = value
            lines[k] = "\t".join(fields)
            data = "\n".join(lines).encode()
            command = int(fields[3])
            norm = {"nan": "NaN", "x": "NaN"}.get(value, value)
            bad = k > 1 and (_mission_value_bad(command, index, norm) or value == "x")
            what = f"line {k + 1} param{index + 1} = {value}"
        return Case("mission", seed, ("fly", "{dir}/m.waypoints", *FLY_ARGS, "--out", "{dir}/f.mcap"),
                    {"m.waypoints": data}, bad, what)
    doc = json.loads(plan_text)
    items = doc["mission"]["items"]
    how = rng.random()
    if how < 0.15:
        data, bad, what = _damage_text(plan_text.encode(), rng)
    elif how < 0.22:
        doc["mission"]["items"] = items + [copy.deepcopy(items[-2])] * 10_000
        data, bad, what = json.dumps(doc).encode(), True, "10,000 more items"
    elif how < 0.3:
        k = rng.randrange(len(items))
        items[k]["command"] = rng.choice((0, 31000, 2**31, -1, 183))
        data, bad, what = json.dumps(doc).encode(), False, f"items[{k}].command = {items[k]['command']}"
    else:
        k = rng.randrange(len(items))
        index = rng.randrange(7)
        value = rng.choice(_MISSION_POISON)
        items[k]["params"][index] = _MARK
        data = json.dumps(doc).replace(f'"{_MARK}"', value).encode()
        bad = _mission_value_bad(items[k]["command"], index, value)
        what = f"items[{k}] (command {items[k]['command']}) params[{index}] = {value[:12]}"
    return Case("mission", seed, ("fly", "{dir}/m.plan", *FLY_ARGS, "--out", "{dir}/f.mcap"),
                {"m.plan": data}, bad, what)


# option -> (values tried, the certainly bad ones among them: refused before flying)
_FLY_OPTIONS = {
    "--speedup": (("40", "inf", "nan", "0", "-1", "1e-6", "1e9", "5000"), {"inf", "nan", "0", "-1", "1e-6", "1e9",
                                                                          "5000"}),
    "--vehicle": (("mavic2-ea", "generic-quad", "nope", ""), {"nope", ""}),
    "--wind": (("3@270", "1e9@270", "nan@0", "-1@0", "3@nan", "x", "3@270~1e9", "59@90"),
               {"1e9@270", "nan@0", "-1@0", "3@nan", "x", "3@270~1e9"}),
    "--fault": (("battery_low@5:value=20", "nope@1", "battery_low@-1", "gps_loss@1e308", "battery_low@5:value=500",
                 "link_loss@2:duration=1e-9", "motor_failure@x"),
                {"nope@1", "battery_low@-1", "gps_loss@1e308", "battery_low@5:value=500", "motor_failure@x"}),
    "--out": (("{dir}/f.mcap", "{dir}", "/dev/full", "/proc/x/f.mcap"), {"{dir}", "/dev/full", "/proc/x/f.mcap"}),
    "--max-distance": (("1000", "0", "-1", "nan", "inf", "1"), {"0", "-1", "nan", "inf", "1"}),
    "--autopilot": (("px4", "ardupilot", "inav"), {"inav"}),
    "--instance": (("0", "-1", "100000", "x"), {"-1", "100000", "x"}),
    "--map": (("{dir}/nothing.json", "{dir}/m.plan"), {"{dir}/nothing.json", "{dir}/m.plan"}),
    "--sitl": (("embedded", "udpin://nonsense", "bogus://x", "tcpout://127.0.0.1:1"),
               {"udpin://nonsense", "bogus://x", "tcpout://127.0.0.1:1"}),
}


def fly_options_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    options = {"--speedup": "40", "--out": "{dir}/f.mcap"}
    changed = rng.sample(sorted(_FLY_OPTIONS), k=rng.choice((1, 1, 2)))
    for name in changed:
        options[name] = rng.choice(_FLY_OPTIONS[name][0])
    bad = any(options[n] in _FLY_OPTIONS[n][1] for n in changed)
    argv = ["fly", "{dir}/m.plan"] + [f"{k}={v}" for k, v in options.items()]
    return Case("fly options", seed, tuple(argv), {"m.plan": seeds["mission"][0].encode()}, bad,
                " ".join(f"{n}={options[n]}" for n in changed))


_TOML_POISON = ("nan", "inf", "-inf", "-5", "0", "1e308", "1_000_000_000_000", '"x"', "true", "[]", "{}",
                "180", "1e-9", "-1e9")


def scenario_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    lines = GOOD_SCENARIO.splitlines()
    how = rng.random()
    if how < 0.15:
        data, bad, what = _damage_text(GOOD_SCENARIO.encode(), rng)
        bad = what in ("empty file",) or what.startswith("non-UTF-8") or what.startswith("nested")
    elif how < 0.25:
        k = rng.randrange(len(lines))
        what = f"line {k + 1} deleted"
        bad = lines[k].startswith(("name", "[[flights]]", "source", "label", "algorithm"))
        data = "\n".join(lines[:k] + lines[k + 1:]).encode()
    elif how < 0.32:
        extra = rng.choice(('map = { source = "file", path = "nowhere.json" }', 'unknown_key = 1',
                            '[sitl.extra]', 'trials = 1000000000000', 'vehicle = "x-wing"',
                            '[map]\nsource = "file"\npath = "broken.json"'))
        data, bad, what = (GOOD_SCENARIO + extra + "\n").encode(), True, f"added {extra!r}"
    else:
        keyed = [k for k, line in enumerate(lines) if " = " in line and not line.startswith(("name", "description"))]
        k = rng.choice(keyed)
        key = lines[k].split(" = ")[0]
        value = rng.choice(_TOML_POISON)
        lines[k] = f"{key} = {value}"
        data = "\n".join(lines).encode()
        what = f"{key} = {value}"
        bad = value in ("nan", "inf", "-inf", "1e308", "1_000_000_000_000", "[]", "{}", "-1e9") or (
            value in ("-5", "0", "180", "1e-9", "true", '"x"') and key not in ("seed", "direction_deg", "label",
                                                                                  "completed"))
    return Case("scenario", seed, ("run", "{dir}/s.toml", "--out", "{dir}/runs"),
                {"s.toml": data, "broken.json": b"{"}, bad, what)


def _flip_or_cut(data: bytes, rng: random.Random, *, flips: int, flip_share: float):
    """(data with up to `flips` bits flipped, or cut short; what was done; where it was
    cut, None for flips)."""
    if rng.random() < flip_share:
        n = rng.randrange(1, flips)
        for _ in range(n):
            i = rng.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ (1 << rng.randrange(8))]) + data[i + 1:]
        return data, f"{n} byte(s) flipped", None
    cut = rng.randrange(0, len(data))
    return data[:cut], f"truncated at {cut}", cut


def mcap_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    data = seeds["mcap"]
    how = rng.random()
    if how < 0.45:  # a damaged file of ours: bad only when not even the magic is left
        data, what, cut = _flip_or_cut(data, rng, flips=8, flip_share=0.55)
        bad = cut is not None and cut < 8
    elif how < 0.6:
        data, what, bad = data[:rng.choice((0, 8, 30, 40))], "header only", True
    elif how < 0.8:
        data, what, bad = _foreign_mcap(rng), "foreign MCAP", True
    else:
        data, what, bad = _odd_fields_mcap(rng), "our topics, other fields", True
    command = ("report", "{dir}/f.mcap", "--out", "{dir}/report") if rng.random() < 0.7 else (
        "review", "{dir}/f.mcap", "--save", "{dir}/f.rrd")
    return Case("mcap", seed, command, {"f.mcap": data}, bad, what)


def _write_mcap(messages: list[tuple[str, dict | bytes]]) -> bytes:
    import io

    from mcap.writer import Writer
    buffer = io.BytesIO()
    w = Writer(buffer)
    w.start(profile="", library="fuzz")
    sid = w.register_schema("x", "jsonschema", b"{}")
    channels: dict[str, int] = {}
    for k, (topic, payload) in enumerate(messages):
        if topic not in channels:
            channels[topic] = w.register_channel(topic, "json", sid)
        data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
        w.add_message(channels[topic], log_time=k * 10**8, publish_time=k * 10**8, data=data)
    w.finish()
    return buffer.getvalue()


def _foreign_mcap(rng: random.Random) -> bytes:
    topic = rng.choice(("/camera/image", "/tf", "/imu"))
    return _write_mcap([(topic, {"x": k}) for k in range(rng.randrange(0, 20))])


def _odd_fields_mcap(rng: random.Random) -> bytes:
    topics = ("/vehicle/global_position", "/vehicle/battery", "/vehicle/state", "/vehicle/attitude")
    odd = ({"lat": 1}, {"t": "x"}, {"lat_deg": "47", "lon_deg": None}, [], "text", {"t": 1e308}, b"\xff\xfe")
    return _write_mcap([(rng.choice(topics), rng.choice(odd)) for _ in range(rng.randrange(1, 30))])


def lidar_case(seed: int, seeds: dict) -> Case:
    rng = random.Random(seed)
    data = seeds["las"]
    how = rng.random()
    if how < 0.75:  # bad when the LAS public header itself (227 bytes) is cut
        data, what, cut = _flip_or_cut(data, rng, flips=20, flip_share=0.67)
        bad = cut is not None and cut < 227
    elif how < 0.85:
        data, what, bad = b"", "empty", True
    else:
        data, what, bad = b"LASF" + bytes(rng.randrange(256) for _ in range(400)), "random header", True
    return Case("las", seed, ("proxy", "{dir}/c.las", "--out", "{dir}/m.json", "--origin", "47.48,-121.82"),
                {"c.las": data}, bad, what)


KINDS: dict[str, Callable[[int, dict], Case]] = {
    "map": map_case, "plan options": plan_options_case, "mission": mission_case,
    "fly options": fly_options_case, "scenario": scenario_case, "mcap": mcap_case, "las": lidar_case,
}


def seeds(las_path: Path) -> dict:
    """The good inputs every mutation starts from; `las_path` a small LAS cloud."""
    return {"map": good_map_text(), "mission": good_mission_texts(), "mcap": REFERENCE_MCAP.read_bytes(),
            "las": las_path.read_bytes()}


def small_las(path: Path) -> Path:
    """A 20 x 20 m synthetic forest plot with two trees, classified."""
    import laspy
    import numpy as np

    rng = np.random.default_rng(0)
    n = 6000
    x, y = rng.uniform(0, 20, n), rng.uniform(0, 20, n)
    h = np.zeros(n)
    for tx, ty, height in ((6.0, 6.0, 12.0), (14.0, 13.0, 9.0)):
        r = np.hypot(x - tx, y - ty) / 2.5
        h = np.where(r < 1, np.maximum(h, height * (1 - 0.5 * r)), h)
    ground = rng.random(n) < 0.2
    h = np.where(ground, 0.0, h)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = [0.01, 0.01, 0.01]
    header.offsets = [500_000.0, 5_200_000.0, 0.0]
    las = laspy.LasData(header)
    las.x, las.y, las.z = 500_000.0 + x, 5_200_000.0 + y, 300.0 + h
    las.classification = np.where(h < 0.3, 2, 5).astype(np.uint8)
    las.write(path)
    return path


# ----------------------------------------------------------------------------- running

@dataclass(frozen=True)
class Result:
    case: Case
    code: int | None          # None: it did not end within the time allowed
    stderr: str

    @property
    def traceback(self) -> bool:
        """A crash the user sees: a Python traceback, or the contract's exit 3."""
        return self.code == 3 or "Traceback (most recent call last)" in self.stderr

    @property
    def wrong_success(self) -> bool:
        """Certainly bad input accepted: exit 0 (for a mission: anything but the
        refusal, exit 2, since exit 1 means the impossible mission was flown)."""
        if not self.case.expect_refusal or self.code is None:
            return False
        return self.code != 2 if self.case.kind == "mission" else self.code == 0

    @property
    def clean(self) -> bool:
        return self.code in (0, 1, 2) and not self.traceback and not self.wrong_success


def run_in_process(case: Case, folder: Path) -> Result:
    """Run the case through the console script's main() in this process."""
    import contextlib
    import io

    from flighttest.cli import main

    case.write(folder)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(case.command(folder))
        except SystemExit as exc:  # argparse refusing an option
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException:  # noqa: BLE001 - anything escaping main() is what we look for
            import traceback
            err.write(traceback.format_exc())
            code = 3
    return Result(case, code, err.getvalue())


def run_as_process(case: Case, folder: Path, *, timeout_s: float = 600.0) -> Result:
    """Run the case as a real `flighttest` process."""
    import subprocess
    import sys

    case.write(folder)
    try:
        done = subprocess.run([sys.executable, "-m", "flighttest.cli", *case.command(folder)], cwd=folder,
                              capture_output=True, text=True, timeout=timeout_s, errors="replace")
    except subprocess.TimeoutExpired as exc:
        return Result(case, None, (exc.stderr or b"").decode(errors="replace") if isinstance(exc.stderr, bytes)
                      else exc.stderr or "")
    return Result(case, done.returncode, done.stderr)
