"""The simulator's main loop: physics steps in vehicle time, MAVLink in between."""
from __future__ import annotations

import os
import select
import signal
import sys
import time

from .clock import SimClock
from .config import SimConfig, SimConfigError
from .gcs_link import GroundStationLink
from .mavlink_link import MavlinkLink
from .persona import persona_for

PHYSICS_HZ = 50.0
MAX_STEPS_PER_TICK = 50
PARENT_CHECK_WALL_S = 1.0
MIN_WAIT_WALL_S = 0.004   # run physics in batches of >= 4 ms of wall time (inbound wakes at once)


def run(config: SimConfig, *, announce=None) -> int:
    """Simulate until SIGTERM/SIGINT. `announce(local_port)` is called once the socket is
    bound (the child process prints a READY line with it)."""
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    persona = persona_for(config)
    autopilot = persona.make_autopilot(config)
    try:
        link = MavlinkLink(autopilot, gcs_port=config.port, speedup=config.speedup, persona=persona,
                           system_id=config.system_id, bind_port=config.bind_port,
                           stream_budget_hz=config.stream_budget_hz)
    except OSError as exc:   # e.g. the port is taken: said plainly, not as a traceback
        raise SimConfigError(f"cannot bind UDP port 127.0.0.1:{config.bind_port}: {exc.strerror}") from None
    links = [link]
    if config.gcs is not None:
        try:
            links.append(GroundStationLink(autopilot, peer=config.gcs, speedup=config.speedup, persona=persona,
                                           system_id=config.system_id))
        except OSError as exc:
            link.close()
            raise SimConfigError(f"cannot open the ground-station link to {config.gcs[0]}:{config.gcs[1]}: "
                                 f"{exc.strerror}") from None
    if announce is not None:
        announce(link.local_port)
    dt = 1.0 / PHYSICS_HZ
    clock = SimClock(config.speedup).start()
    parent = os.getppid()
    next_parent_check = 0.0
    try:
        while not stopping:
            if time.monotonic() >= next_parent_check:
                # Orphaned (the harness died without stopping us): stop too.
                if os.getppid() != parent:
                    break
                next_parent_check = time.monotonic() + PARENT_CHECK_WALL_S
            steps = 0
            while autopilot.time_s + dt <= clock.target() and steps < MAX_STEPS_PER_TICK:
                autopilot.step(dt)
                events = list(autopilot.events)   # each link tells its peer the same
                autopilot.events.clear()
                for each in links:
                    each.after_step(events)
                steps += 1
            for each in links:
                each.flush()   # the batch of steps' messages, packed into as few datagrams as fit
            clock.catch_up(autopilot.time_s)
            ready, _, _ = select.select([each.sock for each in links], [], [],
                                        max(MIN_WAIT_WALL_S, clock.wall_until(autopilot.time_s + dt)))
            for each in links:
                if each.sock in ready:
                    each.receive()
    finally:
        for each in links:
            each.close()
    return 0


def main_ready_line(local_port: int) -> None:
    print(f"READY {local_port}", flush=True)
    sys.stdout.flush()
