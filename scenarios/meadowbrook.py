"""The Meadowbrook rehearsal of Chapter 5: Table 5.1's area and mission parameters, a
seeded synthetic forest standing in for the 2017 King County LiDAR survey (not
available offline), the eight ground targets A-H of Fig. 5.1 and the six flights
of Table 5.3 (LAWN70, VWSGA, VWSGA+ for the 46° thermal and 85° visual cameras).

The forest is planner/maps/meadowbrook_forest.py's generator; the targets' places and
occlusion levels are its MEADOWBROOK_SITES.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from planner.maps.meadowbrook_forest import MEADOWBROOK_SITES
from planner.outfile import write_text

from logs.report import TABLE_5_3

from .criteria import BatteryUsedAtMost, Completed, CoverageAtLeast
from .definition import FlightSpec, GroundTarget, MapSource, Scenario, SitlSpec

# Table 5.1's mission parameters
Z_SM_M = 0.5
FAA_CAP_AMSL_M = 245.0
THERMAL = {"alpha_deg": 46.0, "z_min": 160.0, "z_max": 195.0}
VISUAL = {"alpha_deg": 85.0, "z_min": 160.0, "z_max": 180.0}
LAWN_TRANSECT_DEG = 48.0

# The eight ground targets A-H of Fig. 5.1, where the forest was grown round them.
TARGET_SITES = tuple(GroundTarget(*site) for site in MEADOWBROOK_SITES)


def _flights() -> tuple[FlightSpec, ...]:
    flights = []
    for fov, camera, window in ((46, "thermal", THERMAL), (85, "visual", VISUAL)):
        # The robust rule (issue 22), as every flight: the plans' coverage holds as flown. Its
        # VWSGA plans add the viewpoints that see every face from the front, which can take
        # more than one battery: such a plan is flown as sorties with a battery swap between
        # them. `demo --rule seed` flies the seed's own missions (Eq. 4.1, one battery each).
        common = dict(camera=camera, altitude="amsl", alpha_deg=window["alpha_deg"], z_min=window["z_min"],
                      z_max=window["z_max"], z_sm=Z_SM_M, ceiling=FAA_CAP_AMSL_M)
        flights += [
            FlightSpec(f"{fov}-lawn70", "lawn70", transect_angle_deg=LAWN_TRANSECT_DEG, column="lawn70", **common),
            # The seed's VWSGA column was capped at the FAA limit: named after what it runs.
            FlightSpec(f"{fov}-vwsga", "vwsga", cap=FAA_CAP_AMSL_M, column="vwsga-capped", sorties="auto",
                       **common),
            FlightSpec(f"{fov}-vwsga+", "vwsga+", criteria=(CoverageAtLeast(100.0),), column="vwsga+",
                       sorties="auto", **common),
        ]
    return tuple(flights)


# Table 5.3 rows whose winner (lowest value) the seed's text discusses.
RANKED = (("distance_m", "distance", "{:.0f} m"), ("time_s", "time", "{:.0f} s"),
          ("battery_used_pct", "battery used", "{:.0f} %"))
SEED_KEY = {"time_s": "mission_time_s"}
FLOWN = ("completed", "degraded")   # a flight that flew its mission to the end


@dataclass(frozen=True)
class Rehearsal(Scenario):
    """A Scenario whose report adds, per field of view and Table 5.3 measure, which
    flight came out best in ours and in the seed's, and why the values differ."""

    def write_extra_report(self, outcomes: list, run_dir: Path) -> dict[str, Path]:
        path = run_dir / "seed_comparison.txt"
        first = [o for o in outcomes if o.trial == 0]
        write_text(path, seed_comparison(self, first) + "\n" + differences(self, first))
        return {"seed_comparison.txt": path}


def _groups(scenario: Scenario, outcomes: list) -> dict[str, list]:
    """FOV -> [(report column, outcome)], in the scenario's order."""
    specs = {f.label: f for f in scenario.flights}
    groups: dict[str, list] = {}
    for o in outcomes:
        spec = specs[o.label]
        groups.setdefault(f"{spec.camera_model.fov_deg:g}", []).append((spec.report_label, o))
    return groups


def seed_comparison(scenario: Scenario, outcomes: list) -> str:
    """The best flight of each FOV group per RANKED measure, ours beside the seed's.
    Only flights that flew their mission to the end are ranked; the others are named."""
    lines = ["Best (lowest) per field of view, ours vs the seed's Table 5.3 (flights that completed):"]
    for fov, flights in _groups(scenario, outcomes).items():
        flown = [(name, o.facts) for name, o in flights if o.status in FLOWN]
        for key, title, fmt in RANKED:
            ours = [(facts[key], name) for name, facts in flown if facts.get(key) is not None]
            seed = [(TABLE_5_3[f"{fov}/{name}"][SEED_KEY.get(key, key)], name) for name, _ in flights
                    if f"{fov}/{name}" in (scenario.reference or {})]
            if not ours or not seed:
                continue
            mine, theirs = min(ours)[1], min(seed)[1]
            verdict = "same" if mine == theirs else "differs"
            lines.append(f"  {fov}° {title:13s} ours: {mine} ({fmt.format(min(ours)[0])}), "
                         f"seed: {theirs} ({fmt.format(min(seed)[0])})  -> {verdict}"
                         + ("" if len(ours) == len(flights) else f" (of {len(ours)} of {len(flights)} flights)"))
    failed = [f"  {o.label}: {o.status.upper()}: {o.reason or 'no reason recorded'} — not ranked"
              for o in outcomes if o.status not in FLOWN]
    if failed:
        lines += ["Flights that did not complete:", *failed]
    return "\n".join(lines) + "\n"


def _ours_vs_seed(scenario: Scenario, outcomes: list) -> list[str]:
    """Per flight that completed: our distance and time beside the seed's, from the run."""
    from logs.metrics import mmss

    lines = []
    for fov, flights in _groups(scenario, outcomes).items():
        for name, o in flights:
            seed = (scenario.reference or {}).get(f"{fov}/{name}")
            d, t = o.facts.get("distance_m"), o.facts.get("time_s")
            if seed is None or o.status not in FLOWN or d is None or t is None:
                continue
            k = o.facts.get("sorties", 1)
            lines.append(f"  {fov}° {name:12s} distance {d:.0f} m vs {seed['distance_m']:.0f} m "
                         f"({100 * (d / seed['distance_m'] - 1):+.0f} %), time {mmss(t)} vs "
                         f"{mmss(seed['mission_time_s'])} ({100 * (t / seed['mission_time_s'] - 1):+.0f} %)"
                         + (f", in {k} sorties (their sums)" if k > 1 else ""))
    return lines


def differences(scenario: Scenario, outcomes: list) -> str:
    """Why our Table 5.3 differs from the seed's: this run's own figures beside the
    seed's, then the reasons, which are general (they state no figure of the run)."""
    ours = _ours_vs_seed(scenario, outcomes)
    head = ["This run beside the seed's Table 5.3 (ours vs seed):", *(ours or ["  no flight completed"])]
    promised = _promised_vs_flown(outcomes)
    if promised:
        head += ["", "Coverage the plans promised (under their rule) and what the flights covered:", *promised]
    return "\n".join(head) + "\n\n" + REASONS


def _promised_vs_flown(outcomes: list) -> list[str]:
    """Per flight that completed: the plan's coverage under the rule it was planned to
    and the coverage as flown (logs/flown_coverage.py), both from the run."""
    lines = []
    for o in outcomes:
        facts = o.facts
        planned, flown = facts.get("coverage_coverable_pct"), facts.get("coverage_as_flown_pct")
        if o.status not in FLOWN or planned is None or flown is None:
            continue
        rule = facts.get("coverage_rule", "seed")
        lines.append(f"  {o.label:12s} planned {planned:.1f} % ({rule} rule"
                     + ("" if rule == "seed" else " over the coverable elements") + f"), as flown {flown:.1f} %")
    return lines


# Why ours differs from the seed's, in general terms: no figure of any run is stated
# here (those come from the run, above); printed by `flighttest demo` under the table.
REASONS = """\
How ours differs from the seed's Table 5.3, and why (in general):
- Forest: ours is a synthetic stand of crown boxes in the Table 5.1 bounds (the survey
  LiDAR is not available offline). Route lengths follow the number and spread of the
  boxes, which for the real site are unknown, so VWSGA/VWSGA+ distances match the
  seed's only roughly.
- Distance: ours is measured from the recorded track and includes the embedded
  autopilot's return to launch (PX4's multicopter RTL). The seed's lawnmowers came
  from QGroundControl's survey with turnarounds outside the area; ours turn at the
  boundary, which makes ours shorter.
- Time and average speed: our vehicle flies the missions as PX4 does (see
  docs/flight-model.md, checked against real PX4 SIH flights): jerk-limited legs at
  the cruise speed that stop at every waypoint, with a rate-limited heading turn at
  each. Short VWSGA/VWSGA+ legs therefore average well below the cruise speed, while a
  lawnmower's few long transects are flown near it, so a lawnmower gains most
  against the seed's times.
- Battery: the embedded simulator drains its pack by an energy model (Abeywickrama et
  al. 2018) calibrated to the mean draw that Table 5.3 implies, so battery used
  follows flight time, and is lower than the seed's wherever our flight is shorter.
- Coverage: the seed's rule (Eq. 4.1) counts an element seen when it is in the conic
  field of view and in line of sight of the exact viewpoint. A flight never stands on
  it (acceptance radius, GNSS error) and a face seen edge-on or from behind gives no
  usable pixels, so coverage as flown (faces from the front, at the recorded positions)
  falls short of what a seed-rule plan promises; `flighttest demo --rule robust` plans
  every flight for it, at the price of more viewpoints (docs/visibility.md).
- DRI: the seed boxed targets by hand in the videos; ours projects each target
  through the camera model from every recorded pose, counting only what is in line
  of sight past the proxy. Thermal classes depend on our assumed target sizes and
  placements; the seed's percentages are multiples of 10 % although Table 5.2 lists
  8 targets, while ours are multiples of one target's share.
"""


MEADOWBROOK = Rehearsal(
    name="meadowbrook",
    description="Chapter 5 rehearsal: Table 5.1 area on a synthetic forest, LAWN70 / VWSGA / VWSGA+ "
                "for 46° thermal and 85° visual, targets A-H (Table 5.3)",
    map=MapSource("meadowbrook", seed=0),
    flights=_flights(),
    sitl=SitlSpec(backend="embedded", speedup=40.0, vehicle="mavic2-ea"),
    targets=TARGET_SITES,
    criteria=(Completed(), BatteryUsedAtMost(90.0)),
    reference=TABLE_5_3,  # the seed's, keyed by report column
)
