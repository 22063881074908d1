"""SITL backends: the embedded simulator, PX4 / ArduPilot containers from
docker-compose.yml, or any running autopilot by URL (docs/sitl-backends.md).

`sitl(...)` brings one up, yields the MAVSDK URL to fly (a `SitlUrl`: a str that also
carries the backend's liveness probe), and takes it down again.
"""
from __future__ import annotations

import asyncio
import itertools
import json
import os
import shutil
import socket
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

from .connection import check_url

COMPOSE_FILE = Path(__file__).resolve().parent.parent / "docker-compose.yml"
# The defaults file the ArduCopter SITL container boots with (stream rates, waypoint
# radius); the embedded ArduCopter persona boots with the same parameters.
ARDUPILOT_PARM_FILE = COMPOSE_FILE.parent / "docker" / "ardupilot" / "flighttest-copter.parm"


class BackendUnavailable(RuntimeError):
    """The requested SITL backend cannot run here (e.g. no container engine)."""


class SitlUrl(str):
    """The MAVSDK URL of a SITL (use it as the string it is), plus `process_exit`: where
    the backend runs the autopilot's process itself (embedded), a probe that returns
    None while it runs and how it ended once it has ("SITL process killed by signal 9");
    None where the process is out of reach (containers, URLs). `system_id`: the MAVLink
    system id the vehicle was given (embedded), whose messages alone the harness
    accepts; None where it is not known beforehand (the first autopilot heard is then
    the one). `pid`: the simulator's process id (embedded), None elsewhere."""

    process_exit: Callable[[], str | None] | None
    system_id: int | None
    pid: int | None

    def __new__(cls, url: str, process_exit: Callable[[], str | None] | None = None,
                system_id: int | None = None, pid: int | None = None) -> "SitlUrl":
        self = super().__new__(cls, url)
        self.process_exit = process_exit
        self.system_id = system_id
        self.pid = pid
        return self


@dataclass(frozen=True)
class ContainerService:
    """A docker-compose service and how MAVSDK reaches instance `i` of it."""

    service: str
    url_template: str       # formatted with port=
    base_port: int
    port_step: int          # per instance
    port_variable: str      # compose variable that publishes the port on 127.0.0.1

    def port(self, instance: int) -> int:
        return self.base_port + self.port_step * instance


CONTAINERS = {
    # PX4 binds its API link on 14580 and answers whoever talks to it (MAVSDK sends first).
    "px4": ContainerService("px4", "udpout://127.0.0.1:{port}", 14580, 1, "FLIGHTTEST_PX4_PORT"),
    # ArduPilot's SERIAL0 is a TCP server on 5760 (+10 per instance).
    "ardupilot": ContainerService("ardupilot", "tcpout://127.0.0.1:{port}", 5760, 10,
                                  "FLIGHTTEST_ARDUPILOT_PORT"),
}
BACKENDS = ("embedded", *CONTAINERS)


def backend_name(backend: str) -> str:
    """"embedded" / "px4" / "ardupilot", or "url" for an autopilot URL."""
    return backend if backend in BACKENDS else "url"


def free_udp_port() -> int:
    """A UDP port nobody on this host listens on now. Only a hint (someone else may bind
    it next): the embedded backend does not use it, its simulator binds its own port."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# MAVLink system ids for embedded vehicles: 2..201 — not 1, every autopilot's default
# (another SITL on this host pushing to our socket would be taken for ours), nor the
# ground stations' (MAVSDK 245, QGroundControl 255). Distinct for up to 200 vehicles of
# one harness at once; a process starts at a pid-derived offset, so that harness
# processes side by side (a process pool) rarely pick the same ones either.
SYSTEM_IDS = 200
FIRST_SYSTEM_ID = 2
_system_ids = itertools.count(os.getpid() * 37 % SYSTEM_IDS)


def next_system_id() -> int:
    """The MAVLink system id of the next embedded vehicle."""
    return FIRST_SYSTEM_ID + next(_system_ids) % SYSTEM_IDS


@asynccontextmanager
async def sitl(backend: str = "embedded", *, home: tuple[float, float, float],
               speedup: float = 1.0, instance: int = 0, vehicle: str = "mavic2-ea",
               wind=None, faults=(), autopilot: str = "px4", params=(),
               log_path=None, map_path=None, stream_share: float = 1.0,
               firmware: str = "", gcs: str | None = None) -> AsyncIterator[SitlUrl]:
    """Run a SITL for the duration of the block and yield the MAVSDK URL to fly
    (pass its `process_exit` to `fly_mission` so a dead simulator is told from a lost link).

    `backend` is "embedded", "px4", "ardupilot" or an autopilot URL (flown as is).
    `wind`, `faults`, `vehicle` and `autopilot` (the persona it speaks as: "px4" or
    "ardupilot", which boots with docker/ardupilot/flighttest-copter.parm as the SITL
    container does) and `params` ((name, value) pairs it boots with, after the persona's
    own) and `log_path` (where its stderr is kept, e.g. beside the flight's MCAP, and
    quoted when it dies) and `map_path` (a map.json whose polyhedra the simulator makes
    solid: flying into one is a crash) and `stream_share` (the fraction of one ground
    station's telemetry intake this vehicle may take: 1/K for each of K vehicles flown
    at once from one process) and `firmware` (the autopilot version whose parameter
    table it has) and `gcs` (where its ground-station link pushes: "udp://HOST:PORT",
    "none", or None for PX4 SITL's UDP 14550; flighttest.sim.gcs_link) apply to the embedded
    simulator only."""
    if backend == "embedded":
        async with _embedded(home, speedup, vehicle, wind, faults, autopilot, params, log_path, map_path,
                             stream_share, firmware, gcs) as url:
            yield url
    elif backend in CONTAINERS:
        async with _container(CONTAINERS[backend], home, speedup, instance) as url:
            yield SitlUrl(url)
    else:
        yield SitlUrl(check_url(backend))


def simulator_log(mcap_path) -> Path:
    """Where the embedded simulator's stderr is kept for a flight: beside its MCAP; for
    `--out /dev/null` (a flight that keeps nothing) there too, not /dev/null.sim.log."""
    mcap_path = Path(mcap_path)
    if mcap_path.is_char_device():
        return Path(os.devnull)
    return mcap_path.with_name(mcap_path.stem + ".sim.log")


@asynccontextmanager
async def _embedded(home, speedup, vehicle, wind, faults, autopilot, params, log_path,
                    map_path, stream_share, firmware="", gcs=None) -> AsyncIterator[SitlUrl]:
    from .sim import SimConfig, Wind, start_sitl  # the simulator is only needed here
    from .sim.config import DEFAULT_GCS, STREAM_BUDGET_HZ
    from .sim.gcs_link import parse_gcs

    # port 0: the simulator binds a port of its own, reports it, and answers whoever calls
    # it first: this harness, through udpout:// — no port is probed here and re-bound later.
    system_id = next_system_id()
    config = SimConfig(home_lat_deg=home[0], home_lon_deg=home[1], home_amsl_m=home[2],
                       port=0, speedup=speedup, vehicle=vehicle, system_id=system_id,
                       wind=wind or Wind(), faults=tuple(faults), autopilot=autopilot,
                       params=embedded_boot_params(autopilot) + tuple(params),
                       map_path=str(map_path) if map_path else "",
                       stream_budget_hz=STREAM_BUDGET_HZ * min(1.0, max(stream_share, 0.01)),
                       firmware=firmware, gcs=DEFAULT_GCS if gcs is None else parse_gcs(gcs))
    process = await asyncio.to_thread(start_sitl, config, log_path=log_path)  # waits for its READY line
    try:
        yield SitlUrl(process.url, process.exit_reason, system_id, process.pid)
    finally:
        await asyncio.to_thread(process.stop)


def embedded_boot_params(autopilot: str) -> tuple[tuple[str, float], ...]:
    """The parameters the embedded persona boots with: for ArduCopter those of
    ARDUPILOT_PARM_FILE (names the persona does not know are ignored, as ArduPilot does)."""
    if autopilot != "ardupilot" or not ARDUPILOT_PARM_FILE.is_file():
        return ()
    from .sim.config import parse_param_file
    return parse_param_file(ARDUPILOT_PARM_FILE.read_text())


async def _run(*argv: str, env: dict[str, str] | None = None, timeout_s: float = 120.0) -> tuple[int, str]:
    proc = await asyncio.create_subprocess_exec(
        *argv, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
        env={**os.environ, **(env or {})})
    try:
        out, _ = await asyncio.wait_for(proc.communicate(), timeout_s)
    except asyncio.TimeoutError:
        proc.kill()
        await proc.wait()
        return -1, f"{' '.join(argv)} did not finish within {timeout_s:g} s"
    return proc.returncode, out.decode(errors="replace")


async def require_container_engine() -> None:
    """Fail at once, with a message that says so, where no container engine runs."""
    if shutil.which("docker") is None:
        raise BackendUnavailable("no container engine: the `docker` command is not installed; "
                                 "use --sitl embedded (the built-in simulator) instead")
    code, out = await _run("docker", "info", "--format", "{{.ServerVersion}}", timeout_s=10.0)
    if code != 0:
        raise BackendUnavailable(f"no container engine running (`docker info` failed: "
                                 f"{out.strip()[:200]}); start it or use --sitl embedded")
    code, out = await _run("docker", "compose", "version", timeout_s=10.0)
    if code != 0:
        raise BackendUnavailable("`docker compose` is not available; install the compose plugin "
                                 "or use --sitl embedded")


def compose_env(service: ContainerService, home, speedup: float, instance: int) -> dict[str, str]:
    """The variables docker-compose.yml reads for one instance."""
    return {"FLIGHTTEST_HOME_LAT": repr(home[0]), "FLIGHTTEST_HOME_LON": repr(home[1]),
            "FLIGHTTEST_HOME_ALT": repr(home[2]), "FLIGHTTEST_SPEEDUP": f"{speedup:g}",
            service.port_variable: str(service.port(instance))}


@asynccontextmanager
async def _container(service: ContainerService, home, speedup: float, instance: int,
                     *, healthy_timeout_s: float = 180.0) -> AsyncIterator[str]:
    await require_container_engine()
    env = compose_env(service, home, speedup, instance)
    compose = ("docker", "compose", "-f", str(COMPOSE_FILE), "-p", f"flighttest-{service.service}-{instance}")
    code, out = await _run(*compose, "up", "-d", service.service, env=env, timeout_s=600.0)
    if code != 0:
        raise BackendUnavailable(f"`docker compose up {service.service}` failed: {out.strip()[-400:]}")
    try:
        await _wait_healthy(compose, service.service, env, healthy_timeout_s)
        yield service.url_template.format(port=service.port(instance))
    finally:
        await _run(*compose, "down", "--timeout", "5", env=env)


async def _wait_healthy(compose: tuple[str, ...], name: str, env: dict[str, str], timeout_s: float) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    health = "unknown"
    while loop.time() < deadline:
        code, out = await _run(*compose, "ps", "--format", "json", name, env=env, timeout_s=20.0)
        if code == 0 and out.strip():
            # One JSON object per line (compose >= 2.21) or one JSON array (older).
            text = out.strip()
            rows = json.loads(text) if text.startswith("[") else [json.loads(l) for l in text.splitlines()]
            health = next((r.get("Health") or r.get("State", "") for r in rows), health)
            if health == "healthy":
                return
        await asyncio.sleep(2.0)
    raise BackendUnavailable(f"SITL service {name} did not become healthy within {timeout_s:g} s "
                             f"(last health: {health})")
