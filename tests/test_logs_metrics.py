"""Flight metrics against synthetic flights with closed-form answers, written as real
MCAP files (and through flighttest's own Recorder), plus damaged and partial input."""
import dataclasses
import json

import numpy as np
import pytest

from flight_fixtures import (G, MASS_KG, climb_flight, hover_flight, leg_flight, path_flight,
                             record_flight, write_flight)
from logs.errors import LogError
from logs.flightlog import read_flight
from logs.metrics import flight_metrics, mmss

GROUND = 126.9  # fixtures' ground altitude AMSL


def _metrics(tmp_path, flight, name="f.mcap", **kw):
    path = write_flight(tmp_path / name, flight, battery_hz=kw.pop("battery_hz", 10.0), **kw)
    return flight_metrics(read_flight(path), ceiling_amsl_m=kw.pop("ceiling", None))


def test_straight_leg_known_answers(tmp_path):
    m = _metrics(tmp_path, leg_flight())  # 20 m up, 100 m east at 5 m/s, 20 m down
    assert m.takeoff_s == pytest.approx(5.0) and m.landing_s == pytest.approx(45.0)
    assert m.mission_time_s == pytest.approx(40.0)
    assert m.mission_time_mmss == "0:40"
    assert m.distance_m == pytest.approx(140.0, abs=0.05)
    assert m.avg_speed_ms == pytest.approx(3.5, abs=0.01)
    # 135 W for 40 s from a 59 Wh pack
    assert m.battery_used_wh == pytest.approx(135 * 40 / 3600, rel=1e-3)
    assert m.battery_used_pct == pytest.approx(100 * 135 * 40 / 3600 / 59, rel=1e-3)
    assert m.energy_source == "sim truth power"
    assert m.energy_kj == pytest.approx(5.4, rel=0.01)
    assert m.thrust_kns == pytest.approx(MASS_KG * G * 40 / 1000, rel=0.01)
    assert m.max_alt_agl_m == pytest.approx(20.0, abs=0.01)
    assert m.min_alt_agl_m == pytest.approx(0.0, abs=0.01)
    assert m.max_alt_amsl_m == pytest.approx(GROUND + 20, abs=0.01)
    assert m.warnings == ()


def test_climb_and_share_above_ceiling(tmp_path):
    # 0 -> 60 m at 3 m/s and back: above 30 m from 10 s to 30 s of a 40 s flight.
    path = write_flight(tmp_path / "c.mcap", climb_flight())
    m = flight_metrics(read_flight(path), ceiling_amsl_m=GROUND + 30)
    assert m.distance_m == pytest.approx(120.0, abs=0.05)
    assert m.max_alt_agl_m == pytest.approx(60.0, abs=0.01)
    assert m.time_above_ceiling_pct == pytest.approx(50.0, abs=0.5)
    assert m.as_dict()["ceiling_amsl_m"] == GROUND + 30


def test_hover_distance_is_only_the_climb(tmp_path):
    m = _metrics(tmp_path, hover_flight(hover_s=60))
    assert m.mission_time_s == pytest.approx(70.0)
    assert m.distance_m == pytest.approx(20.0, abs=0.05)
    assert m.avg_speed_ms == pytest.approx(20 / 70, abs=1e-3)
    assert m.battery_used_pct == pytest.approx(100 * 135 * 70 / 3600 / 59, rel=1e-3)


def test_energy_from_voltage_and_current_without_sim_truth(tmp_path):
    m = _metrics(tmp_path, leg_flight(), truth=False)
    assert m.energy_source == "battery voltage x current"
    assert m.energy_kj == pytest.approx(5.4, rel=0.01)
    assert m.thrust_kns is None


def test_window_falls_back_to_events_then_height(tmp_path):
    by_events = _metrics(tmp_path, leg_flight(), name="e.mcap", drop=("/vehicle/state",))
    assert by_events.window_source == "flight events"
    assert by_events.mission_time_s == pytest.approx(40.0)
    by_height = _metrics(tmp_path, leg_flight(), name="h.mcap",
                         drop=("/vehicle/state", "/flight/event"))
    assert by_height.window_source.startswith("height above home")
    assert by_height.distance_m == pytest.approx(140.0, abs=2.5)  # window starts at 1 m


def test_no_takeoff_gives_a_message_not_an_exception(tmp_path):
    ground = path_flight([(0, 0, 0), (0, 0, 0)], [1.0], holds={0: 5.0})
    ground = dataclasses.replace(ground, in_air=np.zeros(len(ground.t), dtype=bool))
    path = write_flight(tmp_path / "g.mcap", ground, drop=("/flight/event",))
    m = flight_metrics(read_flight(path))
    assert m.distance_m is None and m.mission_time_s is None
    assert any("no takeoff" in w for w in m.warnings)


def test_missing_battery_channel(tmp_path):
    path = write_flight(tmp_path / "b.mcap", leg_flight(), truth=False, drop=("/vehicle/battery",))
    log = read_flight(path)
    assert any("/vehicle/battery" in w for w in log.warnings)
    m = flight_metrics(log)
    assert m.battery_used_pct is None and m.energy_kj is None
    assert m.distance_m == pytest.approx(140.0, abs=0.05)  # the rest still computes


def test_truncated_recording_gives_partial_metrics_and_a_warning(tmp_path):
    full = write_flight(tmp_path / "full.mcap", leg_flight(), chunk_size=4096)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    log = read_flight(cut)
    assert not log.complete
    assert any("truncated" in w for w in log.warnings)
    gp = log.channel("/vehicle/global_position")
    assert 0 < len(gp) < len(read_flight(full).channel("/vehicle/global_position"))
    m = flight_metrics(log)
    assert m.takeoff_s == pytest.approx(5.0)
    assert 0 < m.distance_m < 140.0
    assert any("no landing" in w for w in m.warnings)


def test_killed_writer_without_summary_reads_completely(tmp_path):
    path = write_flight(tmp_path / "k.mcap", leg_flight(), finish=False)
    log = read_flight(path)
    assert not log.complete
    assert flight_metrics(log).distance_m == pytest.approx(140.0, abs=0.05)


def write_json_mcap(path, messages) -> None:
    """An MCAP of JSON messages [(topic, payload), ...], one per 1 ns, any schema."""
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        channels = {}
        for k, (topic, payload) in enumerate(messages):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", sid)
            w.add_message(channels[topic], log_time=k, publish_time=k, data=json.dumps(payload).encode())
        w.finish()


def test_foreign_and_non_mcap_files(tmp_path):
    foreign = tmp_path / "foreign.mcap"
    write_json_mcap(foreign, [("/camera/image", {"x": 1})])
    with pytest.raises(LogError, match=r"not a flighttest recording: .*'/camera/image'"):
        read_flight(foreign)
    header_only = tmp_path / "header.mcap"
    header_only.write_bytes(foreign.read_bytes()[:40])  # magic + the header record
    with pytest.raises(LogError, match="not a flighttest recording: .*no channels"):
        read_flight(header_only)
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_flight(text)
    with pytest.raises(LogError, match="cannot open"):
        read_flight(tmp_path / "missing.mcap")


def test_our_topic_names_with_other_fields_are_skipped_with_a_warning(tmp_path):
    odd = tmp_path / "odd.mcap"
    foreign_positions = [("/vehicle/global_position", {"t": k, "lat": 1}) for k in range(5)]
    write_json_mcap(odd, foreign_positions)
    with pytest.raises(LogError, match="not a flighttest recording"):
        read_flight(odd)  # nothing of ours is left once the foreign messages go
    write_json_mcap(odd, [*foreign_positions, ("/flight/event", {"t": 9, "event": "connected", "detail": ""})])
    log = read_flight(odd)
    assert log.channel("/vehicle/global_position") is None
    assert any("5 message(s) lack this topic's fields" in w for w in log.warnings)
    assert any("no takeoff" in w or "position" in w for w in flight_metrics(log).warnings)


def test_reads_what_flighttest_recorder_writes(tmp_path):
    camera = {"name": "thermal", "fov_deg": 46.0, "width_px": 640, "height_px": 512}
    path = record_flight(tmp_path / "rec.mcap", leg_flight(), camera=camera)
    log = read_flight(path)
    assert log.complete and log.camera.width_px == 640 and log.outcome["status"] == "completed"
    m = flight_metrics(log)
    assert m.distance_m == pytest.approx(140.0, abs=0.05)
    assert m.mission_time_s == pytest.approx(40.0)


def test_mmss():
    assert mmss(17 * 60 + 20) == "17:20" and mmss(59.6) == "1:00"


def test_fixes_before_gps_lock_are_ignored(tmp_path):
    from flight_fixtures import flight_messages
    from flighttest.recorder import Recorder
    from logs.track import home_origin

    path = tmp_path / "nolock.mcap"
    with Recorder(path) as rec:
        rec.write("/vehicle/global_position", 0.0, {"lat_deg": None, "lon_deg": None,
                                                    "alt_amsl_m": None, "alt_rel_m": None})
        for topic, t, payload in flight_messages(leg_flight()):
            rec.write(topic, t + 1.0, payload)
    log = read_flight(path)
    assert home_origin(log).ground_amsl_m == pytest.approx(GROUND, abs=0.01)
    assert flight_metrics(log).max_alt_agl_m == pytest.approx(20.0, abs=0.01)
