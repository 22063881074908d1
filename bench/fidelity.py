"""Rehearsal fidelity and simulator speed: every reference recording in
tests/data/reference/ (real PX4 SIH / ArduCopter SITLs flying our missions, one folder
per autopilot or version) flown again on the embedded simulator's matching profile with
the reference's own parameters (its autopilot.params, else the one beside it), as
`flighttest fidelity REF.mcap` does. Prints, per reference, the candidate / reference
ratios of whole mission time, distance and every phase, the battery at landing
(candidate - reference, points), and the real-time factor the simulator achieved
(vehicle s per wall s) beside the in-process baseline of the same mission. Missions
listed in tests/data/reference/held_out.txt (kept out of all tuning) are marked "H" and
summarised apart; the worst ratios are summarised per folder (autopilot version).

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
from logs.fidelity import (ACCEPTANCE, JUDGED_PHASES, RTL_CLIMB, RTL_DESCENT, RTL_RETURN, TOUCHDOWN, WHOLE,
                           compare)
from logs.flightlog import read_flight
from logs.track import home_origin
from scenarios.fidelity import attached_mission, reference_parameters

REFERENCE = Path(__file__).resolve().parent.parent / "tests" / "data" / "reference"
# Embedded profile and persona for each reference autopilot (as tests/test_fidelity_reference.py).
PROFILE = {"px4": "px4-sih-quadx", "ardupilot": "ardupilot-sitl-quad"}
PHASES = (*JUDGED_PHASES, RTL_CLIMB, RTL_RETURN, RTL_DESCENT, TOUCHDOWN, ACCEPTANCE)
SHORT = {"waypoint legs": "legs", RTL_CLIMB: "climb", RTL_RETURN: "return", RTL_DESCENT: "descent",
         TOUCHDOWN: "touchdn", ACCEPTANCE: "accept"}   # column heads


def reference_files() -> list[Path]:
    """Every reference: REFERENCE/<autopilot>/*.mcap and REFERENCE/<autopilot>-<version>/*.mcap."""
    return sorted(p for p in REFERENCE.glob("*/*.mcap") if p.parent.name.split("-")[0] in PROFILE)


def held_out() -> set[str]:
    """The missions kept out of tuning: "folder/stem" a line in held_out.txt ('#' comments)."""
    path = REFERENCE / "held_out.txt"
    if not path.is_file():
        return set()
    return {line.split("#")[0].strip() for line in path.read_text().splitlines()} - {""}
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


async def fly(profile: str, autopilot: str, home, mission, out: Path, speedup: float, params=None):
    firmware = params.firmware if params is not None else ""
    async with sitl("embedded", home=home, speedup=speedup, vehicle=profile, autopilot=autopilot,
                    firmware=firmware) as url:
        wall0 = time.monotonic()
        result = await fly_mission(mission, url=url, out=out, speedup=speedup, process_exit=url.process_exit,
                                   metadata={"backend": "embedded", "vehicle_profile": profile},
                                   params=params.request if params is not None else None)
        return result, time.monotonic() - wall0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    parser.add_argument("--speedup", type=float, default=60.0)
    parser.add_argument("--only", help="one reference, by file stem")
    args = parser.parse_args()
    recordings = reference_files()
    if args.quick:
        recordings = [p for p in recordings if f"{p.parent.name}/{p.stem}" in QUICK]
    if args.only:
        recordings = [p for p in recordings if args.only in (p.stem, f"{p.parent.name}/{p.stem}")]
    kept_out = held_out()
    names = (WHOLE, "distance", *PHASES)
    print(f"{'reference':<34} {'whole':>6} {'dist':>6} {'batt':>5} " + " ".join(f"{SHORT.get(p, p):>8}" for p in PHASES)
          + f" {'vehicle s':>9} {'wall s':>7} {'RTF':>6} {'offline':>8} {'/RTF':>6}")
    worst: dict[str, dict[str, float]] = {}   # "<folder>, tuned" / "<folder>, held out" -> worst |ratio - 1|
    with tempfile.TemporaryDirectory() as tmp:
        for path in recordings:
            reference = read_flight(path)
            autopilot = path.parent.name.split("-")[0]
            profile = PROFILE[autopilot]
            mission = attached_mission(reference, Path(tmp))
            origin = home_origin(reference)
            home = (origin.lat_deg, origin.lon_deg, origin.ground_amsl_m)
            out = Path(tmp) / f"{path.parent.name}-{path.stem}.mcap"
            params = reference_parameters(reference, path)
            result, wall = asyncio.run(fly(profile, autopilot, home, mission, out, args.speedup, params))
            report = compare(reference, read_flight(out), reference_params=params.values if params else None)
            rows = {row.name: row for row in (*report.phases, *report.measures)}
            ratios = [rows[name].ratio if name in rows else None for name in names]
            battery = rows["battery at landing"]
            points = (battery.candidate - battery.reference
                      if battery.candidate is not None and battery.reference is not None else None)
            vehicle_s = result.vehicle_time_s or 0.0
            baseline = offline_rtf(profile, home, mission)
            key = f"{path.parent.name}/{path.stem}"
            group = "held out" if key in kept_out else "tuned"
            summary = worst.setdefault(f"{path.parent.name}, {group}", {})
            cells = " ".join(f"{r:8.3f}" if r is not None else f"{'-':>8}" for r in ratios[2:])
            batt = f"{points:+5.1f}" if points is not None else f"{'-':>5}"
            mark = "H " if group == "held out" else "  "
            print(f"{mark + key:<34} {ratios[0]:6.3f} {ratios[1]:6.3f} {batt} {cells} "
                  f"{vehicle_s:9.0f} {wall:7.1f} {vehicle_s / wall:6.1f} {baseline:8.0f} "
                  f"{baseline / (vehicle_s / wall):6.1f}"
                  + ("" if params is not None else "  (no parameter set: profile defaults)")
                  + ("" if result.status == "completed" else f"  {result.status}: {result.reason}"))
            for name, r in zip(names, ratios):
                if r is not None and (name in (WHOLE, "distance") or name in JUDGED_PHASES):
                    summary[name] = max(summary.get(name, 0.0), abs(r - 1.0))
            if points is not None:
                summary["battery points"] = max(summary.get("battery points", 0.0), abs(points))
    for group, values in worst.items():
        if values:
            print(f"worst ({group}): " + ", ".join(
                f"{k} {v:.1f}" if k == "battery points" else f"{k} {100 * v:.1f} %" for k, v in values.items()))
    print("targets: whole mission 5 %, distance 2 %, judged phases 10 %, battery at landing 1 point; "
          "RTF >= 50 at a requested 60x")


if __name__ == "__main__":
    main()
