"""Planned separation between vehicles flying at once: their planned trajectories
sampled in time (planner/budget.py's time model) and compared pairwise.

Two vehicles are in conflict when, at one moment, both are airborne and they are
closer than HORIZONTAL_M horizontally and VERTICAL_M vertically. Heights are AMSL
(a map's terrain lifts both alike), positions the map's local x, y.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .budget import FlightModel
from .mission import Mission

HORIZONTAL_M = 10.0
VERTICAL_M = 5.0
SAMPLE_S = 0.5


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
    """The planned trajectory of `mission` taking off `start_s` into the operation."""
    times, where = model.timeline(mission)
    return Track(times + start_s, where + [0.0, 0.0, mission.launch_amsl_m])


def pair(a: Track, b: Track, *, horizontal_m: float = HORIZONTAL_M, vertical_m: float = VERTICAL_M,
         sample_s: float = SAMPLE_S) -> tuple[float | None, float | None]:
    """(time of the first conflict or None, least horizontal distance while within
    `vertical_m` vertically or None) of two tracks over the time both are airborne."""
    start, end = max(a.start_s, b.start_s), min(a.end_s, b.end_s)
    if end < start:
        return None, None
    t = np.append(np.arange(start, end, sample_s), end)
    pa, pb = a.at(t), b.at(t)
    horizontal = np.hypot(pa[:, 0] - pb[:, 0], pa[:, 1] - pb[:, 1])
    close = np.abs(pa[:, 2] - pb[:, 2]) < vertical_m
    if not close.any():
        return None, None
    hit = np.flatnonzero(close & (horizontal < horizontal_m))
    return (float(t[hit[0]]) if len(hit) else None), float(horizontal[close].min())


def conflicts(tracks: list[Track], **limits) -> tuple[list[Conflict], float | None]:
    """Every pair's first conflict and the least horizontal separation over all pairs
    within the vertical limit (None when no two are ever that close vertically)."""
    found, least = [], None
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            when, low = pair(tracks[i], tracks[j], **limits)
            if low is not None:
                least = low if least is None else min(least, low)
            if when is not None:
                pa, pb = tracks[i].at(np.array([when]))[0], tracks[j].at(np.array([when]))[0]
                found.append(Conflict(i, j, when, float(np.hypot(*(pa[:2] - pb[:2]))), float(abs(pa[2] - pb[2]))))
    return found, least
