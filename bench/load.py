"""Load benchmark: N short embedded flights at once, through real MAVSDK, in one
harness process (as `flighttest run --jobs N` flies them), for N = 1, 2, 4, 8, 16.

Prints per N: how many flights completed, the largest hole in vehicle time on the
10 Hz channels of any recording (position, local position, attitude: the longest
interval between consecutive samples, measured from the MCAPs, not from the harness's
own events; the slower battery and simulator-truth streams are judged by the harness's
telemetry_gap events, which the table counts too), the recorded message rate (samples per wall
second, all flights), the real-time factor (vehicle s / wall s, mean over flights) and
its ratio to N = 1 (the baseline measured in this run), the kernel's UDP
receive-buffer drops during the run (/proc/net/snmp RcvbufErrors), and the CPU the
harness process and the simulator processes used (cores, i.e. CPU s per wall s).

    .venv/bin/python bench/load.py                    # N = 1, 2, 4, 8, 16 at 10x
    .venv/bin/python bench/load.py --n 1,8 --speedup 30
"""
from __future__ import annotations

import argparse
import asyncio
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from flight_fixtures import local_mission  # noqa: E402
from flighttest.backends import sitl  # noqa: E402
from flighttest.flight import fly_mission
from flighttest.recorder import read_recording
from scenarios.runner import provide_threads
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import Mission

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
FAST_CHANNELS = ("/vehicle/global_position", "/vehicle/local_position", "/vehicle/attitude")


def short_mission() -> Mission:
    """Two 120 m transects at 30 m: about two and a half minutes of vehicle time."""
    corners = [(0.0, 10.0), (0.0, 130.0), (30.0, 130.0), (30.0, 10.0)]
    return local_mission(ORIGIN, [[x, y, 30.0] for x, y in corners], name="bench-load", algorithm="lawn",
                         takeoff_alt_agl=30.0)


def udp_rcvbuf_errors() -> int:
    with open("/proc/net/snmp") as f:
        rows = [line.split() for line in f if line.startswith("Udp:")]
    return int(rows[1][rows[0].index("RcvbufErrors")])


def cpu_s(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def max_gap_s(path: Path) -> float:
    """The longest interval between consecutive samples of any 10 Hz channel."""
    recording = read_recording(path)
    gaps = [np.diff(np.array(recording.log_times_ns[topic]) / 1e9).max(initial=0.0)
            for topic in FAST_CHANNELS if len(recording.log_times_ns.get(topic, ())) > 1]
    return float(max(gaps, default=float("nan")))


async def fly_one(mission: Mission, speedup: float, out: Path):
    home = (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.ground_amsl_m)
    async with sitl("embedded", home=home, speedup=speedup, log_path=out.with_suffix(".sim.log")) as url:
        return await fly_mission(mission, url=url, out=out, speedup=speedup, process_exit=url.process_exit)


async def fly_many(n: int, speedup: float, folder: Path) -> dict:
    mission = short_mission()
    provide_threads(n)   # as `flighttest run` does for its concurrent flights
    drops = udp_rcvbuf_errors()
    harness_cpu, sims_cpu = cpu_s(resource.RUSAGE_SELF), cpu_s(resource.RUSAGE_CHILDREN)
    wall = time.monotonic()
    results = await asyncio.gather(*(fly_one(mission, speedup, folder / f"n{n}-{i}.mcap") for i in range(n)))
    wall = time.monotonic() - wall
    harness_cpu = cpu_s(resource.RUSAGE_SELF) - harness_cpu
    sims_cpu = cpu_s(resource.RUSAGE_CHILDREN) - sims_cpu   # the simulators, once they have ended
    recordings = [read_recording(r.mcap_path) for r in results]
    samples = sum(len(times) for rec in recordings for times in rec.log_times_ns.values())
    events = [e for rec in recordings for e in rec.topic("/flight/event")]
    return {
        "n": n, "completed": sum(r.status == "completed" for r in results),
        "statuses": sorted({r.status for r in results}),
        "max_gap_s": max(max_gap_s(r.mcap_path) for r in results),
        "gap_events": sum(e["event"] == "telemetry_gap" for e in events),
        "rate": samples / wall,
        "rtf": float(np.mean([r.vehicle_time_s / r.wall_time_s for r in results])),
        "drops": udp_rcvbuf_errors() - drops,
        "harness_cpu": harness_cpu / wall, "sims_cpu": sims_cpu / wall,
        "reasons": sorted({r.reason[:120] for r in results if r.status != "completed"}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", default="1,2,4,8,16", help="comma-separated flight counts")
    parser.add_argument("--quick", action="store_true", help="N = 1, 4, 8 only")
    parser.add_argument("--speedup", type=float, default=10.0, help="speed-up of every flight (default 10)")
    args = parser.parse_args()
    counts = [1, 4, 8] if args.quick else [int(n) for n in args.n.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            row = asyncio.run(fly_many(n, args.speedup, Path(tmp)))
            rows.append(row)
            print(f"  N={n}: {row['completed']}/{n} completed {row['statuses']}, max gap {row['max_gap_s']:.2f} s"
                  + "".join(f"\n      {why}" for why in row["reasons"]), flush=True)
    base = rows[0]["rtf"]
    print(f"\nspeed-up {args.speedup:g}x, {len(counts)} runs; RTF ratio against N={rows[0]['n']}")
    print(" N  completed  max gap (s)  gap events  rate (msg/s)    RTF  RTF/base  UDP drops  CPU harness  CPU sims")
    for r in rows:
        print(f"{r['n']:>2}  {r['completed']:>5}/{r['n']:<3}  {r['max_gap_s']:>11.2f}  {r['gap_events']:>10}  "
              f"{r['rate']:>12.0f}  {r['rtf']:>5.1f}  {r['rtf'] / base:>8.2f}  {r['drops']:>9}  "
              f"{r['harness_cpu']:>11.2f}  {r['sims_cpu']:>8.2f}")


if __name__ == "__main__":
    main()
