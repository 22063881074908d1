"""The Meadowbrook rehearsal of Chapter 5: Table 5.1's area and mission parameters, a
seeded synthetic forest standing in for the 2017 King County LiDAR survey (not
available offline), the eight ground targets A-H of Fig. 5.1 and the six flights
of Table 5.3 (LAWN70, VWSGA, VWSGA+ for the 46° thermal and 85° visual cameras).

The synthetic forest
--------------------
Area of interest: the Table 5.1 latitude/longitude box (157.5 m east-west by
109.4 m north-south, 17,231 m²) with its north-west corner cut by a 45° chamfer so
the area is Table 5.1's 17,066 m². Local origin: the south-west corner at the
ground elevation of 126.9 m AMSL; the ground is flat within ε = 2.77 m.

Crowns are modelled like the seed's flight-test proxies: the bounding box of a crown
(or of a clump of crowns) extruded from the ground to its highest return, the top
face shrunk by `TOP_INSET_M` so it projects strictly inside the bottom. The stand is
a Pacific-Northwest mixed forest edge: about 60 % conifer clumps (Douglas-fir,
western red cedar) 18-29.9 m tall and 40 % deciduous (red alder, bigleaf maple)
10-20 m tall. Boxes are 10-24 m on a side, single large crowns or clumps of a few,
as contour bounding boxes come out after morphological closing, at least 2.5 m
apart. A density gradient runs from the open meadow edge in the south (accept
probability 0.35) to closed forest in the north (1.0); boxes are added until they
cover `COVER` of the area or no room is left (about a third of the area, some 30-40
boxes, which keeps the 46° VWSGA+ mission near the 99 waypoints DJI's ground
station takes, the limit the seed planned around). The tallest box is set to
29.9 m so the trees top out at Table 5.1's 156.8 m AMSL.

Targets
-------
Each target's occlusion level of Fig. 5.1 is built into the forest around it:
"heavy" targets stand in a small gap framed by three tall crowns 3 m from them to
the west, east and north (only views from near the zenith or low in the south
reach them); "partial" ones have one crown 1.5 m
to the south and another 5 m to the north-east; unoccluded ones keep 8 m of open
ground around them. Random crowns keep clear of those neighbourhoods.
`sky_view_fraction` measures the result.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon, box

from planner.geodesy import geodetic_to_enu
from planner.proxy import GeoOrigin, Polyhedron, ProxyMap

from logs.report import TABLE_5_3

from .criteria import BatteryUsedAtMost, Completed, CoverageAtLeast
from .definition import FlightSpec, GroundTarget, MapSource, Scenario, SitlSpec

# Table 5.1
AREA_M2 = 17_066.0
LAT_BOUNDS = (47.517240, 47.518224)
LON_BOUNDS = (-121.807286, -121.805195)
GROUND_AMSL_M = 126.9
TREE_TOP_AMSL_M = 156.8
EPSILON_M = 2.77
Z_SM_M = 0.5
FAA_CAP_AMSL_M = 245.0
THERMAL = {"alpha_deg": 46.0, "z_min": 160.0, "z_max": 195.0}
VISUAL = {"alpha_deg": 85.0, "z_min": 160.0, "z_max": 180.0}
LAWN_TRANSECT_DEG = 48.0

ORIGIN = GeoOrigin(LAT_BOUNDS[0], LON_BOUNDS[0], GROUND_AMSL_M)
TOP_INSET_M = 0.1
COVER = 0.38
MIN_GAP_M = 2.5
CROWN_SIDE_M = (10.0, 24.0)


# Sizes: a lying teenager on a blanket, seated and standing adults, a standing child,
# a pair of styrofoam wings (about 1.8 m span), a white blanket and a shower curtain.
TARGET_SITES = (
    GroundTarget("A", "person", 42.0, 80.0, 0.6, 1.7, 0.3, "heavy", "teenager lying on a red-and-white blanket"),
    GroundTarget("B", "person", 76.0, 58.0, 0.7, 0.9, 1.0, "partial", "adult sitting"),
    GroundTarget("C", "person", 112.0, 28.0, 0.4, 0.3, 1.3, "none", "child standing"),
    GroundTarget("D", "object", 30.0, 24.0, 1.8, 0.35, 0.1, "none", "styrofoam UAV wings"),
    GroundTarget("E", "person", 122.0, 76.0, 0.6, 0.8, 1.0, "partial", "adult"),
    GroundTarget("F", "object", 70.0, 18.0, 2.0, 1.5, 0.05, "none", "white blanket"),
    GroundTarget("G", "person", 96.0, 92.0, 0.5, 0.4, 1.75, "heavy", "adult standing"),
    GroundTarget("H", "object", 142.0, 44.0, 1.8, 1.8, 0.05, "none", "black-and-white striped shower curtain"),
)
_RESERVED_M = {"none": 8.0, "partial": 4.0, "heavy": 3.0}


def boundary_xy() -> np.ndarray:
    """The area of interest (counter-clockwise, local metres): Table 5.1's box with
    the north-west corner chamfered to its 17,066 m² area."""
    ne = geodetic_to_enu(ORIGIN, np.array([[LAT_BOUNDS[1], LON_BOUNDS[1], GROUND_AMSL_M]]))[0]
    w, h = float(ne[0]), float(ne[1])
    leg = math.sqrt(2.0 * (w * h - AREA_M2))
    return np.array([[0.0, 0.0], [w, 0.0], [w, h], [leg, h], [0.0, h - leg]])


def _crown(xmin: float, ymin: float, xmax: float, ymax: float, height: float, name: str) -> Polyhedron:
    bottom = np.array([[xmin, ymin, 0.0], [xmax, ymin, 0.0], [xmax, ymax, 0.0], [xmin, ymax, 0.0]])
    i = TOP_INSET_M
    top = np.array([[xmin + i, ymin + i, height], [xmax - i, ymin + i, height],
                    [xmax - i, ymax - i, height], [xmin + i, ymax - i, height]])
    return Polyhedron(bottom, top, name)


def _site_crowns(site: GroundTarget, rng: np.random.Generator) -> list[tuple[float, float, float, float, float]]:
    """Crowns (xmin, ymin, xmax, ymax, height) that give a site its occlusion level."""
    x, y = site.x, site.y
    if site.occlusion == "heavy":
        g, out = 3.0, []
        for side in ("w", "e", "n"):
            depth, span, h = rng.uniform(5.0, 7.0), rng.uniform(7.0, 9.0), rng.uniform(24.0, 29.0)
            north = y + g - 1.0  # west and east crowns stop 1 m short of the north one
            if side == "w":
                out.append((x - g - depth, north - span, x - g, north, h))
            elif side == "e":
                out.append((x + g, north - span, x + g + depth, north, h))
            else:
                out.append((x - span / 2, y + g, x + span / 2, y + g + depth, h))
        return out
    if site.occlusion == "partial":
        return [(x - 3.5, y - 1.5 - 6.0, x + 3.5, y - 1.5, rng.uniform(18.0, 25.0)),
                (x + 3.5, y + 3.5, x + 9.0, y + 9.0, rng.uniform(15.0, 24.0))]
    return []


def _tree_height(rng: np.random.Generator) -> float:
    if rng.random() < 0.6:  # Douglas-fir / western red cedar clumps
        return float(rng.uniform(18.0, TREE_TOP_AMSL_M - GROUND_AMSL_M))
    return float(rng.uniform(10.0, 20.0))  # red alder / bigleaf maple


def meadowbrook_map(seed: int = 0, *, cover: float = COVER) -> ProxyMap:
    """The seeded synthetic Meadowbrook forest (see the module docstring)."""
    rng = np.random.default_rng(seed)
    outline = boundary_xy()
    area = Polygon(outline)
    inner = area.buffer(-MIN_GAP_M)
    width, height = float(outline[:, 0].max()), float(outline[:, 1].max())

    boxes: list[tuple[float, float, float, float, float]] = []
    for site in TARGET_SITES:
        boxes.extend(_site_crowns(site, rng))
    reserved = [box(s.x - s.length_m / 2, s.y - s.length_m / 2, s.x + s.length_m / 2, s.y + s.length_m / 2)
                .buffer(_RESERVED_M[s.occlusion]) for s in TARGET_SITES]
    shapes = [box(*b[:4]) for b in boxes]

    covered = sum(s.area for s in shapes)
    for _ in range(20_000):
        if covered >= cover * area.area:
            break
        cx, cy = rng.uniform(0.0, width), rng.uniform(0.0, height)
        if rng.random() > 0.35 + 0.65 * cy / height:  # meadow edge in the south
            continue
        w, h = rng.uniform(*CROWN_SIDE_M, size=2)
        cand = box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
        if not inner.contains(cand) or any(cand.intersects(r) for r in reserved):
            continue
        padded = cand.buffer(MIN_GAP_M, join_style="mitre")
        if any(padded.intersects(s) for s in shapes):
            continue
        boxes.append((*cand.bounds, _tree_height(rng)))
        shapes.append(cand)
        covered += cand.area

    tallest = max(range(len(boxes)), key=lambda k: boxes[k][4])
    boxes[tallest] = (*boxes[tallest][:4], TREE_TOP_AMSL_M - GROUND_AMSL_M)
    crowns = tuple(_crown(*b[:4], b[4], f"crown-{k:02d}") for k, b in enumerate(boxes))
    return ProxyMap(outline, crowns, ORIGIN, epsilon=EPSILON_M, name=f"meadowbrook-synthetic-{seed}",
                    meta={"source": "synthetic forest in the Table 5.1 bounds (scenarios/meadowbrook.py)",
                          "seed": seed, "cover": round(covered / area.area, 3)})


def sky_view_fraction(proxy: ProxyMap, x: float, y: float, *, altitude_agl: float = 40.0,
                      max_off_nadir_deg: float = 45.0, rings: int = 8, per_ring: int = 24) -> float:
    """Share of viewpoints at `altitude_agl` within `max_off_nadir_deg` of the zenith
    above (x, y) that see the ground there past the crowns: 1.0 in the open, near 0
    under a closed canopy. Viewpoints are spread evenly in solid angle."""
    from planner.occlusion import line_of_sight

    max_off = math.radians(max_off_nadir_deg)
    views = [(x, y, altitude_agl)]
    for k in range(1, rings + 1):
        off = math.acos(1.0 - (1.0 - math.cos(max_off)) * k / rings)
        r = altitude_agl * math.tan(off)
        views += [(x + r * math.cos(a), y + r * math.sin(a), altitude_agl)
                  for a in np.linspace(0.0, 2 * math.pi, per_ring, endpoint=False)]
    seen = line_of_sight(proxy, np.array(views), np.array([[x, y, 0.2]]))
    return float(seen.mean())


def _flights() -> tuple[FlightSpec, ...]:
    flights = []
    for fov, camera, window in ((46, "thermal", THERMAL), (85, "visual", VISUAL)):
        # The seed's rule: this rehearsal is the seed's Table 5.3 comparison (issue 22 keeps
        # the seed comparisons on Eq. 4.1). Robust planning of this forest now takes 19-31 s a
        # flight and 0.4 GB (bench/robust_scale.py; it took > 20 GB), but adds 102-242
        # viewpoints to each VWSGA flight (98 -> 307 waypoints for 46-vwsga): not the seed's
        # missions, and past the 90 % battery criterion's calibration.
        common = dict(camera=camera, altitude="amsl", alpha_deg=window["alpha_deg"], z_min=window["z_min"],
                      z_max=window["z_max"], z_sm=Z_SM_M, ceiling=FAA_CAP_AMSL_M, rule="seed")
        flights += [
            FlightSpec(f"{fov}-lawn70", "lawn70", transect_angle_deg=LAWN_TRANSECT_DEG, column="lawn70", **common),
            # The seed's VWSGA column was capped at the FAA limit: named after what it runs.
            FlightSpec(f"{fov}-vwsga", "vwsga", cap=FAA_CAP_AMSL_M, column="vwsga-capped", **common),
            FlightSpec(f"{fov}-vwsga+", "vwsga+", criteria=(CoverageAtLeast(100.0),), column="vwsga+", **common),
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
        path.write_text(seed_comparison(self, first) + "\n" + differences(self, first))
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
            lines.append(f"  {fov}° {name:12s} distance {d:.0f} m vs {seed['distance_m']:.0f} m "
                         f"({100 * (d / seed['distance_m'] - 1):+.0f} %), time {mmss(t)} vs "
                         f"{mmss(seed['mission_time_s'])} ({100 * (t / seed['mission_time_s'] - 1):+.0f} %)")
    return lines


def differences(scenario: Scenario, outcomes: list) -> str:
    """Why our Table 5.3 differs from the seed's: this run's own figures beside the
    seed's, then the reasons, which are general (they state no figure of the run)."""
    ours = _ours_vs_seed(scenario, outcomes)
    head = ["This run beside the seed's Table 5.3 (ours vs seed):", *(ours or ["  no flight completed"])]
    return "\n".join(head) + "\n\n" + REASONS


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
