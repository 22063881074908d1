"""logs against a real recording: a lawnmower planned by `flighttest plan`, flown through
MAVSDK on the embedded SITL by `flighttest fly`, recorded by flighttest's recorder."""
import json
import math

import numpy as np
import pytest

from flighttest.cli import main
from logs.flightlog import read_flight
from logs.metrics import flight_metrics
from logs.report import summarize
from logs.review import write_rerun
from logs.targets import Target
from logs.track import flight_window
from planner.geometry.geodesy import geodetic_to_enu
from planner.vehicle.camera import THERMAL_46

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    assert main(["plan", "--generate", "montecarlo:3", "--save-map", str(d / "map.json"),
                 "--algorithm", "lawn70", "--alpha", "46", "--z-min", "30", "--z-max", "40",
                 "--out", str(d / "m.plan")]) == 0
    assert main(["fly", str(d / "m.plan"), "--map", str(d / "map.json"), "--out", str(d / "f.mcap"),
                 "--speedup", "20"]) == 0
    return d


def test_metrics_of_a_real_flight(flown):
    log = read_flight(flown / "f.mcap")
    assert log.complete and log.proxy is not None and log.outcome["status"] == "completed"
    w = flight_window(log)
    assert w.source == "vehicle state in_air" and w.landed
    # flighttest's `takeoff` event marks the end of the takeoff climb.
    assert log.events("armed")[0] <= w.takeoff_s <= log.events("takeoff")[0]
    assert w.landing_s == pytest.approx(log.events("landed")[0], abs=0.5)
    m = flight_metrics(log, ceiling_amsl_m=log.proxy.origin.ground_amsl_m + 45)
    plan = json.loads(log.attachments["mission.plan"])
    wps = [i["params"][4:7] for i in plan["mission"]["items"] if i["command"] == 16]
    route = geodetic_to_enu(log.proxy.origin, np.array(wps))
    assert m.distance_m > np.linalg.norm(np.diff(route, axis=0), axis=1).sum()
    assert m.min_alt_agl_m < 1.0 and m.max_alt_agl_m >= 29.0
    assert 0 < m.battery_used_pct < 50 and m.energy_kj > 0 and m.energy_source == "sim truth power"
    assert 0 <= m.time_above_ceiling_pct < 100  # only the RTL climb goes above 45 m
    assert m.avg_speed_ms == pytest.approx(m.distance_m / m.mission_time_s)


def test_dri_of_a_target_under_the_farthest_waypoint(flown, tmp_path):
    log = read_flight(flown / "f.mcap")
    plan = json.loads(log.attachments["mission.plan"])
    wps = [i["params"][4:7] for i in plan["mission"]["items"] if i["command"] == 16]
    enu = geodetic_to_enu(log.proxy.origin, np.array(wps))
    x, y, z = enu[np.argmax(np.hypot(enu[:, 0] - enu[0, 0], enu[:, 1] - enu[0, 1]))]
    target = Target("P", float(x), float(y), 1.0, 1.0, kind="person")
    s = summarize(flown / "f.mcap", targets=[target], camera=THERMAL_46)
    (r,) = s.dri
    # Passed straight over at about z metres: the nadir value, up to √2 for a square seen
    # diagonally in the image (yaw) and 1/cos² of the body tilt (roll/pitch, < 25°).
    nadir = 640 / (2 * z * math.tan(math.radians(23)))
    assert nadir * 0.95 <= r.pixels <= nadir * math.sqrt(2) / math.cos(math.radians(25)) ** 2
    assert math.dist(r.best_position[:2], (x, y)) < 10 and abs(r.best_position[2] - z) < 3
    # The lawnmower triggers its camera by distance: DRI comes from its stills.
    assert s.dri_source.endswith("stills (CAMERA_IMAGE_CAPTURED)")
    assert r.visible_fraction == 1.0 and r.seen_stills > 0 and r.best_t_s in set(log.channel("/camera/capture").t)
    assert r.dri_class == ("recognizable" if r.pixels >= 24 else "detectable")
    saved = write_rerun([flown / "f.mcap"], save=tmp_path / "r.rrd", summaries=[s])
    assert saved.stat().st_size > 10_000


def test_real_recording_cut_in_half(flown, tmp_path):
    data = (flown / "f.mcap").read_bytes()
    half = tmp_path / "half.mcap"
    half.write_bytes(data[: len(data) // 2])
    log = read_flight(half)
    assert not log.complete and any("truncated" in w for w in log.warnings)
    m = flight_metrics(log)
    full = flight_metrics(read_flight(flown / "f.mcap"))
    assert m.takeoff_s == pytest.approx(full.takeoff_s)
    assert 0 < m.distance_m < full.distance_m
