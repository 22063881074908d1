"""Watching a flight live (issue 25.2-3): `fly --live foxglove` serves every recorded
topic on the Foxglove SDK's WebSocket server while the embedded vehicle flies (a client
that connects late still gets the scene and the mission), a viewer that stalls costs
the recording nothing (same message counts per topic) and the summary says what was
and was not counted; `--live rerun` draws what `review` draws, under its entity names;
`run` and `fly-operation` stream every flight."""
import asyncio
import contextlib
import dataclasses
import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.live import LiveError, LiveFeed, parse_live
from flighttest.recorder import read_recording
from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.proxy import GeoOrigin
from planner.mission.missionfile import write_plan
from planner.vehicle.camera import THERMAL_46

MAP = Path(__file__).parent / "data" / "two_blocks_map.json"   # two blocks of trees on 24 x 20 m
SPEEDUP = "30"

FEED = re.compile(r"(\d+) of (\d+) messages passed on, (\d+) dropped in the feed")


def _dropped(summary: str) -> int:
    """What a live summary says the feed dropped, checked to add up (passed + dropped =
    offered). A loaded host may drop: that is the bounded queue keeping the recording whole."""
    found = FEED.search(summary)
    assert found, summary
    passed, offered, dropped = map(int, found.groups())
    assert passed + dropped == offered, summary
    return dropped



def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_values_are_checked():
    assert parse_live("foxglove") == ("foxglove", "") and parse_live("Rerun") == ("rerun", "")
    assert parse_live("foxglove=ws://127.0.0.1:9000") == ("foxglove", "ws://127.0.0.1:9000")
    for bad in ("mcap", "foxglove=127.0.0.1", "foxglove=ws://h:port"):
        with pytest.raises(LiveError):
            parse_live(bad)


def test_a_stalled_viewer_loses_messages_never_the_caller():
    """The feed's queue is bounded: a publish that never returns fills it, then every
    further offer is dropped at once and counted; nothing waits."""
    stall = threading.Event()
    feed = LiveFeed("test", lambda *_: stall.wait(), capacity=10)
    tap = feed.tap("/v1")
    started = time.monotonic()
    for i in range(1000):
        tap.offer("/vehicle/battery", {}, i, b"{}")
    assert time.monotonic() - started < 1.0
    stats = tap.snapshot()
    assert stats.offered == 1000 and 1000 - 11 <= stats.dropped <= 1000 - 10   # one taken by the stalled publish
    stall.set()
    feed.close()
    broken = LiveFeed("broken", lambda *_: 1 / 0)
    tap = broken.tap()
    tap.offer("/a", {}, 0, b"{}")
    time.sleep(0.2)
    tap.offer("/a", {}, 1, b"{}")
    assert "ZeroDivisionError" in tap.snapshot().error and tap.snapshot().dropped == 1
    broken.close()
    # At the close, what a viewer that stopped taking messages never got is dropped too,
    # and the close does not wait for it longer than it was told.
    stall.clear()
    feed = LiveFeed("stuck", lambda *_: stall.wait(), capacity=10)
    tap = feed.tap()
    for i in range(5):
        tap.offer("/vehicle/battery", {}, i, b"{}")
    started = time.monotonic()
    feed.close(stall_s=0.3)
    assert time.monotonic() - started < 2.0
    assert tap.snapshot().offered == 5 and tap.snapshot().dropped == 4   # one taken by the stalled publish
    stall.set()


LAUNCH = (4.0, 2.0)   # in the map's frame: not its origin, so that a frame about the first fix shows


def _mission_plan(tmp_path, camera=None):
    """A lap over the map's two blocks (a minute of vehicle time)."""
    lat, lon, amsl = enu_to_geodetic(MEADOWBROOK, np.array([[*LAUNCH, 0.0]]))[0]
    lap = np.array([(2, 2, 15), (22, 2, 15), (22, 18, 15), (2, 2, 15)], dtype=float) - [*LAUNCH, 0.0]
    mission = local_mission(GeoOrigin(lat, lon, amsl), lap, name="live", takeoff_alt_agl=15.0)
    plan = tmp_path / "live.plan"
    write_plan(dataclasses.replace(mission, camera=camera), plan)
    return plan


def _fly(plan, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "flighttest.cli", "fly", str(plan), "--speedup", SPEEDUP,
                             "--gcs", "none", "--map", str(MAP), "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _table_text(out: str) -> str:
    """The summary table's cells as one line (rich wraps long cells)."""
    return " ".join(line.strip(" │") for line in out.splitlines() if "│" in line)


def _seen() -> dict:
    return {"advertised": {}, "messages": {}, "scene": None, "frames": set()}


async def _watch(url: str, *, stall_after: int | None = None, until, after=lambda: True, seen=None) -> dict:
    """A Foxglove WebSocket client: the advertised channels, and message counts per
    subscribed channel (the first scene message too, and the parent frames of /tf), into
    `seen` as they come; it connects once `after()` holds; with `stall_after` it stops
    reading after that many messages."""
    import websockets

    seen = _seen() if seen is None else seen
    while not after():
        if until():
            return seen
        await asyncio.sleep(0.05)
    deadline = time.monotonic() + 120
    while True:
        try:
            small = {}
            if stall_after is not None:   # a viewer that stops reading, with little room to hide it
                sock = socket.socket()
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                try:
                    sock.connect(("127.0.0.1", int(url.rsplit(":", 1)[1])))
                except OSError:
                    sock.close()
                    raise
                small = {"sock": sock, "max_queue": 1, "close_timeout": 0.5}   # its close is not heard either
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None,
                                          **small)
            break
        except OSError:
            if time.monotonic() > deadline or until():
                return seen
            await asyncio.sleep(0.2)
    async with ws:
        next_id, subscribed, count = 1, {}, 0
        while not until():
            try:
                frame = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") == "advertise":
                    subs = []
                    for ch in op["channels"]:
                        seen["advertised"][ch["topic"]] = ch
                        subscribed[next_id] = ch["topic"]
                        subs.append({"id": next_id, "channelId": ch["id"]})
                        next_id += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame[0] == 1:   # message data: opcode, subscription id, log time, payload
                topic = subscribed.get(int.from_bytes(frame[1:5], "little"))
                seen["messages"][topic] = seen["messages"].get(topic, 0) + 1
                if topic == "/map/scene" and seen["scene"] is None:
                    seen["scene"] = json.loads(frame[13:])
                elif topic == "/tf":
                    seen["frames"].add(json.loads(frame[13:])["parent_frame_id"])
                count += 1
                if stall_after is not None and count >= stall_after:
                    while not until():   # a viewer that stops reading (its socket fills up)
                        await asyncio.sleep(0.2)
                    break
    return seen


@pytest.mark.slow
def test_foxglove_clients_see_the_topics_live_and_a_stalled_one_costs_the_recording_nothing(tmp_path):
    plan = _mission_plan(tmp_path)
    baseline = _fly(plan, tmp_path / "plain.mcap")
    assert baseline.wait(timeout=300) == 0, baseline.stderr.read()
    plain = read_recording(tmp_path / "plain.mcap")

    async def watch(url, proc, stall):
        """A client from the start; beside a reading one, a second that connects once the
        vehicle flies, after the scene, the mission and the map -> home transform went
        out, once each."""
        done = lambda: proc.poll() is not None   # noqa: E731
        early = _seen()
        if stall is not None:
            return await _watch(url, stall_after=stall, until=done, seen=early), None
        flying = lambda: early["messages"].get("/vehicle/global_position", 0) > 50   # noqa: E731
        return await asyncio.gather(_watch(url, until=done, seen=early), _watch(url, until=done, after=flying))

    results, summaries = {}, {}
    for case, stall in (("live", None), ("stalled", 5)):
        port = free_tcp_port()
        proc = _fly(plan, tmp_path / f"{case}.mcap", "--live", f"foxglove=ws://127.0.0.1:{port}")
        results[case] = asyncio.run(watch(f"ws://127.0.0.1:{port}", proc, stall))
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert f"live: foxglove at ws://127.0.0.1:{port}" in err
        summaries[case] = _table_text(out)
        recording = read_recording(tmp_path / f"{case}.mcap")
        live = recording.metadata["live"]
        assert live["sink"] == "foxglove" and int(live["offered"]) == sum(
            len(v) for v in recording.messages.values())
        # the recording's content does not depend on the viewer: same topics, counts within a
        # flight's own variation (each run is its own flight)
        for topic, messages in plain.messages.items():
            assert topic in recording.messages, (case, topic)
            assert abs(len(recording.messages[topic]) - len(messages)) <= max(3, 0.1 * len(messages)), (case, topic)
        results[case] += (recording,)

    watched, late, recording = results["live"]
    for topic in ("/vehicle/global_position", "/vehicle/attitude", "/vehicle/battery", "/mission/progress",
                  "/map/scene"):
        assert topic in watched["advertised"], (topic, sorted(watched["advertised"]))
    position = watched["advertised"]["/vehicle/global_position"]
    assert position["encoding"] == "json" and position["schemaEncoding"] == "jsonschema"
    assert "lat_deg" in position["schema"]
    assert watched["messages"].get("/vehicle/global_position", 0) > 50
    assert sum(watched["messages"].values()) > 0.5 * int(recording.metadata["live"]["offered"])
    # The one-off topics reach a client that subscribes after they were sent: the trees and
    # the route in the 3D scene, the route on the map, the map -> home transform, the mode.
    assert late["messages"].get("/vehicle/global_position", 0) > 10
    for topic in ("/map/scene", "/mission/geojson", "/vehicle/flight_mode", "/vehicle/state"):
        assert late["messages"].get(topic, 0) >= 1, (topic, late["messages"])
    assert {e["id"] for e in late["scene"]["entities"]} == {"trees", "boundary", "planned_route"}
    assert "map" in late["frames"], late["frames"]
    # What the summary counts, and what it cannot: the server's own per-client backlog.
    _dropped(summaries["live"])
    assert ("dropped in the feed; 2 clients; the server does not count what it drops from a client's "
            "1024-message backlog, it reported none full") in summaries["live"], summaries["live"]
    # A minute's flight (2,700 messages) fits the stalled client's socket buffers (megabytes
    # on loopback) and its backlog: the server dropped nothing, and says so (the next test
    # makes it drop).
    stalled = summaries["stalled"]
    _dropped(stalled)
    assert ("dropped in the feed; 1 client; the server does not count what it drops from a client's "
            "1024-message backlog, it reported none full") in stalled, stalled


def test_the_summary_names_a_stalled_client_the_server_dropped_messages_for(tmp_path):
    """The SDK counts nothing it drops from a client's backlog; its log says when it had
    to, naming the client: the summary passes that on. A real server and a real client
    that stops reading after five messages, fed far more than its socket buffers hold."""
    from flighttest.live import open_live

    port = free_tcp_port()
    feed, url = open_live(f"foxglove=ws://127.0.0.1:{port}")
    tap, sent = feed.tap(), threading.Event()

    def flight():
        time.sleep(1.0)   # the client subscribes to the first channel
        for i in range(30000):
            tap.offer("/vehicle/battery", {"title": "Battery"}, i, b'{"t": %d, "pad": "%s"}' % (i, b"x" * 200))
            if i % 200 == 0:
                time.sleep(0.01)   # at a flight's pace, so the feed's queue keeps up: the server is what drops
        time.sleep(1.0)
        sent.set()

    try:
        tap.offer("/vehicle/battery", {"title": "Battery"}, 0, b'{"t": 0}')
        threading.Thread(target=flight, daemon=True).start()
        seen = asyncio.run(_watch(url, stall_after=5, until=sent.is_set))
    finally:
        feed.close()
    assert seen["messages"] == {"/vehicle/battery": 5}
    summary = tap.snapshot().describe()
    assert summary.startswith("foxglove: ") and _dropped(summary) < 30001, summary
    assert ("dropped in the feed; 1 client; the server does not count what it drops from a client's 1024-message "
            "backlog, it reported a full one for 127.0.0.1:") in summary, summary


@contextlib.contextmanager
def rerun_saving(rrd: Path):
    """A Rerun gRPC server that saves what it is sent (`rerun --save`), as a viewer would
    show it; yields its URL; afterwards the rows per entity it saved are in the dict."""
    from rerun.chunk import RrdReader

    port = free_tcp_port()
    viewer = subprocess.Popen([str(Path(sys.executable).with_name("rerun")), "--save", str(rrd), "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows: dict[str, int] = {}
    try:
        until = time.monotonic() + 30
        while time.monotonic() < until:   # its gRPC port is up
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        yield f"rerun+http://127.0.0.1:{port}/proxy", rows
    finally:
        time.sleep(1.0)
        for stop in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):   # Ctrl-C, as its help says; then harder
            viewer.send_signal(stop)
            try:
                viewer.wait(timeout=30)
                break
            except subprocess.TimeoutExpired:
                continue
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows


@pytest.mark.slow
def test_rerun_gets_the_flight_as_it_flies_under_reviews_entity_names(tmp_path):
    """The map's trees, the planned route and the target names from the start, then the
    vehicle on the map and in 3-D with its camera's footprint, its track, the altitude,
    speed, distance and battery series and the events: `review`'s entities for the same
    flight, in its frame, less those that need the whole flight."""
    from rerun.chunk import RrdReader

    from logs.review import write_rerun

    plan = _mission_plan(tmp_path, camera=THERMAL_46)
    targets = tmp_path / "targets.json"
    targets.write_text(json.dumps([{"name": "T", "x": 12.0, "y": 10.0, "width_m": 0.6, "length_m": 1.8}]))
    with rerun_saving(tmp_path / "live.rrd") as (url, rows):
        proc = _fly(plan, tmp_path / "r.mcap", "--live", f"rerun={url}", "--targets", str(targets))
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "live: rerun at rerun+http://127.0.0.1:" in err
        dropped = _dropped(_table_text(out))
    positions = len(read_recording(tmp_path / "r.mcap").topic("/vehicle/global_position"))
    for entity in ("/world/test/vehicle", "/geo/test/vehicle", "/world/test/footprint"):
        assert positions - dropped <= rows.get(entity, 0) <= positions, (entity, dropped, rows)
    # and the plot's colour and legend
    assert positions - dropped + 1 <= rows.get("/series/altitude/test", 0) <= positions + 1, rows
    for entity in ("/series/battery/test", "/series/speed/test", "/series/distance/test", "/world/test/flown",
                   "/geo/test/track", "/log/test"):
        assert rows.get(entity, 0) > 10, (entity, rows)
    for entity in ("/world/map/polyhedra", "/geo/map/polyhedra", "/world/map/boundary", "/world/test/planned",
                   "/world/targets"):
        assert rows.get(entity) == 1, (entity, rows)   # static, once

    write_rerun([tmp_path / "r.mcap"], save=tmp_path / "review.rrd")
    reviewed = {chunk.entity_path for chunk in RrdReader(tmp_path / "review.rrd").stream()}
    whole_flight = {"/world/test/targets", "/geo/test/targets", "/world/test/coverage_as_flown"}
    assert whole_flight <= reviewed, reviewed
    assert set(rows) == reviewed - whole_flight, (sorted(set(rows) ^ (reviewed - whole_flight)))
    # In review's frame, the map's: the vehicle starts at the launch point as placed on the map.
    live_start = _first_point(tmp_path / "live.rrd", "/world/test/vehicle")
    assert np.linalg.norm(live_start[:2] - LAUNCH) < 1.0, live_start


def _first_point(rrd: Path, entity: str) -> np.ndarray:
    from rerun.chunk import RrdReader

    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path == entity:
            return np.array(chunk.to_record_batch().column("Points3D:positions")[0].as_py()[0])
    raise AssertionError(f"{entity}: not in {rrd}")


@pytest.mark.slow
def test_an_operation_streams_every_vehicle_in_one_rerun_recording(tmp_path):
    """fly-operation --live: one stream, each vehicle's flight under its own name."""
    from test_operation_flight import EAST, WEST

    plans = []
    for m in (WEST, EAST):
        write_plan(m, tmp_path / f"{m.name}.plan")
        plans.append(str(tmp_path / f"{m.name}.plan"))
    with rerun_saving(tmp_path / "op.rrd") as (url, rows):
        done = subprocess.run([sys.executable, "-m", "flighttest.cli", "fly-operation", *plans, "--mode", "concurrent",
                               "--speedup", "20", "--gcs", "none", "--out", str(tmp_path / "op"), "--live",
                               f"rerun={url}"], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    for vehicle in ("vehicle1", "vehicle2"):
        assert rows.get(f"/world/{vehicle}/vehicle", 0) > 20 and rows.get(f"/geo/{vehicle}/vehicle", 0) > 20, rows


SMALL_SCENARIO = """
name = "live-small"
description = "one short lawnmower over two blocks, watched live"

[map]
source = "file"
path = "{map}"

[sitl]
backend = "embedded"
speedup = 40

[[flights]]
label = "lawn"
algorithm = "lawn70"
camera = "thermal"
z_min = 15
z_max = 20

[[targets]]
name = "A"
x = 12.0
y = 3.0
width_m = 0.6
length_m = 1.7
height_m = 0.3
"""


@pytest.mark.slow
def test_run_streams_its_flights_to_rerun_under_their_file_stems(tmp_path):
    """`run SCENARIO --live rerun=URL`: each flight under its file stem, the map, route,
    targets and footprint drawn as review draws them; the counts of every flight together."""
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_SCENARIO.format(map=MAP))
    with rerun_saving(tmp_path / "run.rrd") as (url, rows):
        done = subprocess.run([sys.executable, "-m", "flighttest.cli", "run", str(scenario), "--out", str(tmp_path),
                               "--no-progress", "--gcs", "none", "--live", f"rerun={url}"],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    assert "live: rerun: " in done.stderr, done.stderr
    dropped = _dropped(done.stderr)
    (mcap,) = tmp_path.glob("live-small-*/t000-lawn.mcap")
    positions = len(read_recording(mcap).topic("/vehicle/global_position"))
    for entity in ("/world/t000-lawn/vehicle", "/geo/t000-lawn/vehicle", "/world/t000-lawn/footprint"):
        assert positions - dropped <= rows.get(entity, 0) <= positions, (entity, dropped, rows)
    for entity in ("/world/map/polyhedra", "/geo/map/polyhedra", "/world/t000-lawn/planned", "/world/targets",
                   "/world/t000-lawn/fence/0"):
        assert rows.get(entity) == 1, (entity, rows)
    for quantity in ("altitude", "speed", "distance", "battery"):
        assert rows.get(f"/series/{quantity}/t000-lawn", 0) > 10, (quantity, rows)


@pytest.mark.slow
def test_an_operation_serves_every_vehicle_on_one_foxglove_server(tmp_path):
    """fly-operation --live foxglove: one server, each vehicle's topics under /vehicleN."""
    from test_operation_flight import EAST, WEST

    plans = []
    for m in (WEST, EAST):
        write_plan(m, tmp_path / f"{m.name}.plan")
        plans.append(str(tmp_path / f"{m.name}.plan"))
    port = free_tcp_port()
    proc = subprocess.Popen([sys.executable, "-m", "flighttest.cli", "fly-operation", *plans, "--mode", "concurrent",
                             "--speedup", "20", "--gcs", "none", "--out", str(tmp_path / "op"), "--live",
                             f"foxglove=ws://127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = asyncio.run(_watch(f"ws://127.0.0.1:{port}", until=lambda: proc.poll() is not None))
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    for vehicle in ("vehicle1", "vehicle2"):
        for topic in ("/vehicle/global_position", "/vehicle/battery", "/map/scene", "/mission/geojson", "/tf"):
            assert f"/{vehicle}{topic}" in seen["advertised"], (vehicle, topic, sorted(seen["advertised"]))
        for topic in ("/vehicle/global_position", "/map/scene", "/mission/geojson"):
            assert seen["messages"].get(f"/{vehicle}{topic}", 0) >= 1, (vehicle, topic, seen["messages"])
        assert seen["messages"][f"/{vehicle}/vehicle/global_position"] > 20
    assert "live: foxglove: " in out and " dropped in the feed; 1 client; " in out, out
    _dropped(out)
