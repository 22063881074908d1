"""Flight-harness benchmark: a long lawnmower mission on the embedded SITL through
real MAVSDK, at a few speed-ups.

Prints per speed-up: the real-time factor (vehicle time / wall time) and how much of
the requested speed-up it achieves, the wall time relative to the slowest run (the
baseline measured in this run), recorded rates (Hz of vehicle time per channel), and
the MCAP size per flight-minute.

    .venv/bin/python bench/flight_rtf.py            # ~3 km mission at 10x, 30x, 60x
    .venv/bin/python bench/flight_rtf.py --quick    # ~0.7 km mission at 10x, 30x
"""
from __future__ import annotations

import argparse
import asyncio
import tempfile
from pathlib import Path

import numpy as np

from flighttest.backends import sitl
from flighttest.flight import fly_mission
from flighttest.progress import mmss
from flighttest.recorder import read_recording
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import Mission, Waypoint

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


def lawnmower(length_m: float, transects: int, spacing_m: float, altitude_m: float) -> Mission:
    """Back-and-forth transects north of the launch point (LAWN-style coverage)."""
    corners = []
    for i in range(transects):
        x = i * spacing_m
        ends = [(x, 10.0), (x, 10.0 + length_m)]
        corners += ends if i % 2 == 0 else ends[::-1]
    enu = np.array([[x, y, altitude_m] for x, y in corners])
    lla = enu_to_geodetic(ORIGIN, enu)
    waypoints = tuple(Waypoint(x=e[0], y=e[1], z=e[2], lat_deg=g[0], lon_deg=g[1],
                               alt_amsl_m=g[2], acceptance_m=2.0) for e, g in zip(enu, lla))
    return Mission(name="bench-lawnmower", algorithm="lawn", launch_lat_deg=ORIGIN.lat_deg,
                   launch_lon_deg=ORIGIN.lon_deg, launch_amsl_m=ORIGIN.ground_amsl_m,
                   takeoff_alt_agl=altitude_m, waypoints=waypoints, cruise_speed_ms=5.0)


async def fly_once(mission: Mission, speedup: float, out: Path):
    home = (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.ground_amsl_m)
    async with sitl("embedded", home=home, speedup=speedup) as url:
        return await fly_mission(mission, url=url, out=out, speedup=speedup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short mission, two speed-ups")
    args = parser.parse_args()
    mission = lawnmower(150.0, 4, 30.0, 30.0) if args.quick else lawnmower(300.0, 9, 35.0, 30.0)
    speedups = (10.0, 30.0) if args.quick else (10.0, 30.0, 60.0)
    print(f"mission: {mission.n} waypoints, {'quick' if args.quick else 'full'} run")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for speedup in speedups:
            out = Path(tmp) / f"rtf-{speedup:g}.mcap"
            result = asyncio.run(fly_once(mission, speedup, out))
            recording = read_recording(out)
            rates = {}
            for topic, times in recording.log_times_ns.items():
                span = (times[-1] - times[0]) / 1e9 if len(times) > 1 else 0.0
                rates[topic] = len(times) / span if span > 0 else 0.0
            size_per_min = out.stat().st_size / (result.vehicle_time_s / 60.0)
            rows.append((speedup, result, rates, size_per_min))
            print(f"  {speedup:>4g}x: {result.status}, vehicle {mmss(result.vehicle_time_s)}, "
                  f"wall {result.wall_time_s:.1f} s")
    baseline_wall = rows[0][1].wall_time_s
    print("\nspeedup  status     vehicle  RTF(veh/wall)  of requested  wall vs baseline  MCAP kB/flight-min")
    for speedup, result, _, size in rows:
        rtf = result.vehicle_time_s / result.wall_time_s
        print(f"{speedup:>6g}x  {result.status:<9}  {mmss(result.vehicle_time_s):>7}  {rtf:>13.1f}  "
              f"{rtf / speedup:>12.0%}  {result.wall_time_s / baseline_wall:>16.2f}  {size / 1024:>18.1f}")
    print("\nrecorded rates, Hz of vehicle time (per speed-up):")
    topics = sorted(rows[0][2])
    print(f"{'channel':<26}" + "".join(f"{s:>9g}x" for s, *_ in rows))
    for topic in topics:
        print(f"{topic:<26}" + "".join(f"{r.get(topic, 0.0):>10.2f}" for _, _, r, _ in rows))


if __name__ == "__main__":
    main()
