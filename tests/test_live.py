"""Watching a flight live (issue 25.2-3): `fly --live foxglove` serves every recorded
topic on the Foxglove SDK's WebSocket server while the embedded vehicle flies, and a
viewer that stalls costs the recording nothing (same message counts per topic)."""
import asyncio
import contextlib
import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.live import LiveError, LiveFeed, parse_live
from flighttest.recorder import read_recording
from planner.mission.missionfile import write_plan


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


def _mission_plan(tmp_path):
    mission = local_mission(MEADOWBROOK, [(0, 0, 15), (50, 0, 15), (50, 50, 15), (0, 0, 15)], name="live",
                            takeoff_alt_agl=15.0)
    plan = tmp_path / "live.plan"
    write_plan(mission, plan)
    return plan


def _fly(plan, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "flighttest.cli", "fly", str(plan), "--speedup", "10",
                             "--gcs", "none", "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


async def _watch(url: str, *, stall_after: int | None, until) -> dict:
    """A Foxglove WebSocket client: the advertised channels, and message counts per
    subscribed channel; with `stall_after` it stops reading after that many messages."""
    import websockets

    seen = {"advertised": {}, "messages": {}}
    deadline = time.monotonic() + 120
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None)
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

    results = {}
    for case, stall in (("live", None), ("stalled", 5)):
        port = free_tcp_port()
        proc = _fly(plan, tmp_path / f"{case}.mcap", "--live", f"foxglove=ws://127.0.0.1:{port}")
        results[case] = asyncio.run(_watch(f"ws://127.0.0.1:{port}", stall_after=stall,
                                           until=lambda: proc.poll() is not None))
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert f"live: foxglove at ws://127.0.0.1:{port}" in err
        assert "messages live" in out
        recording = read_recording(tmp_path / f"{case}.mcap")
        live = recording.metadata["live"]
        assert live["sink"] == "foxglove" and int(live["offered"]) == sum(
            len(v) for v in recording.messages.values())
        # the recording's content does not depend on the viewer: same topics, counts within a
        # flight's own variation (each run is its own flight)
        for topic, messages in plain.messages.items():
            assert topic in recording.messages, (case, topic)
            assert abs(len(recording.messages[topic]) - len(messages)) <= max(3, 0.1 * len(messages)), (case, topic)
        results[case]["recording"] = recording

    watched = results["live"]
    for topic in ("/vehicle/global_position", "/vehicle/attitude", "/vehicle/battery", "/mission/progress",
                  "/map/scene"):
        assert topic in watched["advertised"], (topic, sorted(watched["advertised"]))
    position = watched["advertised"]["/vehicle/global_position"]
    assert position["encoding"] == "json" and position["schemaEncoding"] == "jsonschema"
    assert "lat_deg" in position["schema"]
    assert watched["messages"].get("/vehicle/global_position", 0) > 50
    assert sum(watched["messages"].values()) > 0.5 * int(results["live"]["recording"].metadata["live"]["offered"])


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
    """The vehicle on the map and in 3-D, its track, altitude and battery series."""
    with rerun_saving(tmp_path / "live.rrd") as (url, rows):
        proc = _fly(_mission_plan(tmp_path), tmp_path / "r.mcap", "--live", f"rerun={url}")
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "live: rerun at rerun+http://127.0.0.1:" in err and " 0 dropped" in out
    positions = len(read_recording(tmp_path / "r.mcap").topic("/vehicle/global_position"))
    for entity in ("/world/live/vehicle", "/geo/live/vehicle", "/series/altitude/live"):
        assert rows.get(entity) == positions, (entity, rows)
    assert rows.get("/series/battery/live", 0) > 10 and rows.get("/world/live/flown", 0) > 5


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
