"""Ground targets for pixels-on-target (Sec. 5.1, Fig. 5.1): the `targets.json` contract
of docs/mcap-format.md."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.jsontext import JsonTextError, read_text_bounded

from .errors import LogError

KINDS = ("person", "object")
OCCLUSIONS = ("none", "partial", "heavy")


@dataclass(frozen=True)
class Target:
    """A person or object on the ground. x, y: local ENU metres in the map's frame;
    width_m along x (east), length_m along y (north), height_m above the ground."""

    name: str
    x: float
    y: float
    width_m: float
    length_m: float
    height_m: float = 0.0
    kind: str = "object"
    lat_deg: float | None = None
    lon_deg: float | None = None
    occlusion: str = "none"
    description: str = ""

    @property
    def largest_dimension_m(self) -> float:
        return max(self.width_m, self.length_m)


def _number(item: dict, key: str, where: str, *, default: float | None = None) -> float:
    value = item.get(key, default)
    if value is None:
        raise LogError(f"{where}: field {key!r} is missing (targets.json: docs/mcap-format.md)")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LogError(f"{where}: field {key!r} must be a number, got {value!r}")
    return float(value)


def target_from_dict(item: Any, where: str = "target") -> Target:
    """One targets.json entry -> Target; a missing or ill-typed field raises LogError
    naming it."""
    if not isinstance(item, dict):
        raise LogError(f"{where}: expected an object, got {type(item).__name__}")
    name = item.get("name")
    if not isinstance(name, str) or not name:
        raise LogError(f"{where}: field 'name' must be a non-empty string")
    where = f"{where} {name!r}"
    target = Target(
        name=name,
        x=_number(item, "x", where),
        y=_number(item, "y", where),
        width_m=_number(item, "width_m", where),
        length_m=_number(item, "length_m", where),
        height_m=_number(item, "height_m", where, default=0.0),
        kind=str(item.get("kind", "object")),
        lat_deg=None if item.get("lat_deg") is None else _number(item, "lat_deg", where),
        lon_deg=None if item.get("lon_deg") is None else _number(item, "lon_deg", where),
        occlusion=str(item.get("occlusion", "none")),
        description=str(item.get("description", "")),
    )
    if target.width_m <= 0 or target.length_m <= 0 or target.height_m < 0:
        raise LogError(f"{where}: width_m and length_m must be > 0 and height_m >= 0")
    if target.kind not in KINDS:
        raise LogError(f"{where}: field 'kind' must be one of {KINDS}, got {target.kind!r}")
    if target.occlusion not in OCCLUSIONS:
        raise LogError(f"{where}: field 'occlusion' must be one of {OCCLUSIONS}, got {target.occlusion!r}")
    return target


def loads_targets(text: str | bytes, source: str = "targets.json") -> tuple[Target, ...]:
    """Parse a targets.json document (a list of target objects)."""
    try:
        items = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LogError(f"{source}: not valid JSON ({exc})") from None
    if not isinstance(items, list):
        raise LogError(f"{source}: expected a list of targets")
    targets = tuple(target_from_dict(item, f"{source}[{i}]") for i, item in enumerate(items))
    names = [t.name for t in targets]
    if len(set(names)) != len(names):
        raise LogError(f"{source}: target names must be unique, got {names}")
    return targets


MAX_TARGETS_BYTES = 1 << 20   # a few thousand targets


def load_targets(path: str | Path) -> tuple[Target, ...]:
    """A targets.json file, read only if it is a regular file of a targets file's size."""
    path = Path(path)
    try:
        text = read_text_bounded(path, max_bytes=MAX_TARGETS_BYTES, what="targets file")
    except OSError as exc:
        raise LogError(f"{path}: cannot read targets file ({exc.strerror})") from None
    except JsonTextError as exc:
        raise LogError(f"{path}: {exc}") from None
    return loads_targets(text, str(path))


def dumps_targets(targets: tuple[Target, ...] | list[Target]) -> str:
    """The targets.json form of `targets` (what flighttest attaches)."""
    keys = ("name", "kind", "x", "y", "lat_deg", "lon_deg", "width_m", "length_m",
            "height_m", "occlusion", "description")
    return json.dumps([{k: getattr(t, k) for k in keys} for t in targets], indent=1)
