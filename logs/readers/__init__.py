"""Readers of the autopilots' own flight logs into the FlightLog every command reads
(the topics and columns of our MCAP recordings, docs/mcap-format.md).

A reader is a small protocol (LogReader): a `name`, `matches(head)` on the file's first
bytes (formats are told by content, never by extension) and `read(path)`. One module
per format: ulog (PX4, pyulog), dataflash (ArduPilot .bin, pymavlink's DFReader), tlog
(MAVLink telemetry logs, pymavlink). Our own MCAP is read by logs.flightlog.
"""
from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import Protocol

from ..errors import LogError
from ..flight_record import FlightLog


class LogReader(Protocol):
    name: str          # the `source` a FlightLog of it names: ulog, dataflash, tlog
    description: str   # for error messages: "PX4 ULog"

    def matches(self, head: bytes) -> bool:
        """Whether a file starting with `head` (its first HEAD_BYTES) is of this format."""

    def read(self, path: Path) -> FlightLog:
        """The log as a FlightLog; LogError (saying how far reading got) when nothing usable."""


HEAD_BYTES = 4096
READER_MODULES = ("ulog", "dataflash", "tlog")


def readers() -> tuple[LogReader, ...]:
    return tuple(import_module(f".{name}", __name__).READER for name in READER_MODULES)


def reader_for(head: bytes) -> LogReader | None:
    """The reader whose format the bytes `head` begin, None when none does."""
    return next((r for r in readers() if r.matches(head)), None)


def is_flight_file(path: Path) -> bool:
    """A recording (.mcap name or MCAP magic) or an autopilot's log told by its content;
    False for anything else, a missing file included."""
    from ..flight_record import MCAP_MAGIC

    if path.suffix.lower() == ".mcap":
        return True
    if not path.is_file():   # a FIFO would block the read below; a device is no log (logs.infile says so)
        return False
    try:
        with path.open("rb") as f:
            head = f.read(HEAD_BYTES)
    except OSError:
        return False
    return head.startswith(MCAP_MAGIC) or reader_for(head) is not None


def read_log(path: Path, head: bytes) -> FlightLog:
    """An autopilot's log (by content) as a FlightLog; LogError naming what was expected."""
    reader = reader_for(head)
    if reader is None:
        kinds = ", ".join(r.description for r in readers())
        raise LogError(f"{path}: not a flight log: not an MCAP file (bad magic bytes), nor a {kinds} "
                       f"(first bytes {head[:8].hex(' ') or 'none: empty file'})")
    return reader.read(path)
