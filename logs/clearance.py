"""Clearance of a recorded track from the map's trees: how close the flown path came to
any polyhedron and whether it went inside one — the check a flight on a real autopilot
(whose simulated world has no trees) gets after the fact.

The airborne fixes (takeoff to landing) are joined into a polyline, except across gaps
of more than MAX_FIX_GAP_S (where the vehicle flew is unknown there), and measured with
the planner's exact segment-to-polyhedron distance (planner.geometry.clearance). A fix inside a
polyhedron counts its share of time as time inside, and its distance to the nearest
face as depth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.geometry.clearance import inside, path_clearance, segment_triangle_distance, solids_of
from planner.geometry.proxy import ProxyMap
from planner.geometry.terrain import ground_amsl

from .flightlog import FlightLog
from .track import flight_window, positions_enu

MAX_FIX_GAP_S = 1.0


@dataclass(frozen=True)
class TrackClearance:
    """min_m: least distance of the flown path to any polyhedron (0 where it entered
    one; inf without polyhedra), nearest: that polyhedron's name, at_s: when; inside_s:
    time the vehicle's fixes were inside a polyhedron, depth_m: how deep the deepest
    was, first_inside_s: when it first was (None if never), entered: names."""

    min_m: float
    nearest: str | None
    at_s: float | None
    inside_s: float
    depth_m: float
    first_inside_s: float | None
    entered: tuple[str, ...]

    @property
    def penetrated(self) -> bool:
        return self.inside_s > 0.0 or self.min_m <= 0.0

    def as_dict(self) -> dict:
        return {"min_clearance_m": self.min_m if math.isfinite(self.min_m) else None,
                "nearest_polyhedron": self.nearest, "at_s": self.at_s, "inside_trees_s": self.inside_s,
                "max_depth_m": self.depth_m, "first_inside_s": self.first_inside_s,
                "entered": list(self.entered)}

    def describe(self) -> str:
        if not self.penetrated:
            return f"min clearance {self.min_m:.2f} m ({self.nearest})"
        return (f"inside {', '.join(self.entered) or self.nearest} for {self.inside_s:.1f} s from "
                f"t={self.first_inside_s or self.at_s or 0.0:.1f} s, up to {self.depth_m:.2f} m deep")


def track_clearance(log: FlightLog, proxy: ProxyMap) -> TrackClearance | None:
    """The flight's clearance from `proxy`'s polyhedra, None without an airborne track."""
    window = flight_window(log)
    t, xyz = positions_enu(log, proxy.origin)
    if window is None or not len(t):
        return None
    keep = (t >= window.takeoff_s) & (t <= window.landing_s)
    t, xyz = t[keep], xyz[keep]
    if not len(t):
        return None
    # Heights above the ground under each fix (the map's terrain, where it has one), as
    # the polyhedra's are.
    xyz[:, 2] += proxy.origin.ground_amsl_m - np.asarray(
        ground_amsl(proxy.terrain, proxy.origin.ground_amsl_m, xyz[:, :2])).reshape(-1)
    names = [p.name or f"polyhedron {i}" for i, p in enumerate(proxy.polyhedra)]
    best, nearest, at = math.inf, None, None
    pieces = np.split(np.arange(len(t)), np.flatnonzero(np.diff(t) > MAX_FIX_GAP_S) + 1)
    for piece in pieces:
        report = path_clearance(xyz[piece], proxy, horizon=0.0)
        if report.polyhedron is not None and report.min_m < best:
            best, nearest = report.min_m, names[report.polyhedron]
            at = float(t[piece[min(report.leg, len(piece) - 1)]])
    within = inside(xyz, proxy)
    rows = np.flatnonzero(within >= 0)
    share = np.diff(t, append=t[-1]) if len(t) > 1 else np.zeros(1)
    share = np.minimum(share, MAX_FIX_GAP_S)
    depth = 0.0
    solids = solids_of(proxy)
    for row in rows:
        poly = within[row]
        tris = solids.tri[solids.start[poly]:solids.start[poly + 1]]
        p = np.repeat(xyz[row][None, :], len(tris), axis=0)
        depth = max(depth, float(segment_triangle_distance(p, p, tris).min()))
    entered = tuple(dict.fromkeys(names[i] for i in within[rows]))
    return TrackClearance(min_m=0.0 if len(rows) else best, nearest=nearest, at_s=at,
                          inside_s=float(share[rows].sum()), depth_m=depth,
                          first_inside_s=float(t[rows[0]]) if len(rows) else None, entered=entered)
