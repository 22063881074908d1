"""The flight record every command reads: one flight's channels as arrays (vehicle time
in seconds), its attachments, metadata and what was odd about the file — whatever it was
read from (our MCAP: logs.flightlog; an autopilot's own log: logs.readers)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from flighttest.schemas import TOPICS
from planner.geometry.proxy import ProxyMap
from planner.vehicle.camera import Camera, camera_from_record
from planner.vehicle.paramfile import ParamFileError, read_params

from .targets import Target

PARAMS_ATTACHMENT = "autopilot.params"   # the shared contract's name (flighttest.param_sync)

# The topics the contract defines; a file with none of them is not a flight recording.
MCAP_MAGIC = b"\x89MCAP0\r\n"
KNOWN_TOPICS = tuple(TOPICS)


@dataclass(frozen=True, eq=False)
class Channel:
    """One topic's messages as columns: `t` vehicle time (s), one array per scalar JSON
    field (float with NaN for null, bool, or object for strings)."""

    topic: str
    schema: str
    t: np.ndarray
    columns: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def has_values(self, name: str) -> bool:
        """True when the column exists and holds at least one non-null value."""
        col = self.columns.get(name)
        if col is None or not len(col):
            return False
        if col.dtype.kind == "f":
            return bool(np.isfinite(col).any())
        return True


@dataclass(frozen=True, eq=False)
class FlightLog:
    """Everything read from one recording. `complete` is False when the file ended
    before its footer (a killed recorder); `warnings` says what is missing or odd."""

    path: Path
    channels: Mapping[str, Channel]
    metadata: Mapping[str, dict[str, str]]
    attachments: Mapping[str, bytes]
    warnings: list[str] = field(default_factory=list)
    complete: bool = True
    proxy: ProxyMap | None = None
    targets: tuple[Target, ...] = ()
    camera: Camera | None = None

    def channel(self, topic: str) -> Channel | None:
        """The channel, or None when it was not recorded or holds no message."""
        ch = self.channels.get(topic)
        return ch if ch is not None and len(ch) else None

    @property
    def flight(self) -> dict[str, str]:
        """The `flight` metadata record (backend, algorithm, camera, ...), {} if absent."""
        return dict(self.metadata.get("flight", {}))

    @property
    def end_s(self) -> float | None:
        """Vehicle time of the last message on any channel (where a cut file stops)."""
        ends = [float(ch.t[-1]) for ch in self.channels.values() if len(ch)]
        return max(ends) if ends else None

    @property
    def parameters(self) -> dict[str, float]:
        """The autopilot's parameters (attachment `autopilot.params`, QGC text), {} when
        the file holds none or they cannot be read."""
        raw = self.attachments.get(PARAMS_ATTACHMENT)
        if raw is None:
            return {}
        try:
            return {k: v.value for k, v in read_params(raw.decode("utf-8", errors="replace")).items()}
        except ParamFileError:
            return {}

    @property
    def outcome(self) -> dict[str, str]:
        return dict(self.metadata.get("outcome", {}))

    @property
    def label(self) -> str:
        """A short name for tables: the algorithm, else the mission name, else the file."""
        flight = self.flight
        return flight.get("algorithm") or flight.get("mission_name") or self.path.stem

    def events(self, name: str) -> np.ndarray:
        """Vehicle times (s) of every /flight/event `name`."""
        ch = self.channel("/flight/event")
        if ch is None or "event" not in ch:
            return np.zeros(0)
        return ch.t[ch["event"] == name]


def plan_camera(raw: bytes | None, warnings: list[str]) -> Camera | None:
    """The camera a planner recorded in the uploaded mission (mission.plan's
    "flighttest" block, planner/mission/missionfile.py), None when it recorded none."""
    if raw is None:
        return None
    try:
        record = json.loads(raw).get("flighttest", {}).get("camera")
        return None if record is None else camera_from_record(record)
    except (UnicodeDecodeError, ValueError, AttributeError, RecursionError) as exc:
        warnings.append(f"attachment mission.plan: flighttest.camera is unusable ({exc}); no camera from it")
        return None
