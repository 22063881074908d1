"""No crosstalk between flights: two flights forced onto one port each record only their
own vehicle. Every embedded vehicle has its own MAVLink system id, the harness accepts
only that id's messages, and the simulator binds its port itself (no port is probed and
re-bound later) and answers only the first ground station that calls it.

The vehicles start from homes about 1.1 km apart, so every recorded position says
which vehicle it came from."""
import asyncio

import numpy as np
import pytest

from flighttest.backends import SitlUrl, free_udp_port, sitl
from flighttest.flight import fly_mission
from flighttest.recorder import read_recording
from flighttest.sim import SimConfig, SitlError, start_sitl
from flight_fixtures import local_mission
from planner.geometry.geodesy import geodetic_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.mission import Mission

SPEEDUP = 20.0
HOMES = (GeoOrigin(47.397742, 8.545594, 488.0), GeoOrigin(47.407742, 8.545594, 488.0))
NEAR_M = 200.0   # every sample of a flight lies this close to its own home (the other is 1.1 km away)


def mission(origin: GeoOrigin) -> Mission:
    return local_mission(origin, [[20.0, 0.0, 20.0], [20.0, 30.0, 20.0]], name="crosstalk", takeoff_alt_agl=20.0)


def home_tuple(origin: GeoOrigin) -> tuple[float, float, float]:
    return origin.lat_deg, origin.lon_deg, origin.ground_amsl_m


def assert_only_own_vehicle(path, home: GeoOrigin) -> int:
    """Every recorded position lies near `home`; the number of positions."""
    positions = read_recording(path).topic("/vehicle/global_position")
    if positions:
        lla = np.array([[p["lat_deg"], p["lon_deg"], p["alt_amsl_m"]] for p in positions])
        distance = np.hypot(*geodetic_to_enu(home, lla)[:, :2].T)
        assert distance.max() < NEAR_M, f"{path.name}: a sample {distance.max():.0f} m from its home"
    return len(positions)


def events(path) -> list[dict]:
    return list(read_recording(path).topic("/flight/event"))


@pytest.mark.slow
async def test_two_vehicles_pushing_to_one_port_each_flight_records_only_its_own(tmp_path):
    """The old failure, forced: both simulators send to one UDP port where both harnesses
    listen (MAVSDK binds udpin with SO_REUSEADDR, so the kernel hands one of them both
    vehicles' datagrams). Picking the system by id keeps each recording to its vehicle;
    the flight that heard the other vehicle says so (foreign_system)."""
    port = free_udp_port()
    configs = [SimConfig(*home_tuple(home), port=port, speedup=SPEEDUP, system_id=sysid)
               for home, sysid in zip(HOMES, (41, 42))]
    processes = [await asyncio.to_thread(start_sitl, c) for c in configs]
    try:
        urls = [SitlUrl(p.url, p.exit_reason, c.system_id) for p, c in zip(processes, configs)]
        assert urls[0] == urls[1] == f"udpin://127.0.0.1:{port}"
        outs = [tmp_path / "a.mcap", tmp_path / "b.mcap"]
        results = await asyncio.gather(*(
            fly_mission(mission(home), url=url, out=out, speedup=SPEEDUP, process_exit=url.process_exit)
            for home, url, out in zip(HOMES, urls, outs)))
    finally:
        for p in processes:
            p.stop()
    recorded = [assert_only_own_vehicle(out, home) for out, home in zip(outs, HOMES)]
    assert max(recorded) > 50   # at least one flight heard its vehicle (and only it)
    for result, out, count, other in zip(results, outs, recorded, (42, 41)):
        if result.status == "completed":
            assert count > 50
        else:   # the kernel gave this harness nothing, or only the other vehicle
            assert result.status == "failed" and result.reason.startswith("connect: no autopilot with "
                                                                          "MAVLink system id")
            assert count == 0
        foreign = [e for e in events(out) if e["event"] == "foreign_system"]
        assert all(e["system_id"] == other for e in foreign)
    # Whoever heard both vehicles recorded the other as foreign, once.
    both = [out for out, count in zip(outs, recorded) if count]
    if len(both) == 1 and all(r.status != "completed" for r in results if r.mcap_path != both[0]):
        assert sum(e["event"] == "foreign_system" for e in events(both[0])) == 1


@pytest.mark.slow
async def test_two_harnesses_calling_one_simulator_only_the_first_is_answered(tmp_path):
    """Two flights handed the same embedded vehicle's URL: the simulator answers the
    ground station that called first and ignores the other — rather than both steering
    one vehicle. The other finds no vehicle, or (once the first has finished and gone
    quiet for 5 s, within its connect timeout) gets the vehicle after it: never both at
    once."""
    async with sitl("embedded", home=home_tuple(HOMES[0]), speedup=SPEEDUP,
                    log_path=tmp_path / "sim.log") as url:
        assert url.startswith("udpout://127.0.0.1:") and url.system_id is not None
        outs = [tmp_path / "first.mcap", tmp_path / "second.mcap"]
        first = asyncio.ensure_future(fly_mission(mission(HOMES[0]), url=url, out=outs[0],
                                                  speedup=SPEEDUP, process_exit=url.process_exit))
        await asyncio.sleep(0)   # (either may still call first: the test does not depend on it)
        second = asyncio.ensure_future(fly_mission(mission(HOMES[0]), url=url, out=outs[1],
                                                   speedup=SPEEDUP, process_exit=url.process_exit))
        results = await asyncio.gather(first, second)
    assert "ignoring datagrams from 127.0.0.1:" in (tmp_path / "sim.log").read_text()
    assert any(r.status == "completed" for r in results)
    spans = []
    for result in results:
        if result.status == "failed":
            assert result.reason.startswith("connect: no autopilot with MAVLink system id")
            assert assert_only_own_vehicle(result.mcap_path, HOMES[0]) == 0
        else:
            assert result.status == "completed"
            assert assert_only_own_vehicle(result.mcap_path, HOMES[0]) > 50
            t = read_recording(result.mcap_path).vehicle_times_ns("/vehicle/global_position")
            spans.append((t[0], t[-1]))
    if len(spans) == 2:   # one after the other, in the simulator's own vehicle time
        (a0, a1), (b0, b1) = sorted(spans)
        assert a1 < b0


async def test_two_simulators_cannot_be_forced_onto_one_port():
    """The simulator binds without SO_REUSEADDR: a second one asked for a port in use
    refuses to start and says why, instead of sharing it."""
    first = await asyncio.to_thread(start_sitl, SimConfig(port=0, speedup=SPEEDUP, system_id=51))
    try:
        taken = first.local_port
        assert first.url == f"udpout://127.0.0.1:{taken}"
        with pytest.raises(SitlError, match=f"cannot bind UDP port 127.0.0.1:{taken}: Address already in use"):
            await asyncio.to_thread(start_sitl, SimConfig(port=0, bind_port=taken, speedup=SPEEDUP, system_id=52))
        assert first.alive
    finally:
        first.stop()


async def test_embedded_vehicles_side_by_side_get_distinct_ports_and_system_ids():
    async with sitl("embedded", home=home_tuple(HOMES[0]), speedup=SPEEDUP) as a, \
            sitl("embedded", home=home_tuple(HOMES[1]), speedup=SPEEDUP) as b:
        assert a != b and a.system_id != b.system_id
        assert {a.system_id, b.system_id}.isdisjoint({0, 1, 245, 255})   # 1: every autopilot's default
