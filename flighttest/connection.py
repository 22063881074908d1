"""Connecting MAVSDK to an autopilot by URL.

URL forms (MAVSDK 4.x): `udpin://HOST:PORT` (listen; the embedded simulator and PX4 SITL
send there), `udpout://HOST:PORT`, `tcpin://HOST:PORT`, `tcpout://HOST:PORT` (ArduPilot
SITL's SERIAL0 on 5760), `serial:///dev/ttyUSB0:57600`.
"""
from __future__ import annotations

import asyncio
import functools
import logging
import re
from collections.abc import Callable

from mavsdk.asyncio import Mavsdk, MavsdkConnectionError
from mavsdk.logging import LogLevel, log_subscribe

URL_PATTERN = re.compile(r"^(udpin|udpout|tcpin|tcpout)://[^:/\s]*:\d{1,5}$|^serial://\S+$")
log = logging.getLogger("flighttest.mavsdk")
log.addHandler(logging.NullHandler())  # silent unless the application configures logging
_LOG_LEVELS = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.INFO,
               LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}


class BadUrl(ValueError):
    """A connection URL MAVSDK cannot use; the message shows the accepted forms."""


class ConnectFailed(RuntimeError):
    """No autopilot answered on the URL."""


def check_url(url: str) -> str:
    if not URL_PATTERN.match(url):
        raise BadUrl(f"connection URL {url!r} is not one of udpin://HOST:PORT, udpout://HOST:PORT, "
                     "tcpin://HOST:PORT, tcpout://HOST:PORT, serial:///DEVICE:BAUD")
    return url


# MAVSDK's latest error line (e.g. "Connect error: Connection refused"), for messages.
_last_error: list[str] = [""]
# Who is told of MAVSDK's "Dropping subscription callbacks" lines (on MAVSDK's thread):
# its user-callback queue overflowed, and telemetry, modes or command results were lost.
_overflow_watchers: set[Callable[[str], None]] = set()


def _log_handler(level, message, file, line) -> bool:
    log.log(_LOG_LEVELS.get(level, logging.INFO), "%s", message)
    if level == LogLevel.ERROR:
        _last_error[0] = message
        if message.startswith("Dropping subscription callbacks"):
            for watcher in list(_overflow_watchers):
                watcher(message.split("\n", 1)[0])
    return True


def watch_callback_overflow(watcher: Callable[[str], None]) -> Callable[[], None]:
    """Call `watcher(line)` (from MAVSDK's thread) whenever MAVSDK in this process says it
    dropped callbacks; returns the function that stops it."""
    _overflow_watchers.add(watcher)
    return lambda: _overflow_watchers.discard(watcher)


@functools.cache
def route_mavsdk_log() -> None:
    """Send MAVSDK's own log lines to Python logging instead of stderr, so they do not
    tear the progress display. Once per process: subscribing again would free the
    previous C callback while MAVSDK threads of other flights may be calling it."""
    log_subscribe(_log_handler)


SYSTEM_POLL_WALL_S = 0.05


async def connect(mavsdk: Mavsdk, url: str, *, timeout_s: float, system_id: int | None = None):
    """The autopilot heard on `url` within `timeout_s` wall seconds (the vehicle clock is
    unknown until it speaks): the one with MAVLink system id `system_id` when it is
    known (an embedded vehicle's), else the first. MAVSDK keeps each system's messages
    apart, so picking by id is what keeps a flight to its own vehicle's data where two
    vehicles reach one link."""
    _last_error[0] = ""
    try:
        await mavsdk.add_any_connection(check_url(url))
    except MavsdkConnectionError as exc:
        raise ConnectFailed(f"cannot open {url}: {exc}") from exc
    if system_id is None:
        system = await mavsdk.first_autopilot(timeout_s=timeout_s)
        others: list[int] = []
    else:
        system, others = await _autopilot_with_id(mavsdk, system_id, timeout_s)
    if system is None:
        cause = f" (MAVSDK: {_last_error[0]})" if _last_error[0] else ""
        which = "autopilot" if system_id is None else f"autopilot with MAVLink system id {system_id}"
        heard = (f"; heard only system(s) {', '.join(map(str, others))}: another vehicle is sending "
                 "to this address" if others else "")
        raise ConnectFailed(f"no {which} heartbeat on {url} within {timeout_s:g} s{cause}{heard} — "
                            "is the SITL running and sending to this address?")
    return system


async def _autopilot_with_id(mavsdk: Mavsdk, system_id: int, timeout_s: float):
    """(the system `system_id` once it has an autopilot, or None at the timeout; the
    ids of the other systems heard meanwhile)."""
    loop = asyncio.get_running_loop()
    give_up = loop.time() + timeout_s
    others: set[int] = set()
    while True:
        for system in await mavsdk.get_systems():
            found = await system.get_system_id()
            if found != system_id:
                others.add(found)
            elif await system.has_autopilot():
                return system, sorted(others)
        if loop.time() >= give_up:
            return None, sorted(others)
        await asyncio.sleep(SYSTEM_POLL_WALL_S)


AUTOPILOT_SETTLE_WALL_S = 2.0


async def autopilot_name(system) -> str:
    """The autopilot type the system's heartbeat reports ("px4", "ardupilot", "generic").
    MAVSDK says GENERIC for a moment after the autopilot component appears, before it
    has read the heartbeat's type, so a generic answer is asked again for a while."""
    loop = asyncio.get_running_loop()
    give_up = loop.time() + AUTOPILOT_SETTLE_WALL_S
    while True:
        kind = await system.autopilot_type()
        if kind.name not in ("GENERIC", "UNKNOWN") or loop.time() >= give_up:
            return kind.name.lower()
        await asyncio.sleep(SYSTEM_POLL_WALL_S)


async def other_systems(mavsdk: Mavsdk, system_id: int) -> list[int]:
    """The ids of the systems MAVSDK has heard besides `system_id`."""
    ids = [await system.get_system_id() for system in await mavsdk.get_systems()]
    return sorted(set(ids) - {system_id})
