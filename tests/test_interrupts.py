"""Stop signals and harness errors never abandon a vehicle in the air: SIGINT, SIGTERM and
SIGHUP command the return, close the recording with outcome `aborted` naming the signal
and exit 128 + N (`fly`, `run`: verdicts and report of what finished); any exception
inside a flight goes through make-safe and closes the recording too. Real `flighttest`
processes on the embedded SITL, judged by their MCAPs."""
import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flighttest import interrupts
from flighttest.backends import sitl
from flighttest.flight import fly_mission
from flighttest.recorder import read_recording
from planner.mission.missionfile import write_plan

from flight_fixtures import flight_events
from test_flight import HOME, SPEEDUP, out_and_back_mission, square_mission

WAIT_WALL_S = 120.0  # bounds every wait on a subprocess, so a broken harness cannot hang the suite


def test_a_stop_signal_cancels_the_coroutine_with_its_name_and_raises_interrupted():
    seen = []

    async def main():
        os.kill(os.getpid(), signal.SIGTERM)
        try:
            await asyncio.sleep(30)
        except asyncio.CancelledError as cancelled:
            seen.append(interrupts.stop_signal_of(cancelled))
            raise

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(interrupts.Interrupted) as info:
        interrupts.run(main())
    assert seen == ["SIGTERM"] and info.value.exit_code == 143 and str(info.value) == "interrupted by SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored


def test_a_coroutine_that_handles_the_cancellation_still_ends_interrupted():
    async def main():
        os.kill(os.getpid(), signal.SIGHUP)
        try:
            await asyncio.sleep(30)
        except asyncio.CancelledError:
            return "wrote what it had"  # e.g. a run's partial verdicts

    # interrupts.run leaves a signal the process ignores ignored (nohup's SIGHUP): this test
    # asks for SIGHUP's usual disposition whatever started the test run.
    before = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        with pytest.raises(interrupts.Interrupted) as info:
            interrupts.run(main())
    finally:
        signal.signal(signal.SIGHUP, before)
    assert info.value.exit_code == 129
    assert interrupts.run(asyncio.sleep(0, "done")) == "done"
    assert interrupts.stop_signal_of(asyncio.CancelledError()) is None


def cli(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flighttest.cli", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def recorded_events(path: Path) -> list[dict]:
    """The flight events recorded so far (the recorder flushes every wall second)."""
    try:
        return list(read_recording(path).topic("/flight/event"))
    except (FileNotFoundError, ValueError, KeyError):
        return []  # not there yet, or caught mid-write


def wait_for_event(path: Path, event: str, proc: subprocess.Popen) -> float:
    """Until the recording at `path` has `event`; its vehicle time."""
    give_up = time.monotonic() + WAIT_WALL_S
    while time.monotonic() < give_up and proc.poll() is None:
        found = [e["t"] for e in recorded_events(path) if e["event"] == event]
        if found:
            return found[0]
        time.sleep(0.1)
    proc.kill()
    raise AssertionError(f"no {event!r} in {path} (process ended with {proc.poll()}): "
                         f"{proc.communicate()[1][-2000:]}")


def last_vehicle_time(path: Path) -> float:
    return read_recording(path).topic("/vehicle/global_position")[-1]["t"]


def assert_returned_after(recording, t_signal: float, by: str) -> None:
    """RTL commanded and taken after the signal, the mission never finished."""
    events = [(e["event"], e["detail"]) for e in recording.topic("/flight/event")]
    assert ("failsafe", f"commanded RTL: flight aborted by {by}") in events
    assert "mission_finished" not in [e for e, _ in events]
    modes = [(m["t"], m["mode"]) for m in recording.topic("/vehicle/flight_mode")]
    assert any(t >= t_signal and mode == "RETURN_TO_LAUNCH" for t, mode in modes), modes


@pytest.mark.slow
@pytest.mark.parametrize("stop, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_fly_stopped_in_the_air_returns_and_closes_the_recording(tmp_path, stop, code):
    write_plan(out_and_back_mission(), tmp_path / "m.plan")
    out = tmp_path / "m.mcap"
    proc = cli("fly", "m.plan", "--speedup", str(SPEEDUP), "--out", str(out), cwd=tmp_path)
    wait_for_event(out, "takeoff", proc)
    t_signal = last_vehicle_time(out)
    proc.send_signal(stop)
    _, err = proc.communicate(timeout=WAIT_WALL_S)
    assert proc.returncode == code, err
    assert f"flighttest fly: interrupted by {stop.name}" in err and "Traceback" not in err
    recording = read_recording(out)  # footer written: a whole file
    assert recording.metadata["outcome"] == {"status": "aborted", "reason": f"interrupted by {stop.name}"}
    assert_returned_after(recording, t_signal, stop.name)


THREE_FLIGHTS = """\
name = "three"
description = "three flights one after the other"

[map]
source = "montecarlo"
seed = 11

[sitl]
speedup = 40

[criteria]
completed = true

[defaults]
algorithm = "vwsga+"
alpha_deg = 60
z_min = 30
z_max = 40

[[flights]]
label = "first"

[[flights]]
label = "second"

[[flights]]
label = "third"
"""


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "processes"])
def test_run_stopped_mid_flight_judges_and_reports_what_finished(tmp_path, executor):
    """One flight at a time: the first finished, the second stopped in the air, the third
    waiting (cancelled at once: the second is still waited for while it makes safe). With
    a process pool the signal reaches the runner only, which passes it on to its worker."""
    (tmp_path / "three.toml").write_text(THREE_FLIGHTS)
    proc = cli("run", "three.toml", "--jobs", "1", "--out", "runs", "--no-progress", "--executor", executor,
               cwd=tmp_path)
    give_up = time.monotonic() + WAIT_WALL_S
    while not list(tmp_path.glob("runs/three-*/t000-second.mcap")) and time.monotonic() < give_up:
        time.sleep(0.1)  # the first flight flies meanwhile
    run_dir = next(tmp_path.glob("runs/three-*"))
    second = run_dir / "t000-second.mcap"
    wait_for_event(second, "takeoff", proc)
    t_signal = last_vehicle_time(second)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=WAIT_WALL_S)
    assert proc.returncode == 143, err
    assert "run interrupted by SIGTERM: verdicts and report of the 1 finished flight(s) of 3" in err
    assert "flighttest run: interrupted by SIGTERM" in err and "Traceback" not in err

    run = json.loads((run_dir / "run.json").read_text())
    assert run["interrupted"] == "interrupted by SIGTERM" and run["passed"] is False
    first, aborted, waiting = run["flights"]
    assert (first["label"], first["status"]) == ("first", "completed")
    assert [(v["criterion"], v["passed"]) for v in first["verdicts"]] == [
        ("mission completed", True), ("predicted landing with >= 25% battery", True)]
    assert (aborted["label"], aborted["status"], aborted["reason"]) == ("second", "aborted",
                                                                       "interrupted by SIGTERM")
    assert aborted["mcap"] == str(Path("runs") / run_dir.name / "t000-second.mcap")
    assert (waiting["status"], waiting["reason"], waiting["mcap"]) == (
        "aborted", "not flown: the run was interrupted by SIGTERM", None)
    verdicts = (run_dir / "verdicts.txt").read_text()
    assert verdicts.startswith("scenario three: INTERRUPTED (interrupted by SIGTERM): 1 of 3 flight(s) finished")
    assert "second#0  aborted (flying: interrupted by SIGTERM)" in verdicts
    assert "first" in (run_dir / "table.txt").read_text()  # the report covers the finished flight

    recording = read_recording(second)
    assert recording.metadata["outcome"] == {"status": "aborted", "reason": "interrupted by SIGTERM"}
    assert_returned_after(recording, t_signal, "SIGTERM")
    assert read_recording(run_dir / "t000-first.mcap").metadata["outcome"]["status"] == "completed"


@pytest.mark.slow
async def test_an_exception_inside_a_flight_makes_the_vehicle_safe_and_closes_the_recording(tmp_path):
    """A harness bug in the air (here: the progress callback raising) is raised, but only
    after the vehicle was sent home and followed down, and the recording closed."""
    out = tmp_path / "bug.mcap"

    def broken_display(event):
        if event.step == "mission_finished" and event.alt_rel_m > 15.0:
            raise RuntimeError("display broke")

    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        with pytest.raises(RuntimeError, match="display broke"):
            await fly_mission(square_mission(), url=url, out=out, speedup=SPEEDUP, progress=broken_display)
    recording = read_recording(out)
    reason = "internal error in step mission_finished: RuntimeError: display broke"
    assert recording.metadata["outcome"] == {"status": "failed", "reason": reason}
    events = [(e["event"], e["detail"]) for e in flight_events(recording)]
    assert events[-4:-2] == [("error", reason), ("failsafe", "commanded RTL")]
    assert [e for e, _ in events[-2:]] == ["landed", "disarmed"]
    final = recording.topic("/vehicle/state")[-1]
    assert (final["armed"], final["landed_state"]) == (False, "ON_GROUND")


@pytest.mark.slow
async def test_cancelled_on_the_ground_armed_is_disarmed(tmp_path):
    out = tmp_path / "ground.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP) as url:
        flight = None

        def cancel_once_armed(event):
            if event.step == "armed" and event.armed:
                flight.cancel()
        flight = asyncio.ensure_future(fly_mission(square_mission(), url=url, out=out,
                                                   speedup=SPEEDUP, progress=cancel_once_armed))
        with pytest.raises(asyncio.CancelledError):
            await flight
    recording = read_recording(out)
    assert recording.metadata["outcome"] == {"status": "aborted", "reason": "cancelled by the user"}
    events = [(e["event"], e["detail"]) for e in recording.topic("/flight/event")]
    assert ("disarmed", "commanded disarm: flight aborted by the user") in events
    assert recording.topic("/vehicle/state")[-1]["armed"] is False
