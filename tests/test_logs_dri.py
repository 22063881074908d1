"""DRI pixels-on-target against hand-computed geometry (Sec. 5.1, Table 5.2)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flight_fixtures import MEADOWBROOK, path_flight, write_flight
from logs.dri import body_axes_enu, dri_table, mesnik_thresholds, project
from logs.errors import LogError
from logs.flightlog import read_flight
from logs.targets import Target
from planner.geometry.proxy import Polyhedron, ProxyMap
from planner.vehicle.camera import THERMAL_46, VISUAL_85

EDGE_40 = 40 * math.tan(math.radians(23))  # half footprint width at 40 m, thermal camera
PX_1M_40 = 640 / (2 * 40 * math.tan(math.radians(23)))  # 18.85 px


def square(cx, cy, half, z):
    return np.array([[cx - half, cy - half, z], [cx + half, cy - half, z],
                     [cx + half, cy + half, z], [cx - half, cy + half, z]], dtype=float)


def proxy(*polyhedra):
    boundary = np.array([[-80, -80], [80, -80], [80, 80], [-80, 80]], dtype=float)
    return ProxyMap(boundary, tuple(polyhedra), MEADOWBROOK)


@pytest.fixture(scope="module")
def hover_log(tmp_path_factory):
    """Launch 60 m west, climb to 40 m, fly to (0, 0, 40), hover 10 s, fly back."""
    pts = [(-60, 0, 0), (-60, 0, 40), (0, 0, 40), (-60, 0, 40), (-60, 0, 0)]
    flight = path_flight(pts, [4, 5, 5, 4], holds={2: 10.0})
    return read_flight(write_flight(tmp_path_factory.mktemp("dri") / "hover.mcap", flight))


def test_mesnik_thresholds_are_computed_as_6_24_50():
    th = mesnik_thresholds()
    assert (th.detect, th.recognize, th.identify) == (6, 24, 50)
    ideal = mesnik_thresholds(lens=1.0, atmospheric=1.0, low_light_noise=1.0, kell=1.0)
    assert (ideal.detect, ideal.recognize, ideal.identify) == (3, 12, 26)  # 2 px per cycle
    hazy = mesnik_thresholds(atmospheric=0.5)
    assert hazy.identify > th.identify
    assert [th.classify(p) for p in (5.9, 6, 23.9, 24, 49.9, 50)] == [
        "undetectable", "detectable", "detectable", "recognizable", "recognizable", "identifiable"]
    with pytest.raises(LogError, match="kell"):
        mesnik_thresholds(kell=0)


def test_one_metre_target_at_40_m_thermal_and_visual(hover_log):
    target = Target("A", 0.0, 0.0, 1.0, 1.0, kind="person")
    (r,) = dri_table(hover_log, [target], THERMAL_46, proxy())
    assert r.pixels == pytest.approx(PX_1M_40, abs=0.01)
    assert r.box_px == pytest.approx((PX_1M_40, PX_1M_40), abs=0.01)
    assert r.dri_class == "detectable"
    assert r.best_range_m == pytest.approx(40.0, abs=0.01)
    assert r.visible_fraction == 1.0
    assert 5 + 10 + 12 <= r.best_t_s <= 5 + 10 + 12 + 10  # during the hover
    assert r.best_position[:2] == pytest.approx((0.0, 0.0), abs=1e-3)
    (v,) = dri_table(hover_log, [target], VISUAL_85, proxy())
    assert v.pixels == pytest.approx(8000 / (2 * 40 * math.tan(math.radians(42.5))), abs=0.05)
    assert v.dri_class == "identifiable"


def test_target_hidden_under_a_polyhedron_is_undetectable(hover_log):
    tree = Polyhedron(square(0, 0, 3, 0), square(0, 0, 1, 15), "tree")
    (r,) = dri_table(hover_log, [Target("G", 0.0, 0.0, 1.0, 1.0)], THERMAL_46, proxy(tree))
    assert r.in_frame_s > 10  # the camera looked straight at it...
    assert r.seen_s == 0 and r.pixels == 0 and r.dri_class == "undetectable"  # ...through the tree
    assert r.best_t_s is None


def test_tree_beside_the_target_does_not_hide_it(hover_log):
    tree = Polyhedron(square(30, 30, 3, 0), square(30, 30, 1, 15), "far tree")
    (r,) = dri_table(hover_log, [Target("A", 0.0, 0.0, 1.0, 1.0)], THERMAL_46, proxy(tree))
    assert r.pixels == pytest.approx(PX_1M_40, abs=0.01)


def test_target_at_the_frame_edge(hover_log):
    # Centred 0.1 m beyond the edge: 2 of its 5 grid columns are in frame at the hover.
    edge = Target("E", EDGE_40 + 0.1, 0.0, 1.0, 1.0)
    outside = Target("O", EDGE_40 + 0.6, 0.0, 1.0, 1.0)
    r_edge, r_out = dri_table(hover_log, [edge, outside], THERMAL_46, proxy())
    assert r_edge.visible_fraction == pytest.approx(0.4)
    assert r_edge.box_px[0] == pytest.approx(PX_1M_40 / 4, abs=0.05)  # 0.25 m of it in frame
    # The visible part is 0.25 m wide but the full 1 m long: that larger side counts.
    assert r_edge.pixels == pytest.approx(PX_1M_40 * 40 / r_edge.best_position[2], abs=0.05)
    assert r_edge.best_position[:2] == pytest.approx((0.0, 0.0), abs=1e-3)
    assert r_out.pixels == 0 and r_out.in_frame_s == 0 and r_out.dri_class == "undetectable"


def test_roll_tilts_the_boresight():
    # Right wing down points the belly (and camera) west: a point 40 m below and
    # 40·tan(10°) m west is on the image centre.
    rpy = np.radians([[10.0, 0.0, 0.0]])
    pos = np.array([[0.0, 0.0, 40.0]])
    u, v, inside = project(THERMAL_46, pos, body_axes_enu(rpy),
                           np.array([[-40 * math.tan(math.radians(10)), 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert u[0, 0] == pytest.approx(0.0, abs=1e-9) and v[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert u[0, 1] > 100 and inside.all()
    # Yaw 90° (east) turns the image: east is now "forward", along the height axis.
    u, v, _ = project(THERMAL_46, pos, body_axes_enu(np.radians([[0.0, 0.0, 90.0]])),
                      np.array([[5.0, 0.0, 0.0]]))
    assert u[0, 0] == pytest.approx(0.0, abs=1e-9) and v[0, 0] > 0


def test_targets_without_a_map_are_placed_by_lat_lon(hover_log):
    from planner.geometry.geodesy import enu_to_geodetic
    from logs.track import home_origin

    lat, lon, _ = enu_to_geodetic(MEADOWBROOK, np.array([[0.0, 0.0, 0.0]]))[0]
    target = Target("A", 999.0, 999.0, 1.0, 1.0, lat_deg=lat, lon_deg=lon)
    (r,) = dri_table(hover_log, [target], THERMAL_46, None)
    assert r.pixels == pytest.approx(PX_1M_40, abs=0.05)
    assert home_origin(hover_log).lat_deg != lat  # really relative to the launch point


def _pose_log(lat, lon, amsl, rpy_deg):
    """A one-sample FlightLog built in memory (no MCAP needed for pure geometry)."""
    from pathlib import Path

    from logs.flightlog import Channel, FlightLog

    one = lambda v: np.array([float(v)])  # noqa: E731
    gp = Channel("/vehicle/global_position", "", one(0), {
        "lat_deg": one(lat), "lon_deg": one(lon), "alt_amsl_m": one(amsl), "alt_rel_m": one(0)})
    att = Channel("/vehicle/attitude", "", one(0), {
        "roll_deg": one(rpy_deg[0]), "pitch_deg": one(rpy_deg[1]), "yaw_deg": one(rpy_deg[2])})
    return FlightLog(Path("mem.mcap"), {gp.topic: gp, att.topic: att}, {}, {})


@settings(max_examples=40, deadline=None)
@given(h=st.floats(10, 120), side=st.floats(0.3, 3.0), yaw=st.floats(-180, 180),
       x=st.floats(-50, 50), y=st.floats(-50, 50))
def test_square_below_a_level_camera_spans_its_rotated_box(h, side, yaw, x, y):
    from planner.geometry.geodesy import enu_to_geodetic

    lat, lon, amsl = enu_to_geodetic(MEADOWBROOK, np.array([[x, y, h]]))[0]
    log = _pose_log(lat, lon, amsl, (0.0, 0.0, yaw))
    (r,) = dri_table(log, [Target("S", x, y, side, side)], THERMAL_46, proxy())
    psi = math.radians(yaw)
    expected = THERMAL_46.focal_px * side * (abs(math.cos(psi)) + abs(math.sin(psi))) / h
    assert r.pixels == pytest.approx(expected, rel=1e-4)
    assert r.visible_fraction == 1.0
