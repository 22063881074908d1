"""The autopilot's parameters over MAVLink, before takeoff: read them all, set those a
parameter file asks for, and record the full set in the flight's MCAP as the shared
contract says (docs/mcap-format.md): an attachment `autopilot.params` in QGroundControl
`.params` format and a metadata record `params` (count, source, autopilot, version).

MAVSDK's param plugin does the MAVLink parameter protocol: PARAM_REQUEST_LIST, then
PARAM_REQUEST_READ by index for any it missed (its retries), the PX4 bytewise or the
ArduPilot cast encoding of integers by the autopilot's type; PARAM_SET waits for the
PARAM_VALUE echo."""
from __future__ import annotations

import asyncio
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.param import ParamAsync

from planner.vehicle.paramfile import ParamLine, ParamValue, checked_request, format_qgc_params, read_param_lines

from .recorder import Recorder

ATTACHMENT = "autopilot.params"
READ_TRIES = 3          # a whole-list read that fails (a lossy link) is asked again this often


@dataclass(frozen=True)
class ParamRequest:
    """A parameter file to set before upload (`fly --params FILE`): its lines, checked
    against the vehicle's own list once connected; `ranges` per autopilot (what the
    harness knows of each parameter's range: PX4's definitions)."""

    where: str
    lines: tuple[ParamLine, ...]
    ignore_unknown: bool = False
    ranges: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: Path, *, ignore_unknown: bool = False, ranges=None) -> "ParamRequest":
        return cls(str(path), tuple(read_param_lines(Path(path))), ignore_unknown, ranges or {})

    def check(self, known: dict[str, ParamValue], autopilot: str = "") -> tuple[dict[str, ParamValue], list[str]]:
        """(what to set, the unknown names skipped); ParamFileError naming the line."""
        return checked_request(list(self.lines), known, where=self.where, ranges=self.ranges.get(autopilot),
                               ignore_unknown=self.ignore_unknown)


def skipped_note(skipped: list[str]) -> str:
    """What --params-ignore-unknown left out, for the flight's parameters event: how many
    names the vehicle lacks and how many it types otherwise, the first few named."""
    if not skipped:
        return ""
    typed = [s for s in skipped if " (" in s]
    head = f", {len(skipped) - len(typed)} unknown skipped" if not typed else \
        f", {len(skipped)} skipped ({len(skipped) - len(typed)} unknown, {len(typed)} typed otherwise)"
    return f"{head} ({', '.join(skipped[:5])}{', ...' if len(skipped) > 5 else ''})"


class ParamSetFailed(RuntimeError):
    """The vehicle refused or did not echo a parameter it was asked to set."""


async def read_all(param: ParamAsync) -> dict[str, ParamValue]:
    """Every parameter the vehicle has, sorted by name, typed as it reports them."""
    for attempt in range(READ_TRIES):
        try:
            every = await param.get_all_params()
            break
        except Exception:   # MAVSDK gives up on a list it could not complete: ask again
            if attempt == READ_TRIES - 1:
                raise
            await asyncio.sleep(0.5)
    params = {p.name: ParamValue(float(p.value), True) for p in every.int_params}
    params.update({p.name: ParamValue(float(p.value), False) for p in every.float_params})
    return dict(sorted(params.items()))


async def set_all(param: ParamAsync, wanted: dict[str, ParamValue],
                  have: dict[str, ParamValue]) -> dict[str, ParamValue]:
    """Set the parameters of `wanted` whose value differs from `have` (what the vehicle
    has); returns `have` with the new values (each one echoed by the vehicle)."""
    now = dict(have)
    for name, p in wanted.items():
        if name in now and same_value(now[name].value, p.value):
            continue
        try:
            if p.is_int:
                await param.set_param_int(name, int(p.value))
            else:
                await param.set_param_float(name, float(p.value))
        except Exception as exc:
            raise ParamSetFailed(f"setting {name} = {p.value:g} failed: {getattr(exc, 'result', exc)}") from None
        now[name] = p
    return now


def same_value(a: float, b: float) -> bool:
    """Equal as the wire carries them: a dump's 0.15000001 is the REAL32 of 0.15."""
    return a == b or struct.pack("<f", a) == struct.pack("<f", b)


async def firmware_version(system) -> str:
    """The flight software version AUTOPILOT_VERSION reports ("1.16.0"; "" if none)."""
    try:
        v = await asyncio.wait_for(InfoAsync(system).get_version(), 5.0)
    except Exception:
        return ""
    return f"{v.flight_sw_major}.{v.flight_sw_minor}.{v.flight_sw_patch}"


def record(recorder: Recorder, params: dict[str, ParamValue], *, source: str, autopilot: str,
           version: str, header: tuple[str, ...] = (), system_id: int = 1, component_id: int = 1) -> None:
    """The full parameter set into the recording (the shared contract's names)."""
    lines = (f"{autopilot} {version}".strip() + f": {len(params)} parameters read over {source}", *header)
    text = format_qgc_params(params, header=lines, system_id=system_id, component_id=component_id)
    recorder.attach(ATTACHMENT, text.encode(), media_type="text/plain")
    recorder.metadata("params", {"count": str(len(params)), "source": source,
                                 "autopilot": autopilot, "version": version})
