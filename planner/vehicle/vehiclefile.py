"""A vehicle profile as a TOML file (what `flighttest calibrate` writes and `fly
--vehicle profile.toml` flies): a known profile (`base`) with some of its fields changed
(`[profile]`) and autopilot parameters set at boot (`[params]`, as a defaults file
would), plus `[fit]`, what each value was fitted from (read by people, not by code).

    name = "calibrated-px4-sih"
    base = "px4-sih-quadx"
    [profile]
    cruise_speed_ms = 4.62
    max_accel_ms2 = 2.71
    [params]
    NAV_ACC_RAD = 2.0
    [fit.cruise_speed_ms]
    source = "90th percentile of horizontal ground speed in the air, 2 logs"
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from ..jsontext import JsonTextError, read_text_bounded
from .vehicle import VEHICLES, VehicleProfile

PROFILE_SUFFIX = ".toml"
MAX_VEHICLE_FILE_BYTES = 1 << 20   # a profile is a page of TOML
_NUMERIC = {f.name for f in dataclasses.fields(VehicleProfile) if f.type in ("float", "int")}


class VehicleFileError(ValueError):
    """A profile file that cannot be used; the message names the file and key."""


@dataclass(frozen=True)
class VehicleFile:
    profile: VehicleProfile
    base: str
    changed: Mapping[str, float]
    params: tuple[tuple[str, float], ...] = ()
    fit: Mapping[str, Mapping[str, object]] = dataclasses.field(default_factory=dict)


def is_vehicle_file(name: str) -> bool:
    """Whether `--vehicle NAME` names a profile file rather than a built-in profile."""
    return name.lower().endswith(PROFILE_SUFFIX)


def read_vehicle_file(path: str | Path) -> VehicleFile:
    path = Path(path)
    try:
        doc = tomllib.loads(read_text_bounded(path, max_bytes=MAX_VEHICLE_FILE_BYTES, what="vehicle profile"))
    except OSError as exc:
        raise VehicleFileError(f"{path}: cannot read ({exc.strerror})") from None
    except JsonTextError as exc:   # a FIFO, a device, too large, not UTF-8
        raise VehicleFileError(f"{path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise VehicleFileError(f"{path}: not TOML ({exc})") from None
    base = doc.get("base")
    if base not in VEHICLES:
        raise VehicleFileError(f"{path}: base: {base!r} is not a vehicle profile (one of {', '.join(VEHICLES)})")
    changed = doc.get("profile", {})
    if not isinstance(changed, dict):
        raise VehicleFileError(f"{path}: [profile] must be a table of profile fields")
    for key, value in changed.items():
        if key not in _NUMERIC:
            raise VehicleFileError(f"{path}: profile.{key}: not a numeric field of a vehicle profile "
                                   f"({', '.join(sorted(_NUMERIC))})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise VehicleFileError(f"{path}: profile.{key}: expected a finite number >= 0, got {value!r}")
    params = doc.get("params", {})
    if not isinstance(params, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in params.values()):
        raise VehicleFileError(f"{path}: [params] must map parameter names to finite numbers")
    name = str(doc.get("name") or path.stem)
    fields = {k: (int(v) if k in ("rotor_count", "battery_cells", "px4_autostart") else float(v))
              for k, v in changed.items()}
    profile = dataclasses.replace(VEHICLES[base], name=name, **fields)
    return VehicleFile(profile, base, changed, tuple((str(k), float(v)) for k, v in params.items()),
                       doc.get("fit", {}))


def vehicle_profile(name: str) -> VehicleProfile:
    """A built-in profile by name, or the profile a .toml file describes."""
    if is_vehicle_file(name):
        return read_vehicle_file(name).profile
    return VEHICLES[name]


def vehicle_params(name: str) -> tuple[tuple[str, float], ...]:
    """The boot parameters a profile file sets (none for a built-in profile)."""
    return read_vehicle_file(name).params if is_vehicle_file(name) else ()


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(float(value)) if isinstance(value, float) else str(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_vehicle_file(vf: VehicleFile, header: str = "") -> str:
    lines = [f"# {h}" for h in header.splitlines()]
    lines += [f"name = {_toml_value(vf.profile.name)}", f"base = {_toml_value(vf.base)}", "", "[profile]"]
    lines += [f"{k} = {_toml_value(float(v))}" for k, v in vf.changed.items()]
    lines += ["", "[params]"] + [f"{k} = {_toml_value(float(v))}" for k, v in vf.params]
    for key, record in vf.fit.items():
        lines += ["", f"[fit.{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in record.items()]
    return "\n".join(lines) + "\n"
