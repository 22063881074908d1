"""Autopilot parameter files: QGroundControl `.params` and ArduPilot `.parm`.

The shared format of a parameter set (the `autopilot.params` attachment of a recording,
docs/mcap-format.md): QGroundControl's text, `#` comment lines, then one tab-separated
line per parameter `vehicle-id component-id name value type`, where type is MAVLink's
MAV_PARAM_TYPE (9 REAL32, 6 INT32, ...). ArduPilot's `.parm` (`NAME,VALUE` or
`NAME VALUE` per line, `#` comments) is read too.

(A minimal version written on the `logs` branch, issue 29; the `params` branch, issue
28, owns this module: same names.)
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

REAL32, INT32 = 9, 6
_INTEGER_TYPES = {1, 2, 3, 4, 5, 6, 7, 8}   # MAV_PARAM_TYPE UINT8 .. INT64


class ParamFileError(ValueError):
    """A parameter file that cannot be read; the message names the file and line."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter: its value and MAVLink type (9 REAL32, 6 INT32, ...)."""

    value: float
    type: int = REAL32

    @property
    def is_integer(self) -> bool:
        return self.type in _INTEGER_TYPES


def _text(path_or_text: str | Path) -> tuple[str, str]:
    if isinstance(path_or_text, Path) or ("\n" not in path_or_text and Path(path_or_text).is_file()):
        path = Path(path_or_text)
        try:
            return path.read_text(errors="replace"), str(path)
        except OSError as exc:
            raise ParamFileError(f"{path}: cannot read ({exc.strerror})") from None
    return path_or_text, "parameters"


def read_params(path_or_text: str | Path) -> dict[str, ParamValue]:
    """Every parameter of a QGC `.params` or ArduPilot `.parm` file (a path, or the text
    itself), in file order. ParamFileError names the line that is not a parameter."""
    text, source = _text(path_or_text)
    out: dict[str, ParamValue] = {}
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split("\t") if "\t" in line else line.replace(",", " ").split()
        try:
            if len(fields) >= 5:           # QGC: vehicle component name value type
                out[fields[2]] = ParamValue(float(fields[3]), int(fields[4]))
            elif len(fields) == 2:         # ArduPilot .parm: name value
                out[fields[0]] = ParamValue(float(fields[1]))
            else:
                raise ValueError(f"{len(fields)} fields")
        except ValueError as exc:
            raise ParamFileError(f"{source}: line {n}: not a parameter ({exc}): {line[:60]!r}") from None
    return out


def format_qgc_params(params: Mapping[str, ParamValue | float], *, vehicle_id: int = 1, component_id: int = 1,
                      header: str = "") -> str:
    """The parameters as a QGroundControl `.params` text (values as QGC writes them:
    integers without a fraction, reals with up to 9 significant digits)."""
    lines = ["# Onboard parameters for Vehicle " + str(vehicle_id)]
    lines += [f"# {h}" for h in header.splitlines() if h]
    lines += ["#", "# Vehicle-Id Component-Id Name Value Type"]
    for name, p in params.items():
        p = p if isinstance(p, ParamValue) else ParamValue(float(p))
        value = str(int(p.value)) if p.is_integer else f"{p.value:.9g}"
        lines.append(f"{vehicle_id}\t{component_id}\t{name}\t{value}\t{p.type}")
    return "\n".join(lines) + "\n"
