"""The pre-flight check: impossible missions in a .plan or a .waypoints file are refused
by `flighttest fly` before anything starts (exit 2, the item and field named, no
recording written); the planner's own missions pass, and a WPL file flies."""
import dataclasses
import json
import math

import numpy as np
import pytest

from flighttest.cli import main
from flighttest.flight import fly_mission
from flighttest.mission_check import (MAX_DISTANCE_M, FlightLimits, check_flyable, check_mission_flyable,
                                      mission_problems)
from flighttest.recorder import read_recording
from planner.constraints import Constraints
from planner.maps.generators import monte_carlo_map
from planner.mission.missionfile import (MissionError, mission_file_of, read_mission_file, read_wpl, write_plan,
                                         write_wpl)
from planner.pipeline import ALGORITHMS, plan_mission

from test_flight import square_mission

# Item numbers of the planner's files: 1 takeoff, 2 change speed, 3.. waypoints, last RTL.
TAKEOFF, SPEED, FIRST_WP = 1, 2, 3
LAT, LON, ALT, HOLD, ACCEPTANCE = 4, 5, 6, 0, 1


@pytest.fixture(scope="module")
def planned():
    proxy = monte_carlo_map(3)
    return {a: plan_mission(proxy, Constraints(alpha_deg=46.0, z_min=30.0, z_max=60.0), a).mission
            for a in ALGORITHMS}


def test_every_algorithms_exported_missions_pass(planned, tmp_path):
    for algorithm, mission in planned.items():
        write_plan(mission, tmp_path / f"{algorithm}.plan")
        write_wpl(mission, tmp_path / f"{algorithm}.waypoints")
        for suffix in (".plan", ".waypoints"):
            file = read_mission_file(tmp_path / f"{algorithm}{suffix}")
            assert list(mission_problems(file)) == [], (algorithm, suffix)
        assert check_mission_flyable(mission) is mission


def edited_plan(tmp_path, number: int, param: int, value, *, name="m.plan"):
    """The square mission as a .plan with param `param` of item `number` set to `value`
    (written as JSON text so that NaN and 1e6 stay what they are)."""
    path = tmp_path / name
    write_plan(square_mission(), path)
    doc = json.loads(path.read_text())
    doc["mission"]["items"][number - 1]["params"][param] = value
    path.write_text(json.dumps(doc))
    return path


def set_wpl_field(path, number: int, column: int, text: str):
    """Replace column `column` (of 12: seq, current, frame, command, p1..p7, autocontinue)
    of item `number` (0: the home line) of a WPL file."""
    lines = path.read_text().splitlines()
    fields = lines[1 + number].split("\t")
    fields[column] = text
    lines[1 + number] = "\t".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return path


def edited_wpl(tmp_path, number: int, param: int, text: str, *, name="m.waypoints"):
    """The square mission as WPL text with param `param` of item `number` set to `text`."""
    path = tmp_path / name
    write_wpl(square_mission(), path)
    return set_wpl_field(path, number, 4 + param, text)


REFUSALS = [
    # (make the file, the message after "<file>: ")
    (lambda d: edited_plan(d, FIRST_WP + 2, LAT, 95.0), "item 5 (NAV_WAYPOINT): latitude 95.0 is outside -90..90"),
    (lambda d: edited_plan(d, FIRST_WP, LAT, -91), "item 3 (NAV_WAYPOINT): latitude -91.0 is outside -90..90"),
    (lambda d: edited_plan(d, FIRST_WP + 1, LON, 200),
     "item 4 (NAV_WAYPOINT): longitude 200.0 is outside -180..180"),
    (lambda d: edited_plan(d, FIRST_WP, ALT, 1e6),
     "item 3 (NAV_WAYPOINT): altitude 1000000.0 m AMSL is above the ceiling of 988.0 m AMSL (home + 500 m)"),
    (lambda d: edited_plan(d, FIRST_WP, ALT, 100.0),
     "item 3 (NAV_WAYPOINT): altitude 100.0 m AMSL is below the floor of 388.0 m AMSL (home - 100 m)"),
    (lambda d: edited_plan(d, FIRST_WP, LAT, None),
     "item 3 (NAV_WAYPOINT): latitude is NaN (null in a .plan): a number is required"),
    (lambda d: edited_plan(d, FIRST_WP, ALT, None),
     "item 3 (NAV_WAYPOINT): altitude is NaN (null in a .plan): a number is required"),
    (lambda d: edited_plan(d, FIRST_WP, HOLD, math.inf), "item 3 (NAV_WAYPOINT): hold inf is not a finite number"),
    (lambda d: edited_plan(d, FIRST_WP + 1, HOLD, -5), "item 4 (NAV_WAYPOINT): hold -5.0 s is negative"),
    (lambda d: edited_plan(d, SPEED, 1, -1), "item 2 (DO_CHANGE_SPEED): speed -1.0 m/s is outside 0.5..40 m/s"),
    (lambda d: edited_plan(d, SPEED, 1, 1e-9), "item 2 (DO_CHANGE_SPEED): speed 1e-09 m/s is outside 0.5..40 m/s"),
    (lambda d: edited_plan(d, SPEED, 1, 0), "item 2 (DO_CHANGE_SPEED): speed 0.0 m/s is outside 0.5..40 m/s"),
    (lambda d: edited_plan(d, SPEED, 1, 400), "item 2 (DO_CHANGE_SPEED): speed 400.0 m/s is outside 0.5..40 m/s"),
    (lambda d: edited_plan(d, SPEED, 1, None),
     "item 2 (DO_CHANGE_SPEED): speed is NaN (null in a .plan): a number is required"),
    (lambda d: edited_plan(d, FIRST_WP + 3, ACCEPTANCE, -1),
     "item 6 (NAV_WAYPOINT): acceptance radius -1.0 m is negative (0 means the autopilot's default)"),
    (lambda d: edited_plan(d, TAKEOFF, ALT, 470.0),
     "item 1 (NAV_TAKEOFF): altitude 470.0 m AMSL is not above home (488.0 m AMSL): the takeoff must climb"),
    # WPL 110 text alike
    (lambda d: edited_wpl(d, FIRST_WP + 2, LAT, "95.0"), "item 5 (NAV_WAYPOINT): latitude 95.0 is outside -90..90"),
    (lambda d: edited_wpl(d, FIRST_WP, ALT, "nan"), "item 3 (NAV_WAYPOINT): altitude is NaN"),
    (lambda d: edited_wpl(d, FIRST_WP + 1, HOLD, "-5"), "item 4 (NAV_WAYPOINT): hold -5.0 s is negative"),
    (lambda d: edited_wpl(d, SPEED, 1, "0"), "item 2 (DO_CHANGE_SPEED): speed 0.0 m/s is outside 0.5..40 m/s"),
    (lambda d: edited_wpl(d, FIRST_WP, ACCEPTANCE, "-1"), "item 3 (NAV_WAYPOINT): acceptance radius -1.0 m is negative"),
]


@pytest.mark.parametrize("make, message", REFUSALS, ids=[m for _, m in REFUSALS])
def test_fly_refuses_an_impossible_mission_before_anything_starts(tmp_path, capsys, make, message):
    path = make(tmp_path)
    out = tmp_path / "never.mcap"
    assert main(["fly", str(path), "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith(f"flighttest fly: error: {path}: {message}")
    assert not out.exists()  # nothing started, nothing recorded


def test_json_nan_and_huge_numbers_are_named_too(tmp_path):
    path = tmp_path / "m.plan"
    write_plan(square_mission(), path)
    text = path.read_text()
    doc = json.loads(text)
    doc["mission"]["items"][2]["params"][LAT] = math.nan  # json writes the NaN token
    path.write_text(json.dumps(doc).replace('"params": [0.0, 2.0, 0.0', '"params": [1' + "0" * 400 + ', 2.0, 0.0', 1))
    problems = list(mission_problems(read_mission_file(path)))
    assert problems[0] == f"{path}: item 3 (NAV_WAYPOINT): hold inf is not a finite number"
    assert problems[1] == f"{path}: item 3 (NAV_WAYPOINT): latitude is NaN (null in a .plan): a number is required"


def test_too_many_items_and_unknown_commands(tmp_path, capsys):
    mission = square_mission()
    wp = mission.waypoints[0]
    many = dataclasses.replace(mission, waypoints=(wp,) * 10_000)
    write_plan(many, tmp_path / "many.plan")
    assert main(["fly", str(tmp_path / "many.plan"), "--out", str(tmp_path / "x.mcap")]) == 2
    assert capsys.readouterr().err.startswith(
        f"flighttest fly: error: {tmp_path / 'many.plan'}: 10,003 mission items: more than the autopilot can "
        "hold (PX4 on a flight controller holds 2,000")
    # ArduCopter holds fewer (718 with home as item 0)
    write_plan(dataclasses.replace(mission, waypoints=(wp,) * 800), tmp_path / "800.plan")
    assert main(["fly", str(tmp_path / "800.plan"), "--autopilot", "ardupilot", "--out", str(tmp_path / "x.mcap")]) == 2
    assert "803 mission items: more than the autopilot can hold (ArduCopter" in capsys.readouterr().err

    path = edited_plan(tmp_path, FIRST_WP, HOLD, 0.0)
    doc = json.loads(path.read_text())
    doc["mission"]["items"][FIRST_WP]["command"] = 183  # a servo: nothing a survey (or the planner) uses
    path.write_text(json.dumps(doc))
    assert main(["fly", str(path), "--out", str(tmp_path / "x.mcap")]) == 2
    assert capsys.readouterr().err.startswith(
        f"flighttest fly: error: {path}: item 4 (MAV_CMD_DO_SET_SERVO 183): command not supported: "
        "the harness flies NAV_TAKEOFF 22, DO_CHANGE_SPEED 178, NAV_WAYPOINT 16, NAV_LOITER_TIME 19, "
        "NAV_RETURN_TO_LAUNCH 20, NAV_LAND 21")
    assert not (tmp_path / "x.mcap").exists()


def test_distance_from_home_and_the_missions_own_ceiling(tmp_path, planned, capsys):
    mission = square_mission()
    far = dataclasses.replace(mission.waypoints[1], lat_deg=mission.launch_lat_deg + 0.05)  # 5.6 km north
    write_plan(dataclasses.replace(mission, waypoints=(mission.waypoints[0], far)), tmp_path / "far.plan")
    assert main(["fly", str(tmp_path / "far.plan"), "--max-distance", "5000", "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'far.plan'}: item 4 (NAV_WAYPOINT): position (" in err
    assert "is 5,560 m from home, farther than the 5,000 m limit" in err
    file = read_mission_file(tmp_path / "far.plan")
    assert check_flyable(file) is file  # within the default 10 km
    assert MAX_DISTANCE_M == 10_000
    assert main(["fly", str(tmp_path / "far.plan"), "--max-distance", "nan"]) == 2
    assert "--max-distance must be a positive number of metres" in capsys.readouterr().err

    # A planner mission records its ceiling (122 m above ground by default): 150 m is refused.
    vwsga = planned["vwsga+"]
    high = dataclasses.replace(vwsga.waypoints[0], alt_amsl_m=vwsga.launch_amsl_m + 150.0)
    with pytest.raises(MissionError, match=r"item 3 \(NAV_WAYPOINT\): altitude .* is above the ceiling of "
                                           r".* \(the mission's own ceiling, 122 m above ground\)"):
        check_flyable(mission_file_of(dataclasses.replace(vwsga, waypoints=(high,))))


def test_takeoff_and_landing_at_zero_zero_mean_here(tmp_path):
    """Mission Planner writes its takeoff (and a land-here) at 0, 0."""
    path = set_wpl_field(edited_wpl(tmp_path, TAKEOFF, LAT, "0"), TAKEOFF, 4 + LON, "0")
    file = read_mission_file(path)
    assert check_flyable(file) is file
    waypoint_at_zero = edited_wpl(tmp_path, FIRST_WP, LAT, "0", name="z.waypoints")
    assert "farther than the 10,000 m limit" in next(mission_problems(read_mission_file(waypoint_at_zero)))


def test_home_and_loiter_items_are_checked(tmp_path):
    path = tmp_path / "m.waypoints"
    write_wpl(square_mission(), path)
    set_wpl_field(path, 0, 4 + LAT, "91")
    assert next(mission_problems(read_mission_file(path))) == (
        f"{path}: home position: latitude 91.0 is outside -90..90")
    # NAV_LOITER_TIME (19), as other planners write it: a waypoint holding for its time.
    loiter = set_wpl_field(edited_wpl(tmp_path, FIRST_WP, HOLD, "12", name="l.waypoints"), FIRST_WP, 3, "19")
    set_wpl_field(loiter, FIRST_WP, 4 + 3, "0")  # its param 4 is no yaw: no NaN there
    assert list(mission_problems(read_mission_file(loiter))) == []
    assert read_wpl(loiter).waypoints[0].hold_s == 12.0
    set_wpl_field(loiter, FIRST_WP, 4 + HOLD, "-3")
    assert next(mission_problems(read_mission_file(loiter))).endswith(
        "item 3 (NAV_LOITER_TIME): loiter time -3.0 s is negative")


async def test_fly_mission_refuses_an_impossible_mission_before_connecting(tmp_path):
    """Whatever made the Mission (a scenario, a fidelity run): speed 0 is refused up front
    rather than failing after takeoff."""
    mission = dataclasses.replace(square_mission(), cruise_speed_ms=0.0)
    out = tmp_path / "never.mcap"
    with pytest.raises(MissionError, match=r"mission 'square': item 2 \(DO_CHANGE_SPEED\): speed 0.0 m/s"):
        await fly_mission(mission, url="udpin://127.0.0.1:9", out=out)
    assert not out.exists()
    assert FlightLimits(autopilot="ardupilot").capacity[0] == 717


@pytest.mark.slow
def test_a_waypoints_file_flies_through_fly(tmp_path, capsys):
    path = tmp_path / "square.waypoints"
    write_wpl(square_mission(), path)
    out = tmp_path / "wpl.mcap"
    assert main(["fly", str(path), "--speedup", "30", "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "completed" in summary and "4 of 4" in summary
    recording = read_recording(out)
    assert recording.metadata["outcome"] == {"status": "completed", "reason": ""}
    assert [e["event"] for e in recording.topic("/flight/event")][-3:] == ["mission_finished", "landed", "disarmed"]


def test_a_plan_over_its_terrain_is_judged_by_that_terrain():
    """A planner .plan over a terrain grid records its ground's range: a waypoint down in a
    valley 120 m below the launch point passes (the floor is the terrain's lowest ground,
    not home - 100 m) and so do those over a plateau 120 m above it; below the
    valley floor or above the highest ground's ceiling is refused, naming which limit."""
    from planner.geometry.proxy import GeoOrigin, ProxyMap
    from planner.geometry.terrain import Terrain

    gx = -10.0 + 2.0 * np.arange(71)
    heights = np.where(gx < 60, 400.0 - 150.0 * np.clip(1 - np.abs(gx - 30.0) / 25.0, 0, None), 520.0)
    terrain = Terrain(-10.0, -10.0, 2.0, np.tile(heights, (21, 1)))
    proxy = ProxyMap(np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 20.0], [0.0, 20.0]]), (),
                     GeoOrigin(46.0, 7.0, 400.0), terrain=terrain)
    mission = plan_mission(proxy, Constraints(alpha_deg=85, z_min=30, z_max=40), "lawn30", launch_xy=(-2.0, -2.0),
                           transect_angle_deg=90, end="land").mission
    amsl = [w.alt_amsl_m for w in mission.waypoints]
    assert min(amsl) < mission.launch_amsl_m - 100 and max(amsl) > 400.0 + 122.0   # the old limits refused both
    file = mission_file_of(mission)
    assert check_flyable(file) is file
    first = mission.waypoints[0]
    for alt, fragment in ((240.0, r"below the floor of 250\.0 m AMSL \(the lowest ground of the mission's terrain\)"),
                          (650.0, r"above the ceiling of 642\.0 m AMSL \(the mission's own ceiling, 122 m above "
                                  r"the highest ground of its terrain\)")):
        bad = dataclasses.replace(mission, waypoints=(dataclasses.replace(first, alt_amsl_m=alt),))
        with pytest.raises(MissionError, match=fragment):
            check_flyable(mission_file_of(bad))
