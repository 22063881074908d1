"""JSON text as users hand it to us: bounded in size and depth, every number finite.

Python's json module accepts NaN / Infinity, integers of any length and nesting
until the interpreter's recursion limit; each of those reached our code as a crash
far from the file. `parse_json` refuses them at the door with a message naming the
JSON path (`polyhedra[3].top[2][1]`), and `read_text_bounded` refuses a file too
large to be what it claims before reading it.
"""
from __future__ import annotations

import json
import math
import stat
from pathlib import Path

MAX_DEPTH = 64          # the formats we read nest 5 deep; `meta` may nest further
MAX_NUMBER = 1e15       # beyond this no field of ours is meaningful (metres, degrees, seconds)


class JsonTextError(ValueError):
    """Unusable JSON text; the message names the line or JSON path."""


class _Refused:
    """Stands in for a number we refuse (NaN, Infinity, a 400-digit integer) until the
    path that holds it is known."""

    def __init__(self, problem: str):
        self.problem = problem


def _constant(name: str) -> _Refused:
    return _Refused(f"{name} is not a finite number")


def parse_json(text: str | bytes, *, max_depth: int = MAX_DEPTH, allow_nonfinite: bool = False):
    """The document in `text`; JsonTextError for invalid JSON, nesting deeper than
    `max_depth`, or a number that is not finite, beyond +-MAX_NUMBER or of more than
    16 digits (unless `allow_nonfinite`: then such numbers come back as NaN / +-inf /
    the float, for readers that range-check every field themselves)."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise JsonTextError(f"not UTF-8 text (byte {exc.start})") from None
    try:
        doc = json.loads(text, parse_constant=float if allow_nonfinite else _constant,
                         parse_int=_huge_as_inf if allow_nonfinite else _bounded_int)
    except json.JSONDecodeError as exc:
        raise JsonTextError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise JsonTextError(f"nested deeper than {max_depth} levels") from None
    _check(doc, "", 0, max_depth, allow_nonfinite)
    return doc


def read_text_bounded(path: str | Path, *, max_bytes: int, what: str, errors: str = "strict") -> str:
    """The UTF-8 text of `path`, refused (JsonTextError, or OSError from the file
    system) when not a regular file, larger than `max_bytes` or (unless `errors` says
    how to decode bad bytes, as bytes.decode does) not UTF-8."""
    path = Path(path)
    mode = path.stat().st_mode
    if stat.S_ISDIR(mode):
        raise JsonTextError(f"is a directory, not a {what}")
    if not stat.S_ISREG(mode):   # a FIFO would block the read until a writer came; a device never ends
        raise JsonTextError(f"is not a regular file ({_kind(mode)}), not a {what}")
    size = path.stat().st_size
    if size > max_bytes:
        raise JsonTextError(f"{size / 2**20:.1f} MiB is larger than any {what} this tool reads "
                            f"({max_bytes / 2**20:g} MiB)")
    with path.open("rb") as f:
        data = f.read(max_bytes + 1)  # a device or FIFO may not report its size
    if len(data) > max_bytes:
        raise JsonTextError(f"larger than any {what} this tool reads ({max_bytes / 2**20:g} MiB)")
    try:
        return data.decode("utf-8", errors)
    except UnicodeDecodeError as exc:
        raise JsonTextError(f"not UTF-8 text (byte {exc.start})") from None


def _kind(mode: int) -> str:
    return ("a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else
            "a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode) else "special")


def _bounded_int(digits: str) -> int | _Refused:
    if len(digits.lstrip("-")) > 16:
        return _Refused(f"the {len(digits.lstrip('-'))}-digit integer {digits[:12]}... is out of range")
    return int(digits)


def _huge_as_inf(digits: str) -> int | float:
    if len(digits.lstrip("-")) > 16:
        return -math.inf if digits.startswith("-") else math.inf
    return int(digits)


def _check(value, where: str, depth: int, max_depth: int, allow_nonfinite: bool) -> None:
    if depth > max_depth:
        raise JsonTextError(f"{where or 'the document'}: nested deeper than {max_depth} levels")
    if isinstance(value, _Refused):
        raise JsonTextError(f"{where or 'the document'}: {value.problem}")
    if isinstance(value, float) and math.isfinite(value) and abs(value) > MAX_NUMBER and not allow_nonfinite:
        raise JsonTextError(f"{where or 'the document'}: {value:g} is out of range (|x| <= {MAX_NUMBER:g})")
    if isinstance(value, float) and not math.isfinite(value) and not allow_nonfinite:
        raise JsonTextError(f"{where or 'the document'}: {value} is not a finite number")
    if isinstance(value, dict):
        for key, item in value.items():
            _check(item, f"{where}.{key}" if where else key, depth + 1, max_depth, allow_nonfinite)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check(item, f"{where}[{i}]", depth + 1, max_depth, allow_nonfinite)
