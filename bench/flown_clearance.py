"""Does the planned clearance survive the flight? Plans missions on Sec. 4.2 Monte Carlo
maps with each algorithm, flies every one on the embedded SITL with the map's trees
solid and the geofence uploaded (through real MAVSDK, as `flighttest fly --map` does),
and prints per flight the planned minimum clearance (planner.geometry.clearance on the planned
path), the flown one (logs.clearance on the recorded track), their difference (how far
the autopilot's corner-cutting and overshoot ate into the margin), and any collision
or fence breach — then the worst case per algorithm.

    .venv/bin/python bench/flown_clearance.py                 # seeds 1-5, four algorithms, 30x
    .venv/bin/python bench/flown_clearance.py --seeds 1-2 --quick
"""
from __future__ import annotations

import argparse
import asyncio
import math
import sys
import tempfile
import time
from pathlib import Path

from flighttest.backends import sitl
from flighttest.flight import fly_mission
from logs.clearance import track_clearance
from logs.flightlog import read_flight
from planner.constraints import Constraints
from planner.geometry.proxy import ProxyError
from planner.maps.generators import CLEAR_LAUNCH_XY, monte_carlo_map
from planner.maps.mapfile import save_map
from planner.pipeline import plan_mission

ALGORITHMS = ("vwsga", "vwsga+", "vwsga-capped", "lawn70")
# Sec. 4.2's window over trees of up to 25 m; the clearance is the planner's default.
CONSTRAINTS = Constraints(alpha_deg=60.0, z_min=25.0, z_max=40.0)


def seeds(text: str) -> list[int]:
    low, _, high = text.partition("-")
    return list(range(int(low), int(high or low) + 1))


async def fly_one(proxy, algorithm: str, folder: Path, speedup: float) -> dict:
    planned = plan_mission(proxy, CONSTRAINTS, algorithm, launch_xy=CLEAR_LAUNCH_XY)
    mission = planned.mission
    map_path = folder / f"{proxy.name}.map.json"
    save_map(proxy, map_path)
    out = folder / f"{proxy.name}-{algorithm}.mcap"
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=speedup, map_path=map_path) as url:
        result = await fly_mission(mission, url=url, out=out, speedup=speedup, trees=proxy,
                                   attachments={"map.json": map_path.read_bytes()},
                                   process_exit=url.process_exit)
    flown = track_clearance(read_flight(out), proxy)
    return {"map": proxy.name, "algorithm": algorithm, "waypoints": mission.n, "status": result.status,
            "planned_m": planned.clearance.min_m, "flown_m": flown.min_m if flown else math.nan,
            "inside_s": flown.inside_s if flown else math.nan, "reason": result.reason}


async def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-5", help="Monte Carlo seeds, e.g. 1-5")
    parser.add_argument("--speedup", type=float, default=30.0)
    parser.add_argument("--quick", action="store_true", help="seeds 1-2 only (make bench)")
    args = parser.parse_args(argv)
    chosen = seeds("1-2" if args.quick else args.seeds)
    rows, start = [], time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        for n, seed in enumerate(chosen):
            proxy = monte_carlo_map(seed)
            for algorithm in ALGORITHMS:
                try:
                    row = await fly_one(proxy, algorithm, Path(tmp), args.speedup)
                except ProxyError as exc:   # a plan the planner refuses (named): no flight
                    row = {"map": proxy.name, "algorithm": algorithm, "status": "refused", "reason": str(exc)}
                rows.append(row)
                print(f"[{len(rows)}/{len(chosen) * len(ALGORITHMS)}, {time.monotonic() - start:.0f} s] "
                      f"{row['map']} {algorithm}: {row['status']}", file=sys.stderr, flush=True)
    print(f"{'map':<16}{'algorithm':<14}{'wps':>5}{'planned m':>11}{'flown m':>9}{'lost m':>8}"
          f"{'inside s':>10}  status")
    for r in rows:
        if r["status"] == "refused":
            print(f"{r['map']:<16}{r['algorithm']:<14}{'':>43}  refused: {r['reason'][:60]}")
            continue
        print(f"{r['map']:<16}{r['algorithm']:<14}{r['waypoints']:>5}{r['planned_m']:>11.2f}{r['flown_m']:>9.2f}"
              f"{r['planned_m'] - r['flown_m']:>8.2f}{r['inside_s']:>10.1f}  {r['status']}"
              + (f" ({r['reason'][:70]})" if r["reason"] else ""))
    print(f"\nclearance margin planned: {CONSTRAINTS.clearance:g} m; worst per algorithm:")
    for algorithm in ALGORITHMS:
        flown = [r for r in rows if r["algorithm"] == algorithm and r["status"] != "refused"]
        if flown:
            worst = min(flown, key=lambda r: r["flown_m"])
            print(f"  {algorithm:<14} flown min {worst['flown_m']:.2f} m (planned {worst['planned_m']:.2f} m, "
                  f"{worst['map']}); collisions {sum(r['inside_s'] > 0 or 'collision' in r['reason'] for r in flown)}"
                  f", fence breaches {sum('geofence' in r['reason'] for r in flown)}, of {len(flown)}")
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
