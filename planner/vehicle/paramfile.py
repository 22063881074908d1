"""Autopilot parameter files: QGroundControl `.params` and ArduPilot `.parm`.

QGroundControl `.params` (what it saves, and what a flight record stores as its
`autopilot.params` attachment): `#` comment lines, then one parameter a line,
tab-separated `vehicle-id component-id NAME value type`, type a MAV_PARAM_TYPE (9
REAL32, 6 INT32; ArduPilot's dumps also carry 1-5 for the smaller integers).
ArduPilot `.parm` (its `--defaults` files, Mission Planner's saves): `NAME value` a
line, whitespace or a comma between, `#` comments; no types (every value a number).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..jsontext import JsonTextError, read_text_bounded

REAL32 = 9
INT32 = 6
INT16 = 4
INT8 = 2
INTEGER_TYPES = (1, 2, 3, 4, 5, 6, 7, 8)   # MAV_PARAM_TYPE UINT8 .. INT64
FLOAT_TYPES = (9, 10)                      # REAL32, REAL64


class ParamFileError(ValueError):
    """A parameter file line that is not a parameter; the message names the line."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter: its value, integer or float, and the MAV_PARAM_TYPE it has on the
    wire when that is known and not INT32 / REAL32 (ArduPilot's AP_Int8 / AP_Int16
    parameters say INT8 / INT16 in PARAM_VALUE; its dumps keep that type)."""

    value: float
    is_int: bool = False   # an integer parameter (INT32 on the wire), else REAL32
    type_code: int | None = None   # its MAV_PARAM_TYPE, if the table or file stated one

    @property
    def mav_type(self) -> int:
        """The MAV_PARAM_TYPE the vehicle reports it with."""
        if self.type_code is not None:
            return self.type_code
        return INT32 if self.is_int else REAL32

    def with_value(self, value: float) -> "ParamValue":
        """The same parameter (its type kept) at another value."""
        return ParamValue(float(value), self.is_int, self.type_code)


MAX_PARAM_BYTES = 16 << 20   # an autopilot's whole table is some 50 KiB


def _text(path_or_text: str | Path) -> tuple[str, str]:
    """(text, what to call it in errors). A path is read only if it is a regular file of
    a size a parameter file can be (a FIFO would block the read, a device never end)."""
    if isinstance(path_or_text, Path) or ("\n" not in path_or_text and Path(path_or_text).exists()):
        path = Path(path_or_text)
        try:
            data = read_text_bounded(path, max_bytes=MAX_PARAM_BYTES, what="parameter file", errors="replace")
        except OSError as exc:
            raise ParamFileError(f"{path}: cannot be read ({exc.strerror})") from None
        except JsonTextError as exc:
            raise ParamFileError(f"{path}: {exc}") from None
        return data, str(path)
    return str(path_or_text), "parameter text"


@dataclass(frozen=True)
class ParamLine:
    """One parameter of a file: its value, its type if the file states one (QGC .params;
    None for .parm) and the line it is on."""

    name: str
    value: float
    is_int: bool | None
    line: int
    type_code: int | None = None   # the MAV_PARAM_TYPE a .params line states


def read_param_lines(path_or_text: str | Path) -> list[ParamLine]:
    """The parameters of a `.params` or `.parm` file (a path, or the text itself) in file
    order; which format is told line by line (five tab-separated fields: QGC)."""
    text, where = _text(path_or_text)
    lines = []
    for number, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split("\t")
        is_int: bool | None = None
        code: int | None = None
        if len(fields) == 5:
            name, value, kind = fields[2].strip(), fields[3].strip(), fields[4].strip()
            try:
                code = int(kind)
            except ValueError:
                code = -1
            if code not in INTEGER_TYPES + FLOAT_TYPES:
                raise ParamFileError(f"{where} line {number}: type {kind!r} of {name} is not a MAV_PARAM_TYPE")
            is_int = code in INTEGER_TYPES
        else:
            words = body.replace(",", " ").split()
            if len(words) != 2:
                raise ParamFileError(f"{where} line {number}: {line.strip()!r} is not NAME VALUE "
                                     "(.parm) or the five tab-separated fields of a .params line")
            name, value = words
        try:
            number_value = float(value)
        except ValueError:
            number_value = math.nan
        if not math.isfinite(number_value):
            raise ParamFileError(f"{where} line {number}: {name} = {value!r} is not a finite number")
        if not name or len(name) > 16:
            raise ParamFileError(f"{where} line {number}: {name!r} is not a parameter name (1-16 characters)")
        lines.append(ParamLine(name, number_value, is_int, number, code))
    return lines


def read_params(path_or_text: str | Path) -> dict[str, ParamValue]:
    """A `.params` or `.parm` file as {name: value} in file order (the last of a name
    wins); a .parm value without a type is an integer when written as one."""
    return {p.name: ParamValue(p.value, p.is_int if p.is_int is not None else p.value == int(p.value),
                               _stated_type(p.type_code))
            for p in read_param_lines(path_or_text)}


def _stated_type(code: int | None) -> int | None:
    """A file's type kept only where INT32 / REAL32 would not say it (INT8, INT16, ...)."""
    return None if code in (None, INT32, REAL32) else code


def checked_request(lines: list[ParamLine], known: dict[str, ParamValue], *, where: str,
                    ranges: dict[str, tuple[float, float]] | None = None,
                    ignore_unknown: bool = False) -> tuple[dict[str, ParamValue], list[str]]:
    """The parameters a file asks to set, checked against those a vehicle has (`known`,
    with their types) and their ranges: (what to set, typed as the vehicle has them; the
    unknown names skipped). ParamFileError naming the line: a name the vehicle lacks
    (unless `ignore_unknown`), a type other than the vehicle's (a .params line typed
    otherwise; an integer parameter given a fraction), a value outside its range.

    With `ignore_unknown` (a full dump from another version) a .params line typed otherwise
    is skipped too, listed as "NAME (INT32, here REAL32)": the same name on another version
    can be another parameter (PX4 v1.15's SIH_LOC_LAT0 is an INT32 in 1e-7 degrees, v1.16's a
    REAL32 in degrees), which its value would not fit."""
    wanted: dict[str, ParamValue] = {}
    unknown: list[str] = []
    for p in lines:
        have = known.get(p.name)
        if have is None:
            if ignore_unknown:
                unknown.append(p.name)
                continue
            raise ParamFileError(f"{where} line {p.line}: {p.name} is not a parameter of this vehicle "
                                 "(--params-ignore-unknown skips such names)")
        if ignore_unknown and p.is_int is not None and p.is_int != have.is_int:
            unknown.append(f"{p.name} ({_type_word(p.is_int)}, here {_type_word(have.is_int)})")
            continue
        if (p.is_int is not None and p.is_int != have.is_int) or (have.is_int and p.value != int(p.value)):
            kind = "an integer (INT32)" if have.is_int else "a float (REAL32)"
            raise ParamFileError(f"{where} line {p.line}: {p.name} is {kind} parameter, given "
                                 f"{'INT' if p.is_int else 'REAL'} {p.value:g}")
        lo, hi = (ranges or {}).get(p.name, (-math.inf, math.inf))
        if not lo <= p.value <= hi:
            raise ParamFileError(f"{where} line {p.line}: {p.name} = {p.value:g} is outside its range {lo:g}..{hi:g}")
        wanted[p.name] = have.with_value(p.value)
    return wanted, unknown


def _type_word(is_int: bool) -> str:
    return "INT32" if is_int else "REAL32"


def _format_value(param: ParamValue) -> str:
    if param.is_int:
        return str(int(param.value))
    return repr(float(param.value)) if param.value != int(param.value) else f"{param.value:.1f}"


def format_qgc_params(params: dict[str, ParamValue], *, header: list[str] | tuple[str, ...] = (),
                      system_id: int = 1, component_id: int = 1) -> str:
    """QGroundControl's `.params` text of `params` (in their order), `header` as `#` lines
    before QGC's own column line."""
    lines = [f"# {line}" for line in header]
    lines += ["#", "# Vehicle-Id Component-Id Name Value Type"]
    for name, param in params.items():
        kind = param.mav_type
        lines.append(f"{system_id}\t{component_id}\t{name}\t{_format_value(param)}\t{kind}")
    return "\n".join(lines) + "\n"


def header_lines(path_or_text: str | Path) -> list[str]:
    """The `#` comment lines before the first parameter, without the `# `."""
    text, _ = _text(path_or_text)
    header = []
    for line in text.splitlines():
        if not line.startswith("#"):
            if line.strip():
                break
            continue
        header.append(line[1:].strip())
    return [h for h in header if h and h != "Vehicle-Id Component-Id Name Value Type"]


def differences(a: dict[str, float], b: dict[str, float], *, rel_tol: float = 1e-6) -> dict[str, tuple]:
    """Names whose values differ between two parameter sets (or that one set lacks):
    {name: (value in a or None, value in b or None)}, sorted by name."""
    out = {}
    for name in sorted(set(a) | set(b)):
        x, y = a.get(name), b.get(name)
        if x is None or y is None or not math.isclose(x, y, rel_tol=rel_tol, abs_tol=1e-9):
            out[name] = (x, y)
    return out
