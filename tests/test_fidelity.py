"""`flighttest fidelity` and logs.fidelity on real flights: one mission flown through
MAVSDK on the embedded SITL with two vehicle profiles (the plan form of the command),
then the recording form flying a recording's mission again."""
import json
import math

import numpy as np
import pytest
from mcap.writer import Writer

from flight_fixtures import leg_flight, write_flight
from flighttest.cli import main
from logs.fidelity import compare, fit_legs, home_item_offset, progress_passed, segment_distance
from logs.flightlog import read_flight
from logs.metrics import flight_metrics
from logs.planned import planned_items
from logs.track import home_origin
from planner.mission.missionfile import write_plan
from test_flight import square_mission

SPEEDUP = "30"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The square mission on mavic2-ea (reference) and generic-quad (candidate)."""
    d = tmp_path_factory.mktemp("fidelity")
    write_plan(square_mission(), d / "square.plan")
    code = main(["fidelity", str(d / "square.plan"), "--against", "embedded:mavic2-ea",
                 "--embedded", "generic-quad", "--speedup", SPEEDUP, "--out", str(d / "run"), "--check"])
    return d, code


@pytest.fixture(scope="module")
def pair(flown):
    d, _ = flown
    return read_flight(d / "run" / "reference.mcap"), read_flight(d / "run" / "candidate.mcap")


# ----------------------------------------------------------------------------- pure parts

def test_leg_fit_recovers_overhead_and_speed():
    lengths = [10.0, 25.0, 40.0, 70.0]
    fit = fit_legs(lengths, [3.0 + length / 5.0 for length in lengths])
    assert fit.overhead_s == pytest.approx(3.0) and fit.speed_ms == pytest.approx(5.0)
    assert fit.rms_s == pytest.approx(0.0, abs=1e-9) and fit.legs == 4
    assert fit_legs([30.0, 30.2, 30.4], [7.0, 7.1, 7.0]) is None  # lengths too alike to fit
    assert fit_legs([30.0], [7.0]) is None


def test_segment_distance():
    points = np.array([[5.0, 3.0, 0.0], [-4.0, 0.0, 3.0], [12.0, 0.0, 0.0]])
    assert segment_distance(points, (0, 0, 0), (10, 0, 0)) == pytest.approx([3.0, 5.0, 2.0])


# ----------------------------------------------------------------------------- compare()

@pytest.mark.slow
def test_phases_tile_the_mission_time_of_each_recording(pair):
    for log in pair:
        flight = compare(log, log).reference
        names = [p.name for p in flight.phases]
        assert names == ["takeoff", "leg 1", "leg 2", "leg 3", "leg 4", "waypoint legs", "rtl", "rtl climb",
                         "rtl return", "landing", "rtl descent", "touchdown", "waypoint acceptance",
                         "whole mission"]
        whole = flight.phase("whole mission")
        m = flight_metrics(log)
        assert (whole.start_s, whole.end_s) == (m.takeoff_s, m.landing_s)
        assert whole.duration_s == pytest.approx(m.mission_time_s)
        # RTL's and the landing's parts tile them; the time near the waypoints lies within the legs.
        for whole_part, (a, b) in (("rtl", ("rtl climb", "rtl return")), ("landing", ("rtl descent", "touchdown"))):
            assert flight.phase(a).start_s == flight.phase(whole_part).start_s
            assert flight.phase(a).end_s == flight.phase(b).start_s
            assert flight.phase(b).end_s == flight.phase(whole_part).end_s
        assert 0 < flight.phase("waypoint acceptance").duration_s < flight.phase("waypoint legs").duration_s
        parts = [p for p in flight.phases[:-1] if p.name in ("takeoff", "rtl", "landing") or p.name.startswith("leg ")]
        legs = flight.phase("waypoint legs")
        assert legs.duration_s == pytest.approx(sum(p.duration_s for p in parts if p.name.startswith("leg ")))
        assert sum(p.duration_s for p in parts) == pytest.approx(whole.duration_s)
        assert all(p.duration_s > 0 for p in parts)
        assert all(a.end_s == b.start_s for a, b in zip(parts, parts[1:]))


@pytest.mark.slow
def test_legs_end_where_the_waypoint_was_reached(pair):
    for log in pair:
        flight = compare(log, log).reference
        items = planned_items(log, home_origin(log))
        offset = home_item_offset(log, len(items))
        waypoints = [i for i in items if i.command == 16]
        for k, wp in enumerate(waypoints):
            leg = flight.phase(f"leg {k + 1}")
            # Pinned on the track, never after the autopilot's own progress step.
            assert leg.source.startswith("within")
            assert leg.end_s <= progress_passed(log, wp.index + offset)
            assert flight.closest_approach_m[k] <= wp.acceptance_m
        assert flight.leg_lengths_m == pytest.approx([30.4, 40.3, 51.0, 30.4], abs=0.1)
        fit = flight.leg_fit
        assert fit.legs == 4 and fit.overhead_s > 0 and 0 < fit.speed_ms < 12.0
        # PX4 flies a climbing leg horizontal part first: metres off the straight line.
        assert 0 < flight.cross_track_rms_m <= flight.cross_track_max_m < 10.0
        assert 0 < flight.mean_ground_speed_ms < flight.peak_ground_speed_ms < 12.0


@pytest.mark.slow
def test_ratios_are_those_of_the_recorded_durations(pair):
    reference, candidate = pair
    report = compare(reference, candidate)
    assert "mavic2-ea" in report.reference.label and "generic-quad" in report.candidate.label
    for row in report.phases:
        r, c = report.reference.phase(row.name), report.candidate.phase(row.name)
        if r.duration_s > 0:
            assert row.ratio == pytest.approx(c.duration_s / r.duration_s)
    whole = next(row for row in report.phases if row.name == "whole mission")
    assert whole.ratio == pytest.approx(flight_metrics(candidate).mission_time_s
                                        / flight_metrics(reference).mission_time_s)
    distance = next(row for row in report.measures if row.name == "distance")
    assert distance.ratio == pytest.approx(flight_metrics(candidate).distance_m
                                           / flight_metrics(reference).distance_m)
    assert report.within(whole_time_tol=10, distance_tol=10, phase_tol=10, battery_points=100) == []
    off = report.within(whole_time_tol=0, distance_tol=0, phase_tol=0)
    assert any(line.startswith("whole mission:") for line in off)
    assert any(line.startswith("distance:") for line in off)


@pytest.mark.slow
def test_a_recording_compared_with_itself(pair):
    report = compare(pair[0], pair[0])
    assert report.within() == []
    for row in (*report.phases, *report.measures):
        assert row.ratio == pytest.approx(1.0) or (row.ratio is None and row.reference == 0), row.name
    d = report.as_dict()
    json.dumps(d, allow_nan=False)  # plain JSON: no NaN anywhere
    assert d["failures"] == [] and len(d["phases"]) == 14
    # Each phase names what it depends on, with the flight's values where recorded.
    by_phase = dict(report.phase_parameters())
    assert [n for n, _, _ in by_phase["waypoint acceptance"]] == ["NAV_ACC_RAD", "NAV_MC_ALT_RAD", "MIS_YAW_ERR"]
    assert dict((n, v) for n, v, _ in by_phase["rtl climb"])["RTL_RETURN_ALT"] == pair[0].parameters["RTL_RETURN_ALT"]


def test_a_46_parameter_set_is_named_as_that_firmware_names_it():
    """ArduCopter 4.6 has RTL_ALT (cm) where the model's phase list says 4.7's RTL_ALT_M:
    the report shows the name and value the firmware has, not a "?"."""
    from logs.fidelity import FidelityReport

    both = FidelityReport(None, None, autopilot="ardupilot", reference_params={"RTL_ALT": 1500.0},
                          candidate_params={"RTL_ALT": 1500.0, "RTL_ALT_M": 15.0})
    assert both._parameter("RTL_ALT_M") == ("RTL_ALT_M", None, 15.0)   # the candidate has the 4.7 name
    old = FidelityReport(None, None, autopilot="ardupilot", reference_params={"RTL_ALT": 1500.0},
                         candidate_params={"RTL_ALT": 1500.0})
    assert old._parameter("RTL_ALT_M") == ("RTL_ALT", 1500.0, 1500.0)
    assert old._parameter("RTL_CLIMB_MIN_M") == ("RTL_CLIMB_MIN_M", None, None)
    px4 = FidelityReport(None, None, reference_params={"RTL_ALT": 1500.0})
    assert px4._parameter("RTL_ALT_M") == ("RTL_ALT_M", None, None)


# ----------------------------------------------------------------------------- the command

@pytest.mark.slow
def test_plan_form_flies_both_and_writes_everything(flown, pair):
    d, code = flown
    run = d / "run"
    report = compare(*pair)
    assert code == (1 if report.within() else 0)  # --check judges on the default tolerances
    assert json.loads((run / "fidelity.json").read_text()) == json.loads(json.dumps(report.as_dict()))
    assert (run / "fidelity.txt").read_text().strip() == report.table()
    assert (run / "fidelity_overlay.png").read_bytes()[:8] == PNG_MAGIC
    for log, profile in zip(pair, ("mavic2-ea", "generic-quad")):
        assert log.outcome["status"] == "completed"
        assert log.flight["vehicle_profile"] == profile
        home = home_origin(log)  # the plan's home
        assert math.dist((home.lat_deg, home.lon_deg), (47.397742, 8.545594)) < 1e-5


@pytest.mark.slow
def test_recording_form_flies_its_mission_again(flown, tmp_path, capsys):
    d, _ = flown
    reference = d / "run" / "candidate.mcap"  # flown on generic-quad
    out = tmp_path / "again"
    assert main(["fidelity", str(reference), "--embedded", "generic-quad", "--speedup", SPEEDUP,
                 "--out", str(out), "--check"]) == 0  # the same profile repeats the flight
    printed = capsys.readouterr()
    assert "flying the candidate: embedded simulator, profile generic-quad" in printed.err
    table = printed.out
    assert "phase" in table and "reference s" in table and "candidate s" in table and "ratio" in table
    assert "whole mission" in table and "within default tolerances" in table
    for name in ("candidate.mcap", "mission.plan", "fidelity.json", "fidelity.txt", "fidelity_overlay.png"):
        assert str(out / name) in table
    result = json.loads((out / "fidelity.json").read_text())
    assert result["reference"]["path"] == str(reference) and result["failures"] == []
    again = read_flight(out / "candidate.mcap")
    assert again.attachments["mission.plan"] == read_flight(reference).attachments["mission.plan"]
    flown_home, recorded_home = home_origin(again), home_origin(read_flight(reference))
    assert flown_home.lat_deg == pytest.approx(recorded_home.lat_deg, abs=1e-6)
    assert flown_home.lon_deg == pytest.approx(recorded_home.lon_deg, abs=1e-6)
    assert flown_home.ground_amsl_m == pytest.approx(recorded_home.ground_amsl_m, abs=0.5)


# ----------------------------------------------------------------------------- bad input

def _fails(capsys, *argv) -> str:
    assert main(["fidelity", *map(str, argv)]) == 2
    return capsys.readouterr().err


def test_not_a_recording(tmp_path, capsys):
    (tmp_path / "junk.mcap").write_text("not mcap")
    assert "not a flight recording" in _fails(capsys, tmp_path / "junk.mcap")
    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("/camera/image", "json", w.register_schema("x", "jsonschema", b"{}"))
        w.add_message(channel, log_time=1, publish_time=1, data=b"{}")
        w.finish()
    assert "not a flighttest recording" in _fails(capsys, path)


def test_recording_without_mission(tmp_path, capsys):
    path = write_flight(tmp_path / "no-mission.mcap", leg_flight())
    assert "no mission attachment (mission.plan)" in _fails(capsys, path)


def test_unknown_profile(tmp_path, capsys):
    path = write_flight(tmp_path / "f.mcap", leg_flight())
    err = _fails(capsys, path, "--embedded", "no-such-quad")
    assert "--embedded: vehicle profile 'no-such-quad' is unknown" in err and "generic-quad" in err
    write_plan(square_mission(), tmp_path / "m.plan")
    assert "--against: vehicle profile 'nope' is unknown" in _fails(
        capsys, tmp_path / "m.plan", "--against", "embedded:nope")


def test_options_that_do_not_fit(tmp_path, capsys):
    write_plan(square_mission(), tmp_path / "m.plan")
    assert "needs a reference" in _fails(capsys, tmp_path / "m.plan")
    assert "is not one of udpin://" in _fails(capsys, tmp_path / "m.plan", "--against", "http://x")
    assert "--speedup must be > 0" in _fails(capsys, tmp_path / "m.plan", "--against", "embedded:generic-quad",
                                             "--speedup", "0")
    path = write_flight(tmp_path / "f.mcap", leg_flight())
    assert "a recording is already the reference" in _fails(capsys, path, "--against", "embedded:generic-quad")


def test_a_reference_autopilot_that_does_not_answer_is_named_as_the_cause(tmp_path, capsys):
    """Issue 23.7: nothing at the --against URL is the flight's failure (exit 1, as `fly`),
    said as such, not a complaint about the empty reference.mcap it left."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]   # closed again: nobody listens there
    write_plan(square_mission(), tmp_path / "m.plan")
    code = main(["fidelity", str(tmp_path / "m.plan"), "--against", f"tcpout://127.0.0.1:{port}",
                 "--out", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert code == 1
    assert f"the reference autopilot (tcpout://127.0.0.1:{port}" in err and "did not fly the mission: connect:" in err
    assert "not a flighttest recording" not in err and not (tmp_path / "f" / "candidate.mcap").exists()
