"""Coverage as flown (issue 22): what a flight's camera covered of its map, from the
recorded positions (logs/dri.camera_views: the stills of a photo or distance-capture
mission, the track while the video recorded, else the whole track) and the camera's
field of view (the plan's alpha, else the recorded camera's FOV).

The positions are judged exactly as recorded (planner.coverage.coverage_check: a face from its
front at >= 5 deg, the ground likewise): coverage as flown is the seen share of the
map's side-face area and open ground together (area-weighted), beside Eq. 4.1 at those
positions, both named by rule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.coverage.coverage import coverage
from planner.coverage.surface_cover import dense_of, sample_pairs, surface_samples
from planner.coverage.visibility import RobustRule
from planner.geometry.proxy import ProxyMap
from planner.geometry.terrain import ground_amsl

from .dri import camera_views
from .errors import LogError
from .flightlog import FlightLog

MIN_INCIDENCE_DEG = 5.0
SPACING_M = 1.0          # coarser than the planner's 0.5 m check: a report reads many flights
MAX_POSITIONS = 5_000    # a long video track is thinned evenly to this many positions


@dataclass(frozen=True)
class FlownCoverage:
    """percent: coverage as flown (side area and open ground seen, area-weighted);
    side/ground: each share; eq41_percent: Eq. 4.1 at the positions; rule: how they
    were judged; positions: how many; source: which positions (camera_views);
    side_seen: per map side face (polyhedron, side) whether a sample of it was seen."""

    percent: float
    side_percent: float
    ground_percent: float
    eq41_percent: float
    rule: str
    positions: int
    source: str
    alpha_deg: float
    face_seen: dict

    def record(self) -> dict:
        return {"percent": self.percent, "side_percent": self.side_percent, "ground_percent": self.ground_percent,
                "eq41_percent": self.eq41_percent, "rule": self.rule, "positions": self.positions,
                "source": self.source, "alpha_deg": self.alpha_deg}


def flown_alpha(log: FlightLog) -> float | None:
    """The camera FOV the flight was planned with (the attached plan's alpha), else the
    recorded camera's."""
    import json

    raw = log.attachments.get("mission.plan")
    if raw is not None:
        try:
            alpha = json.loads(raw)["flighttest"]["meta"]["constraints"]["alpha_deg"]
            if isinstance(alpha, (int, float)) and 0 < alpha < 180:
                return float(alpha)
        except (ValueError, KeyError, TypeError):
            pass
    return float(log.camera.fov_deg) if log.camera is not None else None


def flown_positions(log: FlightLog, proxy: ProxyMap) -> tuple[np.ndarray, str]:
    """(k, 3) the camera positions in the map's frame (z above the ground below), and
    which they are; LogError without positions."""
    views = camera_views(log, proxy.origin)
    pos = np.asarray(views.pos, float)
    if not len(pos):
        raise LogError(f"{log.path.name}: no camera position recorded")
    if len(pos) > MAX_POSITIONS:
        pos = pos[np.linspace(0, len(pos) - 1, MAX_POSITIONS).round().astype(int)]
    rise = ground_amsl(proxy.terrain, proxy.origin.ground_amsl_m, pos[:, :2]) - proxy.origin.ground_amsl_m
    return np.column_stack([pos[:, :2], pos[:, 2] - rise]), views.source


def flown_coverage(log: FlightLog, proxy: ProxyMap | None = None, *, alpha_deg: float | None = None,
                   spacing_m: float = SPACING_M) -> FlownCoverage | None:
    """Coverage as flown over `proxy` (default: the map attached to the recording);
    None when the recording has no map or no FOV."""
    return flown_coverage_of([log], proxy, alpha_deg=alpha_deg, spacing_m=spacing_m)


def flown_coverage_of(logs, proxy: ProxyMap | None = None, *, alpha_deg: float | None = None,
                      spacing_m: float = SPACING_M) -> FlownCoverage | None:
    """Coverage as flown by several recordings together (the sorties of one flight: what
    any of them saw), over `proxy` (default: the first recording's map) with the first's
    FOV; None when there is no map or no FOV."""
    logs = list(logs)
    proxy = proxy if proxy is not None else logs[0].proxy
    alpha = alpha_deg if alpha_deg is not None else flown_alpha(logs[0])
    if proxy is None or alpha is None:
        return None
    flown = [flown_positions(log, proxy) for log in logs]
    positions = np.concatenate([pos for pos, _ in flown])
    source = " + ".join(dict.fromkeys(src for _, src in flown))
    rule = RobustRule(0.0, 0.0, MIN_INCIDENCE_DEG)
    samples = surface_samples(proxy, spacing_m)
    seen = np.zeros(len(samples.xyz), bool)
    _, cols = sample_pairs(proxy, positions, samples, np.tan(np.radians(alpha) / 2), rule)
    seen[cols] = True
    dense = dense_of(proxy, samples, seen, "as flown")
    total = samples.area.sum()
    percent = 100.0 * float((samples.area * seen).sum() / total) if total > 0 else 100.0
    eq41 = coverage(proxy, positions, alpha, rule=rule)
    face_seen = {(int(p), int(s)): bool(ok) for p, s, ok in zip(eq41.face_polyhedron, eq41.face_side, eq41.face_seen)}
    return FlownCoverage(percent, 100 * dense.side_fraction, 100 * dense.ground_fraction, eq41.percent,
                         f"exact recorded positions, faces from the front at >= {MIN_INCIDENCE_DEG:g} deg",
                         len(positions), source, float(alpha), face_seen)


def mcap_reader(path: str, proxy: ProxyMap, args) -> tuple[np.ndarray, float | None, str]:
    """`flighttest coverage`'s reader of a recording (flighttest/cli/coverage.py): its
    camera positions, alpha, what."""
    from .flightlog import read_flight

    log = read_flight(path)
    positions, source = flown_positions(log, proxy)
    return positions, flown_alpha(log), f"{len(positions)} camera positions as flown ({source})"


SEEN_RGB, UNSEEN_RGB = (67, 160, 71), (229, 57, 53)


def coloured_faces(proxy: ProxyMap, flown: FlownCoverage) -> tuple[np.ndarray, np.ndarray]:
    """(t, 3, 3) the map's side faces as triangles (two a face, lifted 5 cm outward so
    they show over the polyhedra) and (t, 3) their colours: seen as flown (a position
    saw the whole face from its front) green, else red; for review."""
    tris, colours = [], []
    for p, ph in enumerate(proxy.polyhedra):
        b, t = np.asarray(ph.bottom, float), np.asarray(ph.top, float)
        for i in range(ph.n):
            j = (i + 1) % ph.n
            quad = np.array([b[i], b[j], t[j], t[i]])
            n = np.cross(quad[1] - quad[0], quad[3] - quad[0])
            quad = quad + 0.05 * n / max(np.linalg.norm(n), 1e-12)
            tris += [quad[[0, 1, 2]], quad[[0, 2, 3]]]
            colours += [SEEN_RGB if flown.face_seen.get((p, i)) else UNSEEN_RGB] * 2
    return np.array(tris).reshape(-1, 3, 3), np.array(colours, np.uint8).reshape(-1, 3)
