"""The embedded SITL in its own OS process, so a ground station in this process sees
it exactly as it would see PX4 SITL, and a crash test can kill it.

The simulator binds its UDP port itself and reports it on its READY line; with
`SimConfig.port` 0 the ground station then calls that port (`url` is
`udpout://127.0.0.1:<its port>`), so no free port is probed here and handed over to
be bound again later by someone else (the race two flights once lost, sharing a port).
"""
from __future__ import annotations

import asyncio
import os
import select
import signal
import subprocess
import sys
import tempfile
import time

from .config import SimConfig, to_argv

READY_TIMEOUT_S = 10.0
# The simulator runs this much nicer than the harness. When the host is short of CPU (many
# flights at once), a starved simulator only runs its vehicle clock slower, which every
# deadline (in vehicle time) follows; a starved ground station falls behind its sockets
# and loses telemetry for good. So the ground station comes first.
SIM_NICENESS = 10


class SitlError(RuntimeError):
    """The simulator process did not come up; the message carries its stderr."""


class SitlProcess:
    """`python -m flighttest.sim` as a child process. Use as a (sync or async) context
    manager, or call start() / stop()."""

    def __init__(self, config: SimConfig, *, log_path: str | os.PathLike | None = None):
        """`log_path`: where the simulator's stderr goes (kept after the run, e.g. beside
        the flight's MCAP); None: a temporary file."""
        self.config = config
        self.local_port: int | None = None   # the simulator's own port, from its READY line
        self.log_path = log_path
        self._proc: subprocess.Popen | None = None
        self._stderr = None

    @property
    def url(self) -> str:
        """The MAVSDK URL of this vehicle: listen where it pushes (`port`), or call the
        port it bound (known once started)."""
        if self.config.port:
            return f"udpin://127.0.0.1:{self.config.port}"
        if self.local_port is None:
            raise SitlError("the simulator's port is known only once it has started")
        return f"udpout://127.0.0.1:{self.local_port}"

    def start(self) -> "SitlProcess":
        if self._proc is not None:
            raise SitlError("simulator already started")
        # stderr to a file, not a pipe: nobody drains a pipe during the flight, and a
        # full pipe would freeze the simulator.
        self._stderr = open(self.log_path, "w+") if self.log_path else tempfile.TemporaryFile(mode="w+")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "flighttest.sim", *to_argv(self.config)],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            # Its own session: a stop signal sent to the harness's process group (a
            # terminal's Ctrl-C, CI's SIGTERM) must not kill the vehicle the harness is
            # bringing home; the simulator still ends when its parent does.
            start_new_session=True,
        )
        try:
            os.setpriority(os.PRIO_PROCESS, self._proc.pid, min(19, os.getpriority(os.PRIO_PROCESS, 0) + SIM_NICENESS))
        except OSError:
            pass   # not allowed here: it runs at the harness's priority
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self._proc.stdout], [], [], 0.1)
            if ready:
                line = self._proc.stdout.readline()
                if line.startswith("READY"):
                    self.local_port = int(line.split()[1])
                    return self
            if self._proc.poll() is not None:
                break
        self.kill()
        self._stderr.seek(0)
        error = self._stderr.read().strip()
        self._close_pipes()
        where = f"for port {self.config.port}" if self.config.port else "(ground station calls it)"
        raise SitlError(f"embedded SITL {where} did not start"
                        + (f": {error.splitlines()[-1]}" if error else ""))

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc else None

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self._proc is None else self._proc.poll()

    def exit_reason(self) -> str | None:
        """None while the simulator runs; once it has ended, how: "SITL process exited
        with code N" or "SITL process killed by signal N" (a ground station's liveness probe)."""
        code = self.returncode
        if code is None:
            return None if self._proc is not None else "SITL process not started"
        how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
        last = self.stderr_tail()
        where = f"; its log: {self.log_path}" if self.log_path else ""
        return f"SITL process {how}" + (f" ({last})" if last else "") + where

    def stderr_tail(self) -> str:
        """The simulator's last stderr line (why it died, when it says), or ""."""
        if self._stderr is None or self._stderr.closed:
            return ""
        self._stderr.flush()
        self._stderr.seek(0)
        lines = [line.strip() for line in self._stderr.read().splitlines() if line.strip()]
        self._stderr.seek(0, os.SEEK_END)
        return lines[-1][:300] if lines else ""

    def stop(self, timeout: float = 5.0) -> None:
        """SIGTERM, then SIGKILL after `timeout` seconds."""
        if self._proc is None or self._proc.poll() is not None:
            self._close_pipes()
            return
        self._proc.send_signal(signal.SIGTERM)
        try:
            self._proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._close_pipes()

    def kill(self) -> None:
        """SIGKILL: the simulator dies at once (crash tests)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()

    def _close_pipes(self) -> None:
        for pipe in (self._proc.stdout, self._stderr):
            if pipe and not pipe.closed:
                pipe.close()

    def __enter__(self) -> "SitlProcess":
        return self.start() if self._proc is None else self

    def __exit__(self, *exc) -> None:
        self.stop()

    async def __aenter__(self) -> "SitlProcess":
        # Starting waits for the READY line: keep the event loop free meanwhile.
        return await asyncio.get_running_loop().run_in_executor(None, self.__enter__)

    async def __aexit__(self, *exc) -> None:
        await asyncio.get_running_loop().run_in_executor(None, self.stop)


def start_sitl(config: SimConfig, *, log_path: str | os.PathLike | None = None) -> SitlProcess:
    return SitlProcess(config, log_path=log_path).start()
