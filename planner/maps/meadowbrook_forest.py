"""The seeded synthetic Meadowbrook forest of the seed's Chapter 5 rehearsal
(scenarios/meadowbrook.py), a map generator beside planner/maps/generators.py: it stands in
for the 2017 King County LiDAR survey, which is not available offline.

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
from typing import NamedTuple

import numpy as np
from shapely.geometry import Polygon, box

from ..geometry.geodesy import geodetic_to_enu
from ..geometry.proxy import GeoOrigin, Polyhedron, ProxyMap


class Site(NamedTuple):
    """A ground target's place in the forest (local metres) and its occlusion level."""

    name: str
    kind: str
    x: float
    y: float
    width_m: float
    length_m: float
    height_m: float
    occlusion: str
    description: str


# Table 5.1's area
AREA_M2 = 17_066.0
LAT_BOUNDS = (47.517240, 47.518224)
LON_BOUNDS = (-121.807286, -121.805195)
GROUND_AMSL_M = 126.9
TREE_TOP_AMSL_M = 156.8
EPSILON_M = 2.77

ORIGIN = GeoOrigin(LAT_BOUNDS[0], LON_BOUNDS[0], GROUND_AMSL_M)
TOP_INSET_M = 0.1
COVER = 0.38
MIN_GAP_M = 2.5
CROWN_SIDE_M = (10.0, 24.0)


# Sizes: a lying teenager on a blanket, seated and standing adults, a standing child,
# a pair of styrofoam wings (about 1.8 m span), a white blanket and a shower curtain.
# name, kind, x, y (m), width, length, height (m), occlusion (Fig. 5.1), what it is
MEADOWBROOK_SITES = (
    Site("A", "person", 42.0, 80.0, 0.6, 1.7, 0.3, "heavy", "teenager lying on a red-and-white blanket"),
    Site("B", "person", 76.0, 58.0, 0.7, 0.9, 1.0, "partial", "adult sitting"),
    Site("C", "person", 112.0, 28.0, 0.4, 0.3, 1.3, "none", "child standing"),
    Site("D", "object", 30.0, 24.0, 1.8, 0.35, 0.1, "none", "styrofoam UAV wings"),
    Site("E", "person", 122.0, 76.0, 0.6, 0.8, 1.0, "partial", "adult"),
    Site("F", "object", 70.0, 18.0, 2.0, 1.5, 0.05, "none", "white blanket"),
    Site("G", "person", 96.0, 92.0, 0.5, 0.4, 1.75, "heavy", "adult standing"),
    Site("H", "object", 142.0, 44.0, 1.8, 1.8, 0.05, "none", "black-and-white striped shower curtain"),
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


def _site_crowns(site: Site, rng: np.random.Generator) -> list[tuple[float, float, float, float, float]]:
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
    for site in MEADOWBROOK_SITES:
        boxes.extend(_site_crowns(site, rng))
    reserved = [box(s.x - s.length_m / 2, s.y - s.length_m / 2, s.x + s.length_m / 2, s.y + s.length_m / 2)
                .buffer(_RESERVED_M[s.occlusion]) for s in MEADOWBROOK_SITES]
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
                    meta={"source": "synthetic forest in the Table 5.1 bounds (planner/maps/meadowbrook_forest.py)",
                          "seed": seed, "cover": round(covered / area.area, 3)})


def sky_view_fraction(proxy: ProxyMap, x: float, y: float, *, altitude_agl: float = 40.0,
                      max_off_nadir_deg: float = 45.0, rings: int = 8, per_ring: int = 24) -> float:
    """Share of viewpoints at `altitude_agl` within `max_off_nadir_deg` of the zenith
    above (x, y) that see the ground there past the crowns: 1.0 in the open, near 0
    under a closed canopy. Viewpoints are spread evenly in solid angle."""
    from ..geometry.occlusion import line_of_sight

    max_off = math.radians(max_off_nadir_deg)
    views = [(x, y, altitude_agl)]
    for k in range(1, rings + 1):
        off = math.acos(1.0 - (1.0 - math.cos(max_off)) * k / rings)
        r = altitude_agl * math.tan(off)
        views += [(x + r * math.cos(a), y + r * math.sin(a), altitude_agl)
                  for a in np.linspace(0.0, 2 * math.pi, per_ring, endpoint=False)]
    seen = line_of_sight(proxy, np.array(views), np.array([[x, y, 0.2]]))
    return float(seen.mean())
