"""The Monte Carlo campaign of Sec. 4.2 through the full pipeline (Table 4.1).

Cells: field of view α in {40°, 60°} x altitude window Δz = z_max - z_min in
{5, 10, ..., 30} m; each trial of a cell is a fresh Monte Carlo map (40 x 40 m, 4-10
polyhedra of 3-6 sides, 10-25 m tall; seed = SEED + trial number). On every map the
six algorithms (the seed's five and issue 13's `optimal`, which has no seed value) are planned, flown on the embedded SITL and measured from their MCAP:
distance, time (takeoff to landing), energy and thrust impulse (from the
simulator's /sim/truth power and thrust); coverage (Eq. 4.1) and the dense coverage
(side-face area and open ground seen) come from the planner.
The seed flew 15 maps per cell (n = 180 per algorithm); `--trials N` flies N per cell.

z_min is not stated in the seed. Its lawnmowers cover the same distance on every map
of a field of view (zero spread in Table 4.1), so they fly a fixed altitude
independent of Δz; we take z_min = Z_MIN_M = 25 m above ground, the tallest
polyhedron the generator makes (as bench/table41.py does), and fly the lawnmowers
there — or, where their transects would pass within the planner's 3 m clearance of a
tree, at that map's tallest tree plus 3 m (README, "Clearance"). Every flight launches
from LAUNCH_XY, 2 m outside the area's south-west corner, clear of every generated
map's polyhedra (the corner itself can be 1.4 m from one); the table reports each
section's least planned clearance (from the mission's metadata in the recording).
"""
from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.maps.generators import CLEAR_LAUNCH_XY
from planner.outfile import write_text, written

from .criteria import Completed, CoverageAtLeast, PredictedReserve
from .definition import FlightSpec, MapSource, Scenario, SitlSpec

ALPHAS = (40.0, 60.0)
WINDOWS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
ALGORITHMS = ("vwsga", "lawn30", "lawn70", "vwsga-capped", "vwsga+", "optimal")
Z_MIN_M = 25.0
SEED = 4100
MEASURES = ("coverage_pct", "distance_m", "time_s", "energy_kj", "thrust_kns")
# Dense coverage of the planned mission (mission meta key -> row key): side-face area and open ground seen.
DENSE = (("side_percent", "side_area_pct"), ("ground_percent", "ground_pct"))
LAUNCH_XY = CLEAR_LAUNCH_XY

# Table 4.1 of the seed: section -> algorithm -> measure -> (mean, std).
SEED_TABLE_4_1 = {
    "all": {
        "vwsga": {"coverage_pct": (100.0, 0.0), "distance_m": (485.36, 89.91), "time_s": (140.86, 26.72),
                  "energy_kj": (85.60, 17.74), "thrust_kn": (338.64, 65.05)},
        "lawn30": {"coverage_pct": (22.32, 7.64), "distance_m": (332.39, 11.57), "time_s": (95.36, 7.49),
                   "energy_kj": (28.049, 0.71), "thrust_kn": (232.02, 19.70)},
        "lawn70": {"coverage_pct": (45.16, 12.77), "distance_m": (475.93, 44.12), "time_s": (179.96, 29.31),
                   "energy_kj": (36.879, 2.71), "thrust_kn": (447.07, 75.90)},
        "vwsga-capped": {"coverage_pct": (87.47, 14.36), "distance_m": (401.92, 68.19),
                         "time_s": (123.88, 23.06), "energy_kj": (53.22, 12.81), "thrust_kn": (301.31, 57.15)},
        "vwsga+": {"coverage_pct": (100.0, 0.0), "distance_m": (474.75, 85.96), "time_s": (197.30, 75.55),
                   "energy_kj": (57.82, 10.59), "thrust_kn": (484.428, 186.78)},
    },
    "40": {
        "vwsga": {"coverage_pct": (100.0, 0.0), "distance_m": (540.63, 76.75), "time_s": (153.83, 24.31),
                  "energy_kj": (97.32, 14.49), "thrust_kn": (369.22, 59.76)},
        "lawn30": {"coverage_pct": (18.89, 5.56), "distance_m": (343.93, 0.0), "time_s": (102.83, 0.0),
                   "energy_kj": (28.76, 0.0), "thrust_kn": (251.67, 0.0)},
        "lawn70": {"coverage_pct": (38.73, 10.54), "distance_m": (519.93, 0.0), "time_s": (209.27, 0.0),
                   "energy_kj": (39.58, 0.0), "thrust_kn": (522.73, 0.0)},
        "vwsga-capped": {"coverage_pct": (80.73, 16.06), "distance_m": (425.41, 70.47),
                         "time_s": (130.32, 23.47), "energy_kj": (53.35, 14.27), "thrust_kn": (317.28, 58.16)},
        "vwsga+": {"coverage_pct": (100.0, 0.0), "distance_m": (530.59, 76.01), "time_s": (233.19, 83.54),
                   "energy_kj": (63.17, 9.66), "thrust_kn": (572.79, 205.82)},
    },
    "60": {
        "vwsga": {"coverage_pct": (100.0, 0.0), "distance_m": (378.43, 57.19), "time_s": (127.88, 22.46),
                  "energy_kj": (73.88, 12.04), "thrust_kn": (308.05, 55.22)},
        "lawn30": {"coverage_pct": (25.75, 7.91), "distance_m": (320.85, 0.0), "time_s": (87.8, 0.0),
                   "energy_kj": (27.34, 0.0), "thrust_kn": (212.38, 0.0)},
        "lawn70": {"coverage_pct": (51.59, 11.55), "distance_m": (431.93, 0.0), "time_s": (150.65, 0.0),
                   "energy_kj": (34.17, 0.0), "thrust_kn": (371.40, 0.0)},
        "vwsga-capped": {"coverage_pct": (94.21, 8.05), "distance_m": (430.10, 64.75),
                         "time_s": (117.44, 20.86), "energy_kj": (53.07, 11.27), "thrust_kn": (285.33, 51.80)},
        "vwsga+": {"coverage_pct": (100.0, 0.0), "distance_m": (418.92, 52.70), "time_s": (161.40, 43.52),
                   "energy_kj": (52.47, 8.62), "thrust_kn": (396.06, 109.61)},
    },
}


def cells() -> list[tuple[float, float]]:
    return [(a, dz) for a in ALPHAS for dz in WINDOWS]


@dataclass(frozen=True)
class Campaign(Scenario):
    """A Scenario whose trial k flies cell k mod 12 of the (α, Δz) grid on map
    seed + k, `trials` maps per cell, and adds the Table 4.1 aggregate report."""

    @property
    def trial_count(self) -> int:
        return self.trials * len(cells())

    def cell(self, trial: int) -> tuple[float, float]:
        return cells()[trial % len(cells())]

    def flights_for(self, trial: int) -> tuple[FlightSpec, ...]:
        alpha, dz = self.cell(trial)
        return tuple(dataclasses.replace(f, alpha_deg=alpha, z_min=Z_MIN_M, z_max=Z_MIN_M + dz)
                     for f in self.flights)

    def write_extra_report(self, outcomes: list, run_dir: Path) -> dict[str, Path]:
        rows = aggregate(outcomes, self)
        paths = {"table41.txt": run_dir / "table41.txt", "table41.csv": run_dir / "table41.csv",
                 "table41.json": run_dir / "table41.json"}
        write_text(paths["table41.txt"], format_table41(rows))
        with written(paths["table41.csv"], text=True) as f:
            w = csv.writer(f)
            w.writerow(["section", "algorithm", "n", "flown", *(f"{m}_{s}" for m in MEASURES for s in ("mean", "std")),
                        "min_clearance_m", "mean_min_clearance_m",
                        *(f"{name}_{s}" for _, name in DENSE for s in ("mean", "std")),
                        *(f"seed_{m}_{s}" for m in ("coverage_pct", "distance_m", "time_s", "energy_kj", "thrust_kn")
                          for s in ("mean", "std"))])
            for r in rows:
                seed = r["seed"]
                w.writerow([r["section"], r["algorithm"], r["n"], r["flown"],
                            *(v for m in MEASURES for v in r[m]), *r["clearance_m"],
                            *(v for _, name in DENSE for v in r[name]),
                            *(v for m in ("coverage_pct", "distance_m", "time_s", "energy_kj", "thrust_kn")
                              for v in seed.get(m, (None, None)))])
        write_text(paths["table41.json"], json.dumps(rows, indent=1))
        return paths


def aggregate(outcomes: list, campaign: Campaign) -> list[dict]:
    """Mean and standard deviation of every measure per section (all, 40°, 60°) and
    algorithm; flights that did not complete count for coverage only."""
    rows = []
    for section in ("all", "40", "60"):
        for algorithm in ALGORITHMS:
            picked = [o for o in outcomes if o.label == algorithm
                      and (section == "all" or campaign.cell(o.trial)[0] == float(section))]
            flown = [o for o in picked if o.status == "completed"]
            row = {"section": section, "algorithm": algorithm, "n": len(picked), "flown": len(flown),
                   "over_battery": sum(1 for o in picked if past_critical_battery(o.facts)),
                   "seed": SEED_TABLE_4_1[section].get(algorithm, {})}
            for m in MEASURES:
                pool = picked if m == "coverage_pct" else flown
                values = np.array([o.facts[m] for o in pool if o.facts.get(m) is not None], dtype=float)
                row[m] = (float(values.mean()), float(values.std())) if len(values) else (None, None)
            for key, name in DENSE:
                values = np.array([v for v in (dense_percent(o, key) for o in picked) if v is not None], dtype=float)
                row[name] = (float(values.mean()), float(values.std())) if len(values) else (None, None)
            clear = np.array([c for c in (min_clearance(o) for o in picked) if c is not None], dtype=float)
            row["clearance_m"] = (float(clear.min()), float(clear.mean())) if len(clear) else (None, None)
            rows.append(row)
    return rows


def min_clearance(outcome) -> float | None:
    """The planned mission's least clearance from the polyhedra (m): the outcome's
    facts or plan facts when they hold it, else the mission's metadata in the
    recording's mission.plan attachment; None when there is none."""
    for source in (outcome.facts, getattr(outcome, "plan", None) or {}):
        if source.get("min_clearance_m") is not None:
            return float(source["min_clearance_m"])
    value = recorded_meta(outcome).get("clearance", {}).get("min_m")
    return None if value is None else float(value)


def dense_percent(outcome, key: str) -> float | None:
    """The planned mission's dense coverage `key` ("side_percent" or "ground_percent",
    planner/coverage/dense_coverage.py): the outcome's facts when they hold it, else the
    mission's metadata in the recording; None when there is none."""
    if outcome.facts.get(key) is not None:
        return float(outcome.facts[key])
    value = recorded_meta(outcome).get("dense_coverage", {}).get(key)
    return None if value is None else float(value)


def recorded_meta(outcome) -> dict:
    """The planner's metadata of the mission in the recording's mission.plan attachment
    ({} without a readable recording)."""
    path = getattr(outcome, "mcap_path", None)
    if path is None or not Path(path).exists():
        return {}
    try:
        from mcap.reader import make_reader
        with open(path, "rb") as f:
            for attachment in make_reader(f).iter_attachments():
                if attachment.name == "mission.plan":
                    return json.loads(attachment.data)["flighttest"]["meta"]
    except Exception:   # an unreadable recording: the table says "-"
        return {}
    return {}


def past_critical_battery(facts: dict) -> bool:
    """Whether the flight drained the pack below BAT_CRIT_THR: with PX4's default
    COM_LOW_BAT_ACT it would have turned home there (the campaign flies on)."""
    return any(str(t).startswith("Critical battery level") for t in facts.get("status_texts", ()))


def _pm(pair) -> str:
    mean, std = pair
    return "-" if mean is None else f"{mean:.2f} ± {std:.2f}"


def format_table41(rows: list[dict]) -> str:
    """Table 4.1's layout, ours on one line and the seed's below it."""
    head = ("algorithm", "coverage (%)", "distance (m)", "time (s)", "energy (kJ)", "thrust", "min clearance (m)",
            "side area (%)", "ground (%)")
    lines = ["".join(h.ljust(22 if i else 24) for i, h in enumerate(head))]
    titles = {"all": "All trials", "40": "40° FOV", "60": "60° FOV"}
    for section in ("all", "40", "60"):
        n = max(r["n"] for r in rows if r["section"] == section)
        lines.append(f"{titles[section]} (n={n} per algorithm)")
        for r in (r for r in rows if r["section"] == section):
            low, mean = r.get("clearance_m", (None, None))
            ours = ([_pm(r[m]) for m in MEASURES] + ["-" if low is None else f"{low:.2f} (mean {mean:.2f})"]
                    + [_pm(r.get(name, (None, None))) for _, name in DENSE])
            seed = [_pm(r["seed"].get(m, (None, None))) for m in ("coverage_pct", "distance_m", "time_s", "energy_kj", "thrust_kn")]
            flown = "" if r["flown"] == r["n"] else f"  ({r['n'] - r['flown']} not completed)"
            if r.get("over_battery"):
                flown += f"  ({r['over_battery']} past the critical battery level)"
            lines.append(f"  {r['algorithm']}".ljust(24) + "".join(c.ljust(22) for c in ours) + flown)
            lines.append("    seed".ljust(24) + "".join(c.ljust(22) for c in seed))
    ratios = [r["seed"]["thrust_kn"][0] / r["thrust_kns"][0] for r in rows
              if r["section"] == "all" and r["thrust_kns"][0] and "thrust_kn" in r["seed"]]
    if ratios:
        lines.append(f"thrust: seed / ours = {min(ratios):.0f}-{max(ratios):.0f} across the algorithms.")
    return "\n".join(line.rstrip() for line in lines) + "\n" + NOTES


NOTES = """\
How ours differs from the seed's Table 4.1, and why:
- thrust: ours is the thrust impulse of the flight, the simulator's thrust integrated
  over vehicle time (kN·s); the seed's "thrust (kN)" reads as the same sum taken over
  its simulation steps without the time step, so only the ratios between algorithms
  compare. A seed/ours ratio near 100 (printed above) would fit a step of about
  0.01 s; it varies by algorithm because the two simulators' dynamics differ.
- distance and time: ours are measured from the recorded flight on the embedded
  autopilot, which flies as PX4 does (docs/flight-model.md, within 3 % of a real PX4
  SIH SITL's mission time): a spool-up and gentle takeoff ramp, jerk-limited legs
  that stop at every waypoint and creep into it, and PX4's multicopter RTL (climb to
  30 m above home if lower, fly back, land at once: 1.5 m/s, then 0.7 m/s below 5 m).
  That return is longer than the seed's common landing profile, and the stop at each
  waypoint costs the waypoint-dense VWSGA variants most: measured on 2 maps per cell,
  ours / the seed's time is about 1.6 for VWSGA, 1.4 for VWSGA-capped and 2 for VWSGA+
  (its 500-600-waypoint missions at Δz 5 m take over 1000 s), against 1.1 and 0.85
  for LAWN30 and LAWN70, whose few waypoints and long transects lose little.
- battery: the seed's simulation had no battery limit, so the campaign flies with
  PX4's low-battery failsafe off (COM_LOW_BAT_ACT 0, warnings only) and measures
  every mission to its end; the table counts the flights that went past the critical
  level (BAT_CRIT_THR 7 % of the 2 kg quad's 74 Wh), which a real aircraft would
  have flown as two sorties.
- energy: ours integrates the simulator's electrical power for an x500-like 2 kg
  quadrotor; the seed used the comprehensive model of Abeywickrama et al. with its
  own airframe, so absolute values differ, the ordering (lawnmowers cheapest, VWSGA+
  dearest at small altitude windows) is what to compare.
- coverage: the planner's Eq. 4.1 (see bench/table41.py). Our lawnmowers fly at
  z_min = 25 m, level with the tallest possible tree top, or 3 m above the map's
  tallest tree where a transect would pass nearer than the 3 m clearance, where few
  side faces fall wholly inside one viewpoint's cone; the seed does not state its
  lawnmower altitude.
- side area and ground: not in the seed. The planned mission's share of side-face
  area and of open ground seen, sampled every 0.5 m (planner/coverage/dense_coverage.py): Eq.
  4.1 credits a face when its corners are seen, these show what lies between them.
- min clearance: the least 3D distance of any planned leg to any polyhedron, at least
  the planner's 3 m by construction (repairs add transit waypoints to climb over trees,
  most for VWSGA+ at small altitude windows, whose viewpoints sit just over the tops).
- VWSGA+ spread: at Δz = 5 m and α = 40° the side-length bound d̂ of Eq. 3.3 is under
  2 m and the mission grows to hundreds of waypoints (Fig. 4.5's blow-up), which is
  where our large VWSGA+ standard deviations come from.
"""


TABLE41 = Campaign(
    name="table41",
    description="Sec. 4.2 Monte Carlo campaign (Table 4.1): 2 FOV x 6 altitude windows x N maps, "
                f"{len(ALGORITHMS)} algorithms each, flown on the embedded SITL",
    map=MapSource("montecarlo", seed=SEED),
    # VWSGA and VWSGA+ guarantee full coverage of the proxy (Sec. 3.1, 3.2); optimal checks it on every plan.
    flights=tuple(FlightSpec(a, a, camera=None, alpha_deg=ALPHAS[0], z_min=Z_MIN_M, z_max=Z_MIN_M + 5.0, rule="seed",
                             criteria=(CoverageAtLeast(100.0),) if a in ("vwsga", "vwsga+", "optimal") else ())
                  for a in ALGORITHMS),
    # The seed's simulation had no battery limit: with the low-battery failsafe off
    # (COM_LOW_BAT_ACT 0, warnings only) the largest VWSGA+ missions are flown to the
    # end and their energy measured; the table counts those that needed a second pack, so
    # the default check that a plan's predicted landing keeps the reserve is off.
    sitl=SitlSpec(backend="embedded", speedup=60.0, vehicle="generic-quad", params=(("COM_LOW_BAT_ACT", 0.0),)),
    criteria=(Completed(), PredictedReserve(None)),
    trials=1,
    launch_xy=LAUNCH_XY,
)
