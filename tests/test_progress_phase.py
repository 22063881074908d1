"""Live progress that tells the truth (issue 12, item 1): the phase from the vehicle's
own state, the distance flown and left, and the time left — judged on a real MAVSDK
flight on the embedded SITL, and on the pure phase rule."""
import math

import pytest

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.backends import sitl
from flighttest.flight import fly_mission
from flighttest.phase import flight_phase, remaining
from flighttest.progress import progress_line
from scenarios.progress import RunProgress

SPEEDUP = 20.0


def phase(**kw):
    state = dict(armed=True, in_air=True, landed_state="IN_AIR", mode="MISSION", flown_before=True,
                 waypoint=0, total=4, mission_started=True, distance_home_m=50.0)
    return flight_phase(**{**state, **kw})


def test_the_phase_comes_from_the_vehicle_not_from_the_step_awaited():
    assert phase(in_air=False, armed=False, flown_before=False) == "on the ground"
    assert phase(in_air=False, flown_before=False) == "armed"
    assert phase(landed_state="TAKING_OFF") == "climbing"
    assert phase(mission_started=False) == "climbing"
    assert phase(waypoint=2) == "surveying waypoint 3/4"
    assert phase(mode="RETURN_TO_LAUNCH") == "returning"                 # high above, far from home
    assert phase(mode="RETURN_TO_LAUNCH", distance_home_m=1.0) == "descending"
    assert phase(mode="LAND") == "descending" and phase(mode="HOLD") == "holding"
    assert phase(in_air=False, armed=False) == "landed"


def test_what_is_left_shrinks_along_the_plan():
    mission = local_mission(MEADOWBROOK, [[0, 0, 20], [100, 0, 20]], name="line", takeoff_alt_agl=20)
    start = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m + 20)
    w0, w1 = mission.waypoints
    at_start = remaining(mission, here=start, passed=0, speed_ms=5.0)
    at_end = remaining(mission, here=(w1.lat_deg, w1.lon_deg, w1.alt_amsl_m), passed=2, speed_ms=5.0)
    # 100 out, 100 back, 20 down; then only the return and the descent.
    assert at_start.distance_m == pytest.approx(220.0, abs=0.5)
    assert at_end.distance_m == pytest.approx(120.0, abs=0.5)
    assert at_start.time_s > at_end.time_s > 100.0 / 5.0


@pytest.mark.slow
async def test_a_flight_reports_its_phases_in_order_with_distance_flown_and_left(tmp_path):
    mission = local_mission(MEADOWBROOK, [[0, 0, 20], [60, 0, 20], [60, 40, 20]], name="square", takeoff_alt_agl=20)
    seen = []
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    async with sitl("embedded", home=home, speedup=SPEEDUP) as url:
        result = await fly_mission(mission, url=url, out=tmp_path / "f.mcap", speedup=SPEEDUP, progress=seen.append,
                                   process_exit=url.process_exit)
    assert result.status == "completed", result.reason
    order = []
    for event in seen:
        if event.phase and (not order or order[-1] != event.phase):
            order.append(event.phase)
    main = [p for p in order if p in ("climbing", "surveying waypoint 2/3", "surveying waypoint 3/3",
                                      "returning", "descending", "landed")]
    assert main == ["climbing", "surveying waypoint 2/3", "surveying waypoint 3/3", "returning", "descending",
                    "landed"], order
    # Never "landed" while still high up (the old display said so in the RTL at 60 m).
    assert all(e.alt_rel_m < 1.0 for e in seen if e.phase == "landed")
    flown = [e.flown_m for e in seen if math.isfinite(e.flown_m)]
    assert flown == sorted(flown) and flown[-1] > 60 + 40 + math.hypot(60, 40)
    left = [e for e in seen if math.isfinite(e.remaining_m)]
    assert left[0].remaining_m > left[-1].remaining_m and left[-1].remaining_m < 25.0
    assert any("to go" in progress_line(e) and "surveying" in progress_line(e) for e in seen)
    # Foxglove's LocationFix says how good the fix is: the receiver's 0.5 m / 0.8 m accuracy.
    from flighttest.recorder import read_recording
    fix = read_recording(tmp_path / "f.mcap").topic("/vehicle/location_fix")[-1]
    assert fix["position_covariance_type"] == 2
    assert fix["position_covariance"] == pytest.approx([0.25, 0, 0, 0, 0.25, 0, 0, 0, 0.64])


def test_run_table_shows_what_the_vehicle_is_doing():
    from flighttest.progress import ProgressEvent
    from rich.console import Console
    progress = RunProgress("demo", 1, console=Console(record=True, width=160), live=False)

    class Job:
        key = "lawn#0"
    progress.started(Job())
    progress.progress("lawn#0", "flying", ProgressEvent(step="mission_finished", t_s=60.0, mode="MISSION", waypoint=2,
                                                        total=8, battery_pct=80.0, alt_rel_m=30.0, armed=True,
                                                        status_text="", phase="surveying waypoint 3/8",
                                                        flown_m=420.0, remaining_m=1250.0, remaining_s=190.0))
    row = progress.running["lawn#0"]
    assert row["stage"] == "surveying waypoint 3/8" and row["flown"] == "420 m"
    assert row["left"] == "to go 1.2 km (~03:10)"
