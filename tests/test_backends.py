"""SITL backends: embedded instances, container services (compose file), URLs."""
import os
import re
import stat
from pathlib import Path

import pytest
import yaml
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

from flighttest.backends import (COMPOSE_FILE, CONTAINERS, BackendUnavailable, backend_name,
                                 compose_env, sitl)
from flighttest.connection import BadUrl

HOME = (47.397742, 8.545594, 488.0)
ROOT = Path(__file__).resolve().parent.parent


async def _autopilot_answers(url: str, timeout_s: float) -> bool:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        return await sdk.first_autopilot(timeout_s=timeout_s) is not None


async def test_embedded_instances_run_side_by_side_and_stop():
    async with sitl("embedded", home=HOME, speedup=5.0) as first, \
            sitl("embedded", home=HOME, speedup=5.0, instance=1) as second:
        assert first != second and first.startswith("udpout://127.0.0.1:")
        assert first.system_id != second.system_id
        assert await _autopilot_answers(first, 5.0)
        assert await _autopilot_answers(second, 5.0)
        assert first.process_exit() is None  # the liveness probe: running
    assert not await _autopilot_answers(first, 1.0)  # the simulator is gone
    assert first.process_exit() == "SITL process exited with code 0"  # stopped by SIGTERM


async def test_url_backend_passes_the_url_through_and_checks_it():
    async with sitl("tcpout://127.0.0.1:5760", home=HOME) as url:
        assert url == "tcpout://127.0.0.1:5760"
        assert url.process_exit is None  # no process to probe: a silence is judged by its length
    assert backend_name("tcpout://127.0.0.1:5760") == "url" and backend_name("px4") == "px4"
    with pytest.raises(BadUrl, match="udp://:14540"):
        async with sitl("udp://:14540", home=HOME):
            pass


@pytest.mark.parametrize("backend", ["px4", "ardupilot"])
async def test_container_backend_without_engine_fails_at_once(backend, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no `docker` anywhere
    with pytest.raises(BackendUnavailable, match="no container engine.*--sitl embedded"):
        async with sitl(backend, home=HOME):
            pytest.fail("must not yield without a container engine")


async def test_container_backend_with_engine_down_says_so(tmp_path, monkeypatch):
    docker = tmp_path / "docker"  # a docker client whose daemon is not running
    docker.write_text("#!/bin/sh\necho 'Cannot connect to the Docker daemon' >&2\nexit 1\n")
    docker.chmod(docker.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}/usr/bin:/bin")
    with pytest.raises(BackendUnavailable, match="no container engine running.*Cannot connect"):
        async with sitl("px4", home=HOME):
            pass


def test_compose_services_are_headless_local_pinned_and_healthchecked():
    compose = yaml.safe_load(COMPOSE_FILE.read_text())
    services = compose["services"]
    assert set(services) == {"px4", "ardupilot"}
    px4, ardupilot = services["px4"], services["ardupilot"]
    assert px4["image"].startswith("px4io/px4-sitl:v") and not px4["image"].endswith(":latest")
    assert px4["environment"]["PX4_SIM_MODEL"] == "sihsim_quadx"
    assert "FLIGHTTEST_SPEEDUP" in px4["environment"]["PX4_SIM_SPEED_FACTOR"]
    assert all("FLIGHTTEST_HOME_" in px4["environment"][k] for k in ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT"))
    # Daemon mode (no spinning shell); health from the API port's hex in /proc/net/udp.
    assert px4["command"] == ["-d"] and f":{14580:04X} " in px4["healthcheck"]["test"][1]
    # The image's shell-form ENTRYPOINT would ignore a `command:`: the SITL binary replaces it.
    assert re.search(r":[0-9a-f]{40}\}$", ardupilot["image"]), ardupilot["image"]
    command = " ".join(ardupilot["entrypoint"])
    assert command.startswith("/ardupilot/build/sitl/bin/arducopter ")
    for option in ("--home ${FLIGHTTEST_HOME_LAT", "--speedup ${FLIGHTTEST_SPEEDUP", "--defaults", "-w"):
        assert option in command
    for service in services.values():
        assert all(port.startswith("127.0.0.1:") for port in service["ports"])
        assert service["healthcheck"]["test"][0] == "CMD-SHELL"
    parm_host = ardupilot["volumes"][0].split(":")[0]
    parm = (ROOT / parm_host).read_text()
    for name in ("MAV1_POSITION", "MAV1_EXTRA1", "SR0_POSITION", "SR0_EXTRA1", "SR0_EXT_STAT",
                 "WP_RADIUS_M", "WPNAV_RADIUS"):
        assert f"\n{name} " in parm


def test_compose_environment_per_instance():
    env0 = compose_env(CONTAINERS["ardupilot"], HOME, 5.0, 0)
    env2 = compose_env(CONTAINERS["ardupilot"], HOME, 5.0, 2)
    assert (env0["FLIGHTTEST_ARDUPILOT_PORT"], env2["FLIGHTTEST_ARDUPILOT_PORT"]) == ("5760", "5780")
    assert env0["FLIGHTTEST_SPEEDUP"] == "5" and float(env0["FLIGHTTEST_HOME_LAT"]) == HOME[0]
    assert compose_env(CONTAINERS["px4"], HOME, 1.0, 1)["FLIGHTTEST_PX4_PORT"] == "14581"
