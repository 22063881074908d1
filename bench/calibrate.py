"""`flighttest calibrate` checked: fit a profile to one real flight, fly that flight's
mission again on the embedded simulator with the fitted profile, and fly a held-out
flight's mission of the same vehicle with it too. Prints, per autopilot, the mission
time ratio (embedded / real) and the battery remaining at landing (embedded - real,
points) for the fitted flight and the held-out one, beside the base profile's.

Real flights: the reference recordings of real PX4 SIH and ArduCopter SITLs flying our
missions (tests/data/reference/), or any logs given (`--fit LOG --held-out LOG`; a log
without mission items cannot be flown again). Targets (issue 29): the fitted flight
within 5 % and 2 points, the held-out within 8 %.

    .venv/bin/python bench/calibrate.py [--speedup 40] [--autopilot px4|ardupilot]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

from flighttest.cli import main as flighttest
from logs.compare import battery_at_landing
from logs.flightlog import read_flight
from logs.metrics import flight_metrics

REFERENCE = Path(__file__).resolve().parent.parent / "tests" / "data" / "reference"
PAIRS = {"px4": ("lawn-meadowbrook", "climbs-vwsga"), "ardupilot": ("lawn-meadowbrook", "climbs-vwsga")}
BASE = {"px4": "px4-sih-quadx", "ardupilot": "ardupilot-sitl-quad"}


def fly_again(real: Path, profile: str, autopilot: str, speedup: float, out: Path) -> tuple[float, float | None]:
    """Fly `real`'s mission on the embedded simulator with `profile`: (time ratio,
    battery difference at landing in points)."""
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
        flighttest(["fidelity", str(real), "--embedded", profile, "--embedded-autopilot", autopilot,
                    "--speedup", str(speedup), "--out", str(out)])
    candidate = out / "candidate.mcap"
    if not candidate.is_file():
        raise SystemExit(f"the embedded flight of {real.name} did not complete:\n{quiet.getvalue()[-2000:]}")
    ref, cand = read_flight(real), read_flight(candidate)
    ratio = flight_metrics(cand).mission_time_s / flight_metrics(ref).mission_time_s
    a, b = battery_at_landing(cand), battery_at_landing(ref)
    return ratio, (None if a is None or b is None else a - b)


def fmt(ratio: float, points: float | None) -> str:
    return f"time x{ratio:.3f} ({100 * (ratio - 1):+.1f} %), battery {'-' if points is None else f'{points:+.1f}'} pts"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=40.0)
    ap.add_argument("--autopilot", choices=sorted(PAIRS), action="append")
    ap.add_argument("--fit", type=Path, help="the flight to fit on (with --held-out and --autopilot)")
    ap.add_argument("--held-out", type=Path)
    args = ap.parse_args()
    results = {}
    with tempfile.TemporaryDirectory(prefix="calibrate-bench-") as tmp:
        tmp = Path(tmp)
        for autopilot in args.autopilot or sorted(PAIRS):
            fit, held = ((args.fit, args.held_out) if args.fit else
                         tuple(REFERENCE / autopilot / f"{n}.mcap" for n in PAIRS[autopilot]))
            profile = tmp / f"{autopilot}-fitted.toml"
            with contextlib.redirect_stdout(io.StringIO()):
                flighttest(["calibrate", str(fit), "--out", str(profile), "--base", BASE[autopilot]])
            print(f"{autopilot}: fitted on {fit.name}, held out {held.name}")
            row = {}
            for which, real in (("fitted", fit), ("held-out", held)):
                for name, prof in (("base", BASE[autopilot]), ("calibrated", str(profile))):
                    ratio, points = fly_again(real, prof, autopilot, args.speedup, tmp / f"{autopilot}-{which}-{name}")
                    row[f"{which}/{name}"] = {"time_ratio": ratio, "battery_points": points}
                    print(f"  {which:<9} {name:<11} {fmt(ratio, points)}")
            fitted, held_out = row["fitted/calibrated"], row["held-out/calibrated"]
            ok = (abs(fitted["time_ratio"] - 1) <= 0.05 and fitted["battery_points"] is not None
                  and abs(fitted["battery_points"]) <= 2 and abs(held_out["time_ratio"] - 1) <= 0.08)
            print(f"  targets (fitted ±5 % and ±2 points, held-out ±8 %): {'met' if ok else 'NOT met'}")
            results[autopilot] = {**row, "targets_met": ok}
    print(json.dumps(results, indent=1))
    return 0 if all(r["targets_met"] for r in results.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
