"""Stop signals: SIGINT, SIGTERM and SIGHUP all end a command the way Ctrl-C does.

CI runners, `timeout` and `docker stop` send SIGTERM, a closed terminal SIGHUP. `run(main)`
runs a coroutine as asyncio.run does, but each of these signals cancels it with the
signal's name as the cancellation message, so the code under way winds down as it does
for Ctrl-C: a flight commands an airborne vehicle to return and closes its recording with
outcome `aborted` and a reason naming the signal; a scenario run writes verdicts and a
report for the flights that finished. Then `Interrupted` (a KeyboardInterrupt) is raised
and the console script exits 128 + the signal's number (130, 143, 129). A second signal
cancels again: whatever is left of winding down is cut short (recordings still close).

Outside the event loop, `raising_on_stop_signals()` makes SIGTERM and SIGHUP raise
Interrupted where Python's own SIGINT raises KeyboardInterrupt.
"""
from __future__ import annotations

import asyncio
import contextlib
import signal
import threading
from collections.abc import Coroutine, Iterator
from typing import Any, TypeVar

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
STOP_SIGNAL_NAMES = frozenset(s.name for s in STOP_SIGNALS)
T = TypeVar("T")


class Interrupted(KeyboardInterrupt):
    """A stop signal ended the command."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # what a shell reports for a process the signal ended


def stop_signal_of(cancelled: BaseException) -> str | None:
    """The stop signal's name a cancellation from `run` carries ("SIGTERM"), else None."""
    message = cancelled.args[0] if cancelled.args else None
    return message if message in STOP_SIGNAL_NAMES else None


def _raise_interrupted(signum: int, frame) -> None:
    raise Interrupted(signum)


@contextlib.contextmanager
def raising_on_stop_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP raise Interrupted while inside (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_interrupted) for s in STOP_SIGNALS if s != signal.SIGINT}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run(main: Coroutine[Any, Any, T]) -> T:
    """asyncio.run(main), with SIGINT, SIGTERM and SIGHUP cancelling it (see the module);
    raises Interrupted once `main` has ended if a stop signal came, even when `main`
    handled the cancellation and returned."""
    if threading.current_thread() is not threading.main_thread():
        return asyncio.run(main)  # signal handlers can only be installed in the main thread
    received: list[int] = []

    async def guarded() -> T:
        loop, task = asyncio.get_running_loop(), asyncio.current_task()

        def stop(signum: int) -> None:
            received.append(signum)
            task.cancel(signal.Signals(signum).name)

        for s in taken:
            loop.add_signal_handler(s, stop, s)
        try:
            return await main
        finally:
            for s in taken:
                loop.remove_signal_handler(s)

    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    # A signal this process was told to ignore stays ignored: a process-pool worker's
    # SIGINT, which its runner decides on (scenarios.executors).
    taken = [s for s in STOP_SIGNALS if previous[s] is not signal.SIG_IGN]
    try:
        result = asyncio.run(guarded())
    except asyncio.CancelledError:
        if received:
            raise Interrupted(received[0]) from None
        raise
    finally:
        for s, handler in previous.items():  # remove_signal_handler leaves the defaults
            if handler is not None:
                signal.signal(s, handler)
    if received:
        raise Interrupted(received[0])
    return result


@contextlib.contextmanager
def ignoring_stop_signals() -> Iterator[None]:
    """Stop signals are ignored while inside (main thread only): for the last words of a
    command that is already ending."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
