"""Camera models for pixels-on-target (Sec. 5.1, Table 5.2)."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Camera:
    """A nadir, body-fixed pinhole camera. `fov_deg` is the horizontal field of view
    across `width_px`; the vertical one follows from the aspect ratio."""

    name: str
    fov_deg: float
    width_px: int
    height_px: int

    @property
    def vfov_deg(self) -> float:
        half = math.atan(math.tan(math.radians(self.fov_deg) / 2) * self.height_px / self.width_px)
        return math.degrees(2 * half)

    @property
    def focal_px(self) -> float:
        return (self.width_px / 2) / math.tan(math.radians(self.fov_deg) / 2)


THERMAL_46 = Camera("thermal-640x512-46deg", 46.0, 640, 512)
VISUAL_85 = Camera("visual-8000x6000-85deg", 85.0, 8000, 6000)
CAMERAS = {"thermal": THERMAL_46, "visual": VISUAL_85}


def camera_for_fov(fov_deg: float) -> Camera | None:
    """The known camera whose field of view is `fov_deg` (46: thermal, 85: visual), else None."""
    return next((c for c in CAMERAS.values() if math.isclose(c.fov_deg, fov_deg)), None)


def camera_record(camera: Camera) -> dict:
    """The camera as a JSON object (a .plan's "flighttest" block, the recording's flight.camera)."""
    return {"name": camera.name, "fov_deg": camera.fov_deg, "width_px": camera.width_px,
            "height_px": camera.height_px}


def camera_from_record(record) -> Camera:
    """A Camera from camera_record's object; ValueError naming the field that is wrong."""
    if not isinstance(record, dict):
        raise ValueError(f"expected an object with name, fov_deg, width_px, height_px, got {record!r}")
    fov, width, height = record.get("fov_deg"), record.get("width_px"), record.get("height_px")
    if not (isinstance(fov, (int, float)) and not isinstance(fov, bool) and 0 < fov < 180):
        raise ValueError(f"fov_deg: expected degrees within 0..180 (exclusive), got {fov!r}")
    for key, value in (("width_px", width), ("height_px", height)):
        if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
            raise ValueError(f"{key}: expected a positive whole number of pixels, got {value!r}")
    return Camera(str(record.get("name", "camera")), float(fov), width, height)


CAPTURE_MODES = ("video", "photo", "distance", "none")


@dataclass(frozen=True)
class Capture:
    """What the camera does during a mission (the mission file's camera items).

    "video": record from the first waypoint's leg to the last waypoint; "photo": one
    still at every waypoint marked `photo` (after its hold); "distance": a still every
    `trigger_distance_m` flown from the first waypoint to the last, as QGroundControl's
    survey triggers a camera along its transects; "none": no camera or gimbal items."""

    mode: str = "none"
    trigger_distance_m: float = 0.0

    def __post_init__(self):
        if self.mode not in CAPTURE_MODES:
            raise ValueError(f"capture mode must be one of {', '.join(CAPTURE_MODES)}, got {self.mode!r}")
        if self.mode == "distance" and not (math.isfinite(self.trigger_distance_m) and self.trigger_distance_m > 0):
            raise ValueError(f"trigger distance must be a positive number of metres, got {self.trigger_distance_m!r}")


def trigger_distance_m(altitude_m: float, alpha_deg: float, front_overlap: float) -> float:
    """Distance between stills along a transect: the ground footprint's diameter at
    `altitude_m` under the conic FOV of Sec. 3.1.1 (2 z tan(alpha / 2)) times
    (1 - front overlap), the spacing QGroundControl's survey triggers at."""
    return 2.0 * altitude_m * math.tan(math.radians(alpha_deg) / 2.0) * (1.0 - front_overlap)
