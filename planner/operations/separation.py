"""Planned separation between vehicles flying at once: their planned trajectories
sampled in time (planner/operations/budget.py's time model) and compared pairwise.

Two vehicles are in conflict when, at one moment, both are airborne and they are
closer than HORIZONTAL_M horizontally and VERTICAL_M vertically. Heights are AMSL
(a map's terrain lifts both alike), positions the map's local x, y.

A plan is checked with room for the flight to differ from it: a vehicle may reach a
planned point up to TIMING_SLACK of the operation's time so far (plus TIMING_FLOOR_S)
later than planned, or TIMING_FLOOR_S earlier — the embedded SITL flew sorties 7-10 %
slower than the planner's time model, and a vehicle's next sortie starts only once the
last one has landed — and
its position to within POSITION_MARGIN_M (acceptance radius, tracking). Two planned
positions conflict when their times could be the same moment and they are closer than
the thresholds plus twice that margin, so a plan the check passes keeps its vehicles
apart as flown.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mission.mission import Mission
from .budget import FlightModel

HORIZONTAL_M = 10.0
VERTICAL_M = 5.0
SAMPLE_S = 1.0
TIMING_SLACK = 0.15        # of the time since takeoff
TIMING_FLOOR_S = 5.0
POSITION_MARGIN_M = 1.0
# A vehicle stands on its home pad this long before its start (its SITL up, connected,
# checked): flighttest/operation_flight.py puts it there no earlier.
PAD_LEAD_S = 90.0


@dataclass(frozen=True, eq=False)
class Track:
    """A planned trajectory: knot times (s, operation clock) and positions (x, y, z AMSL)."""

    times: np.ndarray
    positions: np.ndarray

    @property
    def start_s(self) -> float:
        return float(self.times[0])

    @property
    def end_s(self) -> float:
        return float(self.times[-1])

    def at(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 3) positions at times `t` (linear between knots)."""
        return np.column_stack([np.interp(t, self.times, self.positions[:, i]) for i in range(3)])

    def shifted(self, seconds: float) -> "Track":
        return Track(self.times + seconds, self.positions)


@dataclass(frozen=True)
class Conflict:
    """The first moment two tracks (their indices) come too close."""

    a: int
    b: int
    t_s: float
    horizontal_m: float
    vertical_m: float


def track(model: FlightModel, mission: Mission, start_s: float = 0.0) -> Track:
    """The planned trajectory of `mission` taking off `start_s` into the operation, from
    PAD_LEAD_S before it on the pad at home (later than the operation's start only)."""
    times, where = model.timeline(mission)
    lead = min(PAD_LEAD_S, max(start_s, 0.0))
    times = np.concatenate([[-lead], times]) if lead > 0 else times
    where = np.vstack([where[:1], where]) if lead > 0 else where
    return Track(times + start_s, where + [0.0, 0.0, mission.launch_amsl_m])


def pair(a: Track, b: Track, *, horizontal_m: float = HORIZONTAL_M, vertical_m: float = VERTICAL_M,
         sample_s: float = SAMPLE_S, slack: float = TIMING_SLACK,
         margin_m: float = POSITION_MARGIN_M) -> tuple[float | None, float | None]:
    """(the first moment of `a` that may conflict with `b`, or None; the least
    horizontal distance between positions that may be simultaneous and within the
    vertical limit, or None) — see the module docstring for what "may" means: a planned
    moment t is flown within [t - TIMING_FLOOR_S, t + window(t)] (late, hardly early: a
    vehicle is held on the ground until its start)."""
    if a.start_s - TIMING_FLOOR_S > b.end_s + window(b.end_s, slack) or \
            b.start_s - TIMING_FLOOR_S > a.end_s + window(a.end_s, slack):
        return None, None
    ta = np.append(np.arange(a.start_s, a.end_s, sample_s), a.end_s)
    tb = np.append(np.arange(b.start_s, b.end_s, sample_s), b.end_s)
    pa, pb = a.at(ta), b.at(tb)
    wa, wb = window(ta, slack), window(tb, slack)
    lo = np.searchsorted(tb, ta - TIMING_FLOOR_S - float(wb.max()), side="left")
    hi = np.searchsorted(tb, ta + wa + TIMING_FLOOR_S, side="right")
    h_limit, v_limit = horizontal_m + 2 * margin_m, vertical_m + 2 * margin_m
    first, least = None, None
    for i in np.flatnonzero(hi > lo):
        j = np.arange(lo[i], hi[i])
        # these could be the same moment: their flown-time intervals overlap
        j = j[(ta[i] - TIMING_FLOOR_S <= tb[j] + wb[j]) & (tb[j] - TIMING_FLOOR_S <= ta[i] + wa[i])]
        near = np.abs(pb[j, 2] - pa[i, 2]) < v_limit
        if not near.any():
            continue
        horizontal = np.hypot(pb[j[near], 0] - pa[i, 0], pb[j[near], 1] - pa[i, 1])
        low = float(horizontal.min())
        least = low if least is None else min(least, low)
        if first is None and low < h_limit:
            first = float(ta[i])
    return first, least


def window(t, slack: float = TIMING_SLACK):
    """How much later than planned a planned moment `t` (s, operation clock) may be flown."""
    return slack * np.maximum(np.asarray(t, float), 0.0) + TIMING_FLOOR_S


def conflicts(tracks: list[Track], vehicles: list[int] | None = None,
              **limits) -> tuple[list[Conflict], float | None]:
    """Every pair's first conflict and the least horizontal separation over all pairs
    within the vertical limit (None when no two are ever that close vertically);
    `vehicles` (one per track): a vehicle's own sorties are never a pair."""
    found, least = [], None
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            if vehicles is not None and vehicles[i] == vehicles[j]:
                continue
            when, low = pair(tracks[i], tracks[j], **limits)
            if low is not None:
                least = low if least is None else min(least, low)
            if when is not None:
                pa, pb = tracks[i].at(np.array([when]))[0], tracks[j].at(np.array([when]))[0]
                found.append(Conflict(i, j, when, float(np.hypot(*(pa[:2] - pb[:2]))), float(abs(pa[2] - pb[2]))))
    return found, least
