"""Detection / recognition / identification (DRI) pixels-on-target (Sec. 5.1, Table 5.2).

The seed drew bounding boxes around each target in the flight videos and compared the
box's larger side with Mesnik's DRI thresholds. Here the box is computed: every pose
sample projects a grid of points on the target's top face through a nadir, body-fixed
pinhole camera; the points that are in frame and in line of sight past the polyhedra
span a box in the image, and its larger side is the pixels-on-target of that sample.
Like the seed's hand-drawn boxes the box is aligned with the image, so a target seen
diagonally (yaw) spans up to √2 times its side. The best sample over the flight decides
the target's class.

Which poses count is what the camera recorded (`camera_views`): the stills of a photo
or trigger-by-distance mission (/camera/capture: each CAMERA_IMAGE_CAPTURED at its
geotag and the camera's attitude — a gimbal pointing down — or, from an autopilot that
sends only CAMERA_TRIGGER, the vehicle's pose then); the track while the video was on
(/camera/status); the whole track when the recording has neither (a camera that was not
heard: the old, optimistic assumption).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.occlusion import line_of_sight
from planner.geometry.proxy import GeoOrigin, ProxyMap
from planner.vehicle.camera import Camera

from .errors import LogError
from .flightlog import FlightLog
from .targets import Target
from .track import attitude_at, home_origin, positions_enu

DRI_CLASSES = ("undetectable", "detectable", "recognizable", "identifiable")

# Line pairs (cycles) across the target that each task needs at 50 % probability. The
# cited criteria [72] are not reachable offline; these are the counts that reproduce the
# seed's 6 / 24 / 50 px with Table 5.2's factors: detection 1.5 and recognition 6 cycles
# (the revised Johnson values) and identification 12.8 (twice Johnson's 6.4).
MESNIK_CYCLES = (1.5, 6.0, 12.8)


@dataclass(frozen=True)
class DriThresholds:
    """Minimum pixels across a target for each DRI task."""

    detect: int
    recognize: int
    identify: int

    def classify(self, pixels: float) -> str:
        if pixels >= self.identify:
            return "identifiable"
        if pixels >= self.recognize:
            return "recognizable"
        if pixels >= self.detect:
            return "detectable"
        return "undetectable"


def mesnik_thresholds(*, lens: float = 0.82, atmospheric: float = 1.0,
                      low_light_noise: float = 0.9, kell: float = 0.7,
                      cycles: Sequence[float] = MESNIK_CYCLES) -> DriThresholds:
    """Pixels = ceil(2 · cycles / (lens · atmospheric · low_light_noise · kell)).

    Two pixels resolve one cycle (Nyquist); each factor in (0, 1] is the share of that
    ideal resolution the real chain keeps (lens MTF, air, low-light noise, and the Kell
    factor of a sampled sensor), so the pixel count grows by their product's inverse.
    Table 5.2's factors give 6, 24 and 50."""
    factors = {"lens": lens, "atmospheric": atmospheric, "low_light_noise": low_light_noise,
               "kell": kell}
    for name, value in factors.items():
        if not 0.0 < value <= 1.0:
            raise LogError(f"DRI factor {name} must be in (0, 1], got {value}")
    if len(cycles) != 3 or any(c <= 0 for c in cycles):
        raise LogError(f"DRI cycles must be three positive numbers, got {tuple(cycles)}")
    keep = lens * atmospheric * low_light_noise * kell
    # The tiny tolerance keeps an exact product (e.g. 2 cycles / 0.5) from rounding up.
    return DriThresholds(*(math.ceil(2.0 * c / keep - 1e-9) for c in cycles))


@dataclass(frozen=True)
class TargetResult:
    """One target over one flight. `pixels` and `dri_class` come from the best sample;
    `best_*` say when and where it was (vehicle position, local ENU of the map frame);
    `visible_fraction` is the share of the target in frame and in line of sight then.
    `in_frame_s` / `seen_s`: vehicle time with any of the target in frame / seen.
    `position`: the target's top-face centre in the analysis frame; `box_px`: the image
    box (width x height, px) at the best sample, as Table 5.2 lists them. `seen_stills`:
    how many stills saw any of it (DRI from stills, where a pose stands for no time)."""

    target: Target
    position: tuple[float, float, float]
    pixels: float
    dri_class: str
    best_t_s: float | None
    best_position: tuple[float, float, float] | None
    best_range_m: float | None
    visible_fraction: float
    in_frame_s: float
    seen_s: float
    box_px: tuple[float, float] = (0.0, 0.0)
    seen_stills: int = 0

    def as_dict(self) -> dict:
        return {"name": self.target.name, "kind": self.target.kind,
                "occlusion": self.target.occlusion, "position": self.position, "pixels": round(self.pixels, 2),
                "box_px": tuple(round(b, 1) for b in self.box_px),
                "dri_class": self.dri_class, "best_t_s": self.best_t_s,
                "best_position": self.best_position, "best_range_m": self.best_range_m,
                "visible_fraction": round(self.visible_fraction, 3),
                "in_frame_s": round(self.in_frame_s, 2), "seen_s": round(self.seen_s, 2),
                "seen_stills": self.seen_stills}


def body_axes_enu(rpy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and down body axes in ENU for (n, 3) roll, pitch, yaw (rad,
    aerospace ZYX order, yaw from north)."""
    r, p, y = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    # Columns of R_nb (body -> NED), then NED (n, e, d) -> ENU (e, n, -d).
    fwd_ned = np.column_stack([cy * cp, sy * cp, -sp])
    right_ned = np.column_stack([cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr])
    down_ned = np.column_stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr])
    to_enu = lambda v: np.column_stack([v[:, 1], v[:, 0], -v[:, 2]])  # noqa: E731
    return to_enu(fwd_ned), to_enu(right_ned), to_enu(down_ned)


def camera_axes_enu(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image-up, image-right and optical axes in ENU for (n, 4) camera quaternions (w, x,
    y, z; camera -> NED, MAVLink's camera frame: x along the optical axis, y to the
    image's right, z to its bottom), in the order body_axes_enu gives a nadir camera's."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    optical = np.column_stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    right = np.column_stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])
    bottom = np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    to_enu = lambda v: np.column_stack([v[:, 1], v[:, 0], -v[:, 2]])  # noqa: E731
    return to_enu(-bottom), to_enu(right), to_enu(optical)


@dataclass(frozen=True, eq=False)
class CameraViews:
    """The poses the camera saw from: vehicle times `t`, positions `pos` (k, 3) in the
    analysis frame, the camera `axes` (image up, image right, optical axis; each (k, 3)),
    `dt` the time each pose stands for (0 for a still) and `source` in words."""

    t: np.ndarray
    pos: np.ndarray
    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    dt: np.ndarray
    source: str
    stills: bool = False


def camera_views(log: FlightLog, origin: GeoOrigin) -> CameraViews:
    """The recorded stills, else the track while video was recording, else the whole
    track (module docstring); LogError when no position was recorded at all."""
    stills = _stills(log, origin)
    if stills is not None:
        return stills
    t, pos = positions_enu(log, origin)
    if len(t) == 0:
        raise LogError(f"{log.path.name}: no usable global position samples")
    source = f"the whole track ({len(t)} poses; no camera capture recorded)"
    status = log.channel("/camera/status")
    if status is not None and "video_on" in status:
        # The state each status message announced holds until the next one.
        idx = np.searchsorted(status.t, t, side="right") - 1
        on = np.where(idx >= 0, status["video_on"][np.maximum(idx, 0)].astype(bool), False)
        dt_all = np.diff(t, append=t[-1])
        source = f"the track while video recorded ({float(dt_all[on].sum()):.0f} s, {int(on.sum())} poses)"
        t, pos = t[on], pos[on]
    rpy = attitude_at(log, t)
    axes = body_axes_enu(rpy if rpy is not None else np.zeros((len(t), 3)))
    return CameraViews(t, pos, axes, np.diff(t, append=t[-1]) if len(t) else np.zeros(0), source)


def _stills(log: FlightLog, origin: GeoOrigin) -> CameraViews | None:
    """The camera's geotagged stills (CAMERA_IMAGE_CAPTURED), else the autopilot's
    triggers (CAMERA_TRIGGER, at the vehicle's pose); None when neither was recorded."""
    ch = log.channel("/camera/capture")
    if ch is None or "source" not in ch:
        return None
    lla = np.column_stack([ch["lat_deg"], ch["lon_deg"], ch["alt_amsl_m"]]).astype(float)
    for source in ("CAMERA_IMAGE_CAPTURED", "CAMERA_TRIGGER"):
        rows = np.flatnonzero((ch["source"] == source) & np.isfinite(lla).all(axis=1))
        if len(rows):
            break
    else:
        return None
    t, pos = ch.t[rows], geodetic_to_enu(origin, lla[rows])
    rpy = attitude_at(log, t)
    fwd, right, down = body_axes_enu(rpy if rpy is not None else np.zeros((len(t), 3)))
    q = np.column_stack([ch[k][rows] for k in ("qw", "qx", "qy", "qz")]).astype(float) \
        if all(k in ch for k in ("qw", "qx", "qy", "qz")) else np.full((len(t), 4), np.nan)
    known = np.isfinite(q).all(axis=1) & (np.abs(q).sum(axis=1) > 0)
    if known.any():   # the camera's own attitude (a gimbal); else a nadir camera fixed to the body
        cam = camera_axes_enu(q[known])
        for axis, c in zip((fwd, right, down), cam):
            axis[known] = c
    return CameraViews(t, pos, (fwd, right, down), np.zeros(len(t)),
                       f"{len(t)} still{'s' if len(t) != 1 else ''} ({source})", stills=True)


def target_points(target: Target, xy: tuple[float, float], grid: int) -> np.ndarray:
    """(grid², 3) points on the target's top face, edges included."""
    gx = xy[0] + np.linspace(-target.width_m / 2, target.width_m / 2, grid)
    gy = xy[1] + np.linspace(-target.length_m / 2, target.length_m / 2, grid)
    X, Y = np.meshgrid(gx, gy)
    return np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, target.height_m)])


def project(camera: Camera, pos: np.ndarray, axes, pts: np.ndarray):
    """Image coordinates (u across the width, v along the height, px from the centre)
    of `pts` (m, 3) from every pose (k, 3); returns u, v (k, m) and in-frame (k, m)."""
    fwd, right, down = axes
    d = pts[None, :, :] - pos[:, None, :]
    depth = np.einsum("kmi,ki->km", d, down)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.focal_px * np.einsum("kmi,ki->km", d, right) / depth
        v = camera.focal_px * np.einsum("kmi,ki->km", d, fwd) / depth
    in_frame = (depth > 0) & (np.abs(u) <= camera.width_px / 2) & (np.abs(v) <= camera.height_px / 2)
    return u, v, in_frame


def may_see(camera: Camera, pos: np.ndarray, down: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """(k,) whether any point within `radius` of `centre` can lie in the image from each
    pose: within the frame's half-diagonal angle of the optical axis `down`, widened by
    the angle the ball subtends. Conservative: every pose that sees a point passes."""
    d = centre - pos
    dist = np.linalg.norm(d, axis=1)
    half_diagonal = math.atan(math.hypot(camera.width_px, camera.height_px) / 2 / camera.focal_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        widen = np.arcsin(np.clip(radius / dist, 0.0, 1.0))
        cos_off = np.einsum("ki,ki->k", d, down) / dist
    limit = np.minimum(half_diagonal + widen + 1e-9, math.pi)
    return (dist <= radius) | (cos_off >= np.cos(limit))


def _span(coord: np.ndarray, seen: np.ndarray) -> np.ndarray:
    hi = np.where(seen, coord, -np.inf).max(axis=1)
    lo = np.where(seen, coord, np.inf).min(axis=1)
    return np.where(seen.any(axis=1), hi - lo, 0.0)


def _target_xy(target: Target, origin: GeoOrigin, in_map_frame: bool) -> tuple[float, float]:
    if in_map_frame or target.lat_deg is None or target.lon_deg is None:
        return target.x, target.y
    e = geodetic_to_enu(origin, np.array([[target.lat_deg, target.lon_deg, origin.ground_amsl_m]]))
    return float(e[0, 0]), float(e[0, 1])


def target_centre(target: Target, origin: GeoOrigin, in_map_frame: bool) -> np.ndarray:
    """Where DRI places the target: its top face's centre in the analysis frame."""
    x, y = _target_xy(target, origin, in_map_frame)
    return np.array([x, y, target.height_m])


def dri_table(log: FlightLog, targets: Sequence[Target], camera: Camera,
              proxy: ProxyMap | None, *, thresholds: DriThresholds | None = None,
              grid: int = 5, views: CameraViews | None = None) -> list[TargetResult]:
    """Best pixels-on-target and DRI class of every target over the flight.

    Targets are placed by x, y in `proxy`'s frame; without a proxy, by lat/lon about the
    launch point (nothing occludes then). A target never in frame, or only ever behind
    polyhedra, is undetectable with pixels 0. Without recorded attitude the vehicle is
    taken as level, heading north. `views`: the poses to judge (default camera_views)."""
    thresholds = thresholds or mesnik_thresholds()
    origin = proxy.origin if proxy is not None else home_origin(log)
    if origin is None:
        raise LogError(f"{log.path.name}: no global position recorded: cannot place the camera")
    views = views or camera_views(log, origin)
    t, pos, axes, dt = views.t, views.pos, views.axes, views.dt
    occluders = proxy is not None and len(proxy.polyhedra) > 0
    results = []
    for target in targets:
        centre = target_centre(target, origin, proxy is not None)
        pts = target_points(target, tuple(centre[:2]), grid)
        ranges = np.linalg.norm(pos - centre, axis=1)
        where = tuple(float(c) for c in centre)
        # Only the poses whose view cone can hold a point of the target are projected:
        # on a survey that is a small share of the flight.
        k = np.flatnonzero(may_see(camera, pos, axes[2], centre, 0.5 * math.hypot(target.width_m, target.length_m)))
        u, v, in_frame = project(camera, pos[k], tuple(a[k] for a in axes), pts)
        seen = in_frame.copy()
        rows = np.flatnonzero(in_frame.any(axis=1))
        if occluders and len(rows):
            seen[rows] = line_of_sight(proxy, pos[k[rows]], pts, mask=in_frame[rows])
        box_w, box_h = _span(u, seen), _span(v, seen)
        pixels = np.maximum(box_w, box_h)
        seen_any = seen.any(axis=1)
        in_frame_s, seen_s = float(dt[k[rows]].sum()), float(dt[k[seen_any]].sum())
        stills = int(seen_any.sum()) if views.stills else 0
        if not len(k) or pixels.max() <= 0:
            results.append(TargetResult(target, where, 0.0, "undetectable", None, None, None, 0.0,
                                        in_frame_s, seen_s))
            continue
        # A level pinhole sees the same span from anywhere at one height: among equal
        # spans, the best sample sees most of the target, then from nearest.
        tied = np.flatnonzero(pixels >= pixels.max() - 1e-6)
        j = int(tied[np.lexsort((ranges[k[tied]], -seen[tied].mean(axis=1)))[0]])
        best = int(k[j])
        results.append(TargetResult(
            target, where, float(pixels[j]), thresholds.classify(pixels[j]), float(t[best]),
            tuple(float(c) for c in pos[best]), float(ranges[best]), float(seen[j].mean()),
            in_frame_s, seen_s, (float(box_w[j]), float(box_h[j])), stills))
    return results
