"""Room for MAVSDK's blocking calls.

MAVSDK 4.x's asyncio plugins run every call (arm, mission upload, mode changes, ...)
in the event loop's default executor, and the harness starts and stops its SITLs there
too. Python sizes that executor at the CPU count plus four threads: six on a two-core
machine. Several vehicles flown at once can fill it, and a command then queues for a
thread while its step's vehicle-time deadline runs out (at a high speed-up, in a
fraction of a second). Flights therefore run with a roomier default executor."""
from __future__ import annotations

import asyncio
import weakref
from concurrent.futures import ThreadPoolExecutor

BLOCKING_CALL_THREADS = 64
_roomy: weakref.WeakSet = weakref.WeakSet()


def roomy_default_executor() -> None:
    """Give the running event loop a default executor of BLOCKING_CALL_THREADS threads
    (once per loop)."""
    loop = asyncio.get_running_loop()
    if loop not in _roomy:
        loop.set_default_executor(ThreadPoolExecutor(BLOCKING_CALL_THREADS, thread_name_prefix="flighttest-call"))
        _roomy.add(loop)
