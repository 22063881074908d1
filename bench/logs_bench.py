"""Benchmark of the logs package on a long synthetic flight at recorded rates.

A lawnmower over a 300 m x 300 m forest of 36 trees with 8 ground targets, flown for an
hour (`--quick`: ten minutes) with position, local position and attitude at 10 Hz and
battery at 1 Hz, written as a real MCAP file. Timed, in seconds and each as a ratio to
merely reading the file (read_flight): the pre-change reader (mcap's StreamReader and a
JSON decode and schema check per message, kept below as the reference), all metrics
plus the DRI table, and writing the Rerun recording; then the `flighttest report` and
`flighttest review --save` commands end to end (their own processes: imports included)
and `flighttest --help`. Figures, not assertions.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from flight_fixtures import MEADOWBROOK, path_flight, write_flight  # noqa: E402

from flighttest.schemas import TOPICS  # noqa: E402
from logs.dri import dri_table  # noqa: E402
from logs.flightlog import read_flight  # noqa: E402
from logs.metrics import flight_metrics  # noqa: E402
from logs.report import summarize  # noqa: E402
from logs.review import write_rerun  # noqa: E402
from logs.targets import Target, dumps_targets  # noqa: E402
from planner.geometry.proxy import Polyhedron, ProxyMap  # noqa: E402
from planner.maps.mapfile import dumps_map  # noqa: E402
from planner.vehicle.camera import CAMERAS  # noqa: E402


def forest() -> ProxyMap:
    def square(cx, cy, half, z):
        return np.array([[cx - half, cy - half, z], [cx + half, cy - half, z],
                         [cx + half, cy + half, z], [cx - half, cy + half, z]])

    rng = np.random.default_rng(7)
    trees = []
    for i, (cx, cy) in enumerate((x, y) for x in range(-125, 150, 50) for y in range(-125, 150, 50)):
        cx, cy = cx + rng.uniform(-5, 5), cy + rng.uniform(-5, 5)
        trees.append(Polyhedron(square(cx, cy, 6, 0), square(cx, cy, 2, rng.uniform(10, 25)), f"tree-{i}"))
    boundary = np.array([[-150, -150], [150, -150], [150, 150], [-150, 150]], dtype=float)
    return ProxyMap(boundary, tuple(trees), MEADOWBROOK, epsilon=0.5, name="bench forest")


def lawnmower_flight(duration_s: float):
    """Transects 15 m apart at 40 m, flown at the speed that fills `duration_s`."""
    pts = [(-150.0, -150.0, 0.0)]
    for i, y in enumerate(np.arange(-140, 141, 15)):
        xs = (-140, 140) if i % 2 == 0 else (140, -140)
        pts += [(xs[0], y, 40.0), (xs[1], y, 40.0)]
    pts.append((pts[-1][0], pts[-1][1], 0.0))
    length = np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1).sum()
    return path_flight(pts, length / (duration_s - 10.0))


# --- the pre-change reader, kept only to measure against -------------------------

_JSON_TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,),
               "object": (dict,), "array": (list,), "null": (type(None),)}


def _reference_conforms(payload: dict, schema: dict) -> bool:
    props = schema["properties"]
    if any(key not in payload for key in schema.get("required", ())):
        return False
    for key, value in payload.items():
        spec = props.get(key)
        if spec is None:
            continue
        if "enum" in spec:
            if value not in spec["enum"]:
                return False
            continue
        kinds = spec.get("type", ())
        kinds = (kinds,) if isinstance(kinds, str) else kinds
        allowed = tuple(t for k in kinds for t in _JSON_TYPES.get(k, ()))
        if not isinstance(value, allowed) or (isinstance(value, bool) and "boolean" not in kinds):
            return False
    return True


def _reference_column(values: list) -> np.ndarray:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return np.array([bool(v) for v in values], dtype=bool)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    return np.array(values, dtype=object)


def reference_read(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """Messages through mcap's StreamReader, one json.loads and schema check each, then
    columns per channel: what read_flight did before this reader."""
    topics: dict[int, str] = {}
    raw: dict[str, list[bytes]] = {}
    with open(path, "rb") as f:
        for record in StreamReader(f, record_size_limit=1 << 30).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                raw.setdefault(topics[record.channel_id], []).append(record.data)
    out = {}
    for topic, datas in raw.items():
        payloads = []
        for data in datas:
            p = json.loads(data)
            if isinstance(p.get("t"), (int, float)) and math.isfinite(p["t"]) and \
                    (topic not in TOPICS or _reference_conforms(p, TOPICS[topic])):
                payloads.append(p)
        keys = dict.fromkeys(k for p in payloads for k, v in p.items()
                             if v is None or isinstance(v, (bool, int, float, str)))
        out[topic] = {k: _reference_column([p.get(k) for p in payloads]) for k in keys}
    return out


def command_s(*argv: str) -> float:
    """Wall seconds of one `flighttest` command in its own process (imports included)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flighttest.cli", *argv], check=True, capture_output=True)
    return time.perf_counter() - t0


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a ten-minute flight instead of an hour")
    ap.add_argument("--camera", choices=sorted(CAMERAS), default="thermal")
    args = ap.parse_args()
    camera = CAMERAS[args.camera]
    duration = 600.0 if args.quick else 3600.0
    proxy = forest()
    rng = np.random.default_rng(3)
    targets = [Target(f"T{i}", float(x), float(y), 0.6, 1.8, kind="person")
               for i, (x, y) in enumerate(rng.uniform(-130, 130, size=(8, 2)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = write_flight(Path(tmp) / "bench.mcap", lawnmower_flight(duration),
                            camera=vars(camera), chunk_size=64 * 1024,
                            attachments={"map.json": dumps_map(proxy).encode(),
                                         "targets.json": dumps_targets(targets).encode()})
        size_mb = path.stat().st_size / 1e6
        read_flight(path)  # warm caches and the numba line-of-sight kernel's compile
        dri_table(read_flight(path), targets[:1], camera, proxy)
        log, t_read = timed(lambda: read_flight(path))
        _, t_reference = timed(lambda: reference_read(path))
        n = sum(len(c) for c in log.channels.values())
        (_, results), t_analyse = timed(lambda: (flight_metrics(log),
                                                 dri_table(log, targets, camera, proxy)))
        summary = summarize(path, log=log)
        _, t_rerun = timed(lambda: write_rerun([path], save=Path(tmp) / "bench.rrd", summaries=[summary]))
        rrd_mb = (Path(tmp) / "bench.rrd").stat().st_size / 1e6
        t_report = command_s("report", str(path), "--out", str(Path(tmp) / "report"))
        t_review = command_s("review", str(path), "--save", str(Path(tmp) / "cli.rrd"))
        t_help = min(command_s("--help") for _ in range(3))
    print(f"flight: {duration / 60:.0f} min, {n} messages, {size_mb:.1f} MB MCAP, "
          f"{len(proxy.polyhedra)} polyhedra, {len(targets)} targets, {camera.name} camera "
          f"({sum(r.dri_class != 'undetectable' for r in results)} detectable)")
    print(f"read MCAP (baseline)        {t_read:6.2f} s   1.00x")
    print(f"pre-change reader           {t_reference:6.2f} s   {t_reference / t_read:.2f}x read "
          f"(this reader is {t_reference / t_read:.1f}x faster; target >= 3x)")
    print(f"metrics + DRI table         {t_analyse:6.2f} s   {t_analyse / t_read:.2f}x read")
    print(f"write Rerun recording       {t_rerun:6.2f} s   {t_rerun / t_read:.2f}x read ({rrd_mb:.1f} MB .rrd)")
    print(f"flighttest report (process) {t_report:6.2f} s   {t_report / t_read:.2f}x read "
          f"(beyond reading: {t_report - t_read:.2f} s)")
    print(f"flighttest review --save    {t_review:6.2f} s   {t_review / t_read:.2f}x read "
          f"(beyond reading: {t_review - t_read:.2f} s)")
    print(f"flighttest --help           {t_help:6.2f} s   (target <= 0.5 s)")


if __name__ == "__main__":
    main()
