"""Rehearsal fidelity and simulator speed: every reference recording in
tests/data/reference/ (a real PX4 SIH SITL flying our missions) flown again on the
embedded simulator's matching profile. Prints, per reference, the candidate / reference
ratios of whole mission time, distance and each judged phase, and the real-time factor
the simulator achieved (vehicle s per wall s) at the requested speed-up, beside the
in-process baseline of the same mission measured in this run (no MAVLink, no MAVSDK).

    .venv/bin/python bench/fidelity.py [--quick] [--speedup 60] [--only NAME]
"""
from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from pathlib import Path

from flighttest.backends import sitl
from flighttest.adapter import PX4
from flighttest.flight import fly_mission
from flighttest.mission_items import mission_items
from flighttest.sim import SimConfig
from flighttest.sim.autopilot import MissionItem
from flighttest.sim.offline import fly_mission as fly_offline
from logs.fidelity import JUDGED_PHASES, WHOLE, compare
from logs.flightlog import read_flight
from logs.track import home_origin
from scenarios.fidelity import attached_mission

REFERENCE = Path(__file__).resolve().parent.parent / "tests" / "data" / "reference"
# Embedded profile and persona for each reference autopilot (as tests/test_fidelity_reference.py).
PROFILE = {"px4": "px4-sih-quadx", "ardupilot": "ardupilot-sitl-quad"}
QUICK = ("px4/dense-vwsgaplus", "px4/land-vwsgaplus", "ardupilot/dense-vwsgaplus")


def offline_rtf(profile: str, home, mission) -> float:
    """Vehicle seconds per CPU second of the same mission flown in-process (PX4's modes:
    the offline flight has no GUIDED takeoff, so it stands in for both personas)."""
    config = SimConfig(home_lat_deg=home[0], home_lon_deg=home[1], home_amsl_m=home[2], vehicle=profile)
    items = [MissionItem(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2, i.param3,
                         i.param4, i.x, i.y, i.z) for i in mission_items(mission, PX4).items]
    t0 = time.process_time()
    summary = fly_offline(config, tuple(items))
    return summary.duration_s / max(time.process_time() - t0, 1e-9)


async def fly(profile: str, autopilot: str, home, mission, out: Path, speedup: float):
    async with sitl("embedded", home=home, speedup=speedup, vehicle=profile, autopilot=autopilot) as url:
        wall0 = time.monotonic()
        result = await fly_mission(mission, url=url, out=out, speedup=speedup, process_exit=url.process_exit,
                                   metadata={"backend": "embedded", "vehicle_profile": profile})
        return result, time.monotonic() - wall0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    parser.add_argument("--speedup", type=float, default=60.0)
    parser.add_argument("--only", help="one reference, by file stem")
    args = parser.parse_args()
    recordings = sorted(p for d in PROFILE for p in (REFERENCE / d).glob("*.mcap"))
    if args.quick:
        recordings = [p for p in recordings if f"{p.parent.name}/{p.stem}" in QUICK]
    if args.only:
        recordings = [p for p in recordings if args.only in (p.stem, f"{p.parent.name}/{p.stem}")]
    phases = (WHOLE, *JUDGED_PHASES)
    print(f"{'reference':<28} {'whole':>6} {'dist':>6} " + " ".join(f"{p[:8]:>8}" for p in phases[1:])
          + f" {'vehicle s':>9} {'wall s':>7} {'RTF':>6} {'offline':>8} {'/RTF':>6}")
    worst = {}
    with tempfile.TemporaryDirectory() as tmp:
        for path in recordings:
            reference = read_flight(path)
            profile = PROFILE[path.parent.name]
            mission = attached_mission(reference, Path(tmp))
            origin = home_origin(reference)
            home = (origin.lat_deg, origin.lon_deg, origin.ground_amsl_m)
            out = Path(tmp) / f"{path.parent.name}-{path.stem}.mcap"
            result, wall = asyncio.run(fly(profile, path.parent.name, home, mission, out, args.speedup))
            report = compare(reference, read_flight(out))
            rows = {row.name: row for row in (*report.phases, *report.measures)}
            ratios = [rows[name].ratio if name in rows else None for name in (WHOLE, "distance", *phases[1:])]
            vehicle_s = result.vehicle_time_s or 0.0
            baseline = offline_rtf(profile, home, mission)
            cells = " ".join(f"{r:8.3f}" if r is not None else f"{'-':>8}" for r in ratios[2:])
            print(f"{path.parent.name + '/' + path.stem:<28} {ratios[0]:6.3f} {ratios[1]:6.3f} {cells} "
                  f"{vehicle_s:9.0f} {wall:7.1f} {vehicle_s / wall:6.1f} {baseline:8.0f} "
                  f"{baseline / (vehicle_s / wall):6.1f}"
                  + ("" if result.status == "completed" else f"  {result.status}: {result.reason}"))
            for name, r in zip((WHOLE, "distance", *phases[1:]), ratios):
                if r is not None:
                    worst[name] = max(worst.get(name, 0.0), abs(r - 1.0))
    print("worst |ratio - 1|: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in worst.items()))
    print("targets: whole mission 5 %, distance 2 %, phases 10 %; RTF >= 50 at a requested 60x")


if __name__ == "__main__":
    main()
