"""Mission export: .plan and WPL round trips, QGC structure, ceiling and geofence refusals."""
import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from planner.constraints import Constraints
from planner.mission.missionbuild import build_mission
from planner.mission.missionfile import (DO_CHANGE_SPEED, NAV_LAND, NAV_RTL, NAV_TAKEOFF, NAV_WAYPOINT, MissionError,
                                         check_mission, read_plan, read_wpl, write_plan, write_wpl)
from planner.geometry.proxy import GeoOrigin, ProxyMap
from planner.plan import ViewpointPlan

ORIGIN = GeoOrigin(47.5172, -121.8062, 126.9)
PROXY = ProxyMap(boundary=np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float), polyhedra=(),
                 origin=ORIGIN, name="square")
C = Constraints(alpha_deg=46.0, z_min=30.0, z_max=60.0)


def mission_of(points, **kwargs):
    plan = ViewpointPlan(algorithm="VWSGA+", points=np.asarray(points, float), method="three-colouring")
    return build_mission(plan, np.arange(len(points)), PROXY, C, **kwargs)


points_strategy = st.lists(
    st.tuples(st.floats(0, 40), st.floats(0, 40), st.floats(1, 120)), min_size=1, max_size=25)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(points=points_strategy, launch=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
       end=st.sampled_from(["rtl", "land"]), speed=st.floats(0.5, 20))
def test_every_mission_re_reads_to_the_same_waypoints(tmp_path_factory, points, launch, end, speed):
    mission = mission_of(points, launch_xy=launch, end=end, cruise_speed_ms=speed)
    folder = tmp_path_factory.mktemp("m")
    write_plan(mission, folder / "m.plan")
    assert read_plan(folder / "m.plan") == mission
    write_wpl(mission, folder / "m.waypoints")
    again = read_wpl(folder / "m.waypoints")
    assert again.end == end and again.cruise_speed_ms == speed and again.n == mission.n
    assert (again.launch_lat_deg, again.launch_lon_deg, again.launch_amsl_m) == (
        mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    assert again.takeoff_alt_agl == pytest.approx(mission.takeoff_alt_agl, abs=1e-9)
    for a, b in zip(mission.waypoints, again.waypoints):
        assert (a.lat_deg, a.lon_deg, a.alt_amsl_m, a.yaw_deg, a.hold_s, a.acceptance_m) == (
            b.lat_deg, b.lon_deg, b.alt_amsl_m, b.yaw_deg, b.hold_s, b.acceptance_m)
        # WPL has no map origin: local coordinates are relative to home (the launch point)
        assert (b.x, b.y, b.z) == pytest.approx((a.x - launch[0], a.y - launch[1], a.z), abs=1e-3)


def test_plan_structure_as_qgroundcontrol_expects(tmp_path):
    mission = mission_of([[10, 10, 40], [30, 10, 45], [30, 30, 50]], launch_xy=(-5.0, 0.0))
    write_plan(mission, tmp_path / "m.plan")
    doc = json.loads((tmp_path / "m.plan").read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["version"] == 2
    assert doc["mission"]["plannedHomePosition"] == [mission.launch_lat_deg, mission.launch_lon_deg, 126.9]
    items = doc["mission"]["items"]
    assert [i["command"] for i in items] == [NAV_TAKEOFF, DO_CHANGE_SPEED] + [NAV_WAYPOINT] * 3 + [NAV_RTL]
    assert [i["doJumpId"] for i in items] == list(range(1, 7))
    for item in items:
        assert item["type"] == "SimpleItem" and len(item["params"]) == 7
    waypoints = items[2:5]
    for wp, expected in zip(waypoints, mission.waypoints):
        assert wp["frame"] == 0 and wp["AltitudeMode"] == 2
        assert wp["params"][6] == wp["Altitude"] == pytest.approx(126.9 + expected.z)
        assert wp["params"][1] == expected.acceptance_m and wp["params"][3] == expected.yaw_deg
    assert items[0]["params"][6] == pytest.approx(126.9 + C.z_min)
    assert items[1]["params"][1] == mission.cruise_speed_ms
    assert doc["flighttest"]["meta"]["algorithm"] == "VWSGA+"
    assert doc["flighttest"]["meta"]["constraints"]["alpha_deg"] == 46.0


def test_unset_yaw_and_hold_round_trip(tmp_path):
    mission = mission_of([[10, 10, 40], [20, 20, 40]])
    free = dataclasses.replace(mission, waypoints=tuple(
        dataclasses.replace(w, yaw_deg=None, hold_s=2.5) for w in mission.waypoints))
    write_plan(free, tmp_path / "m.plan")
    assert read_plan(tmp_path / "m.plan") == free
    assert json.loads((tmp_path / "m.plan").read_text())["mission"]["items"][2]["params"][3] is None
    write_wpl(free, tmp_path / "m.waypoints")
    assert [(w.yaw_deg, w.hold_s) for w in read_wpl(tmp_path / "m.waypoints").waypoints] == [(None, 2.5)] * 2


def test_yaw_follows_travel_and_land_end(tmp_path):
    mission = mission_of([[0, 20, 40], [20, 20, 40]], end="land")
    assert [w.yaw_deg for w in mission.waypoints] == pytest.approx([0.0, 90.0])
    write_wpl(mission, tmp_path / "m.waypoints")
    lines = (tmp_path / "m.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    home, last = lines[1].split("\t"), lines[-1].split("\t")
    assert home[0] == "0" and home[3] == str(NAV_WAYPOINT)
    assert last[3] == str(NAV_LAND) and float(last[8]) == mission.waypoints[-1].lat_deg


def test_ceiling_refusal_names_waypoint_and_altitude():
    mission = mission_of([[10, 10, 40], [20, 20, 130], [30, 30, 40]])
    with pytest.raises(MissionError, match=r"waypoint 2: altitude 130.00 m AGL \(256.90 m AMSL\)"):
        check_mission(mission)
    assert check_mission(mission, ceiling_agl=130.0) is mission


def test_geofence_refusal():
    mission = mission_of([[10, 10, 40], [45, 20, 40]])
    with pytest.raises(MissionError, match=r"waypoint 2 at \(45.00, 20.00\) m.*outside the geofence"):
        check_mission(mission, geofence=PROXY.boundary, origin=ORIGIN)
    with pytest.raises(MissionError, match="waypoint 2"):
        check_mission(mission, geofence=PROXY.boundary)
    check_mission(mission_of([[0, 0, 40], [40, 40, 40]]), geofence=PROXY.boundary, origin=ORIGIN)


def write(tmp_path, doc):
    path = tmp_path / "bad.plan"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def good_doc(tmp_path):
    write_plan(mission_of([[10, 10, 40], [20, 20, 40]]), tmp_path / "good.plan")
    return json.loads((tmp_path / "good.plan").read_text())


@pytest.mark.parametrize("change, fragment", [
    (lambda d: d.__setitem__("fileType", "Mission"), "fileType"),
    (lambda d: d["mission"].__setitem__("version", 1), "mission.version"),
    (lambda d: d["mission"]["items"][3].__setitem__("params", [0, 1]), r"mission.items\[3\]: params"),
    (lambda d: d["mission"]["items"][2].__setitem__("type", "ComplexItem"), r"mission.items\[2\].*ComplexItem"),
    (lambda d: d["mission"]["items"][3].__setitem__("command", 183), r"mission.items\[3\].*command 183"),
    (lambda d: d["mission"]["items"][3].__setitem__("frame", 10), r"mission.items\[3\].*frame 10"),
    (lambda d: d["mission"]["items"].pop(), "no RTL"),
    (lambda d: d["mission"]["items"].pop(0), "no takeoff"),
    (lambda d: d["mission"].__setitem__("plannedHomePosition", [1, 2]), "plannedHomePosition"),
])
def test_broken_plan_names_file_and_item(tmp_path, change, fragment):
    doc = good_doc(tmp_path)
    change(doc)
    path = write(tmp_path, doc)
    with pytest.raises(MissionError, match=fragment) as info:
        read_plan(path)
    assert str(info.value).startswith(str(path))


def test_broken_files(tmp_path):
    with pytest.raises(MissionError, match="not valid JSON"):
        read_plan(write(tmp_path, "{"))
    wpl = tmp_path / "bad.waypoints"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t-121\t100\t1\n1\t0\t0\t22\t0\t0\n")
    with pytest.raises(MissionError, match="line 3: expected 12"):
        read_wpl(wpl)
    wpl.write_text("hello\n")
    with pytest.raises(MissionError, match="QGC WPL 110"):
        read_wpl(wpl)
    with pytest.raises(MissionError, match="cannot read"):
        read_wpl(tmp_path / "absent.waypoints")


def test_relative_frame_plan_from_elsewhere(tmp_path):
    doc = good_doc(tmp_path)
    del doc["flighttest"]
    for item in doc["mission"]["items"]:
        if item["frame"] == 0:
            item["frame"], item["AltitudeMode"] = 3, 1
            item["params"][6] -= 126.9
    mission = read_plan(write(tmp_path, doc))
    assert mission.name == "bad" and mission.algorithm == "" and mission.meta == {}
    assert [w.alt_amsl_m for w in mission.waypoints] == pytest.approx([166.9, 166.9])
    assert [w.z for w in mission.waypoints] == pytest.approx([40.0, 40.0])
    assert mission.takeoff_alt_agl == pytest.approx(30.0)
    assert not math.isnan(mission.waypoints[0].yaw_deg)


def test_pymavlink_reads_our_wpl(tmp_path):
    from pymavlink import mavwp

    mission = mission_of([[10, 10, 40], [30, 10, 45]], end="land")
    write_wpl(mission, tmp_path / "m.waypoints")
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "m.waypoints")) == 1 + 2 + mission.n + 1
    commands = [loader.wp(i).command for i in range(loader.count())]
    assert commands == [NAV_WAYPOINT, NAV_TAKEOFF, DO_CHANGE_SPEED, NAV_WAYPOINT, NAV_WAYPOINT, NAV_LAND]
    third = loader.wp(3)
    assert (third.x, third.y, third.z, third.param2) == (
        mission.waypoints[0].lat_deg, mission.waypoints[0].lon_deg, mission.waypoints[0].alt_amsl_m, 1.0)


@pytest.mark.slow
async def test_mavsdk_imports_our_plan(tmp_path):
    """MAVSDK's own QGroundControl importer (MissionRaw) reads the .plan we write."""
    import socket

    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    mission = mission_of([[10, 10, 40], [30, 10, 45], [30, 30, 50]])
    write_plan(mission, tmp_path / "m.plan")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    # MissionRaw needs a system: a second MAVSDK instance plays the autopilot.
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as vehicle, \
            Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as gcs:
        await gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
        await vehicle.add_any_connection(f"udpout://127.0.0.1:{port}")
        await vehicle.server_component()
        system = await gcs.first_autopilot(timeout_s=20)
        assert system is not None
        imported = (await MissionRawAsync(system).import_qgroundcontrol_mission(str(tmp_path / "m.plan"))).mission_items
    assert [(i.command, i.frame) for i in imported] == [
        (NAV_TAKEOFF, 0), (DO_CHANGE_SPEED, 2), (NAV_WAYPOINT, 0), (NAV_WAYPOINT, 0), (NAV_WAYPOINT, 0), (NAV_RTL, 2)]
    for item, wp in zip(imported[2:5], mission.waypoints):
        assert (item.x, item.y) == (round(wp.lat_deg * 1e7), round(wp.lon_deg * 1e7))
        assert item.z == pytest.approx(wp.alt_amsl_m, abs=1e-4)
        assert item.param2 == wp.acceptance_m and item.param4 == pytest.approx(wp.yaw_deg, abs=1e-4)


def test_the_plan_carries_the_area_as_an_inclusion_geofence(tmp_path):
    """QGroundControl's geoFence: one inclusion polygon, [lat, lon] vertices, version 1;
    the boundary 5 m outside the area, reaching out to a launch point beyond it."""
    from shapely.geometry import Point, Polygon

    from planner.constraints import Constraints
    from planner.geometry.geodesy import geodetic_to_enu
    from planner.maps.generators import monte_carlo_map
    from planner.pipeline import plan_mission

    proxy = monte_carlo_map(1)
    for launch in ((-2.0, -2.0), (-60.0, 20.0)):
        mission = plan_mission(proxy, Constraints(alpha_deg=46, z_min=25, z_max=45), "lawn30",
                               launch_xy=launch).mission
        path = tmp_path / "m.plan"
        write_plan(mission, path)
        fence = json.loads(path.read_text())["geoFence"]
        assert fence["version"] == 2 and fence["circles"] == [] and len(fence["polygons"]) == 1
        polygon = fence["polygons"][0]
        assert polygon["inclusion"] is True and polygon["version"] == 1 and len(polygon["polygon"]) >= 4
        local = geodetic_to_enu(proxy.origin, np.array([[*v, proxy.origin.ground_amsl_m] for v in polygon["polygon"]]))
        area = Polygon(local[:, :2])
        assert area.is_valid and area.contains(Polygon(proxy.boundary).buffer(4.9, join_style=2))
        assert area.contains(Point(launch)) and not area.contains(Polygon(proxy.boundary).buffer(5.5).exterior)
        assert all(area.contains(Point(w.x, w.y)) for w in mission.waypoints)
        assert read_plan(path).fence == mission.fence   # and it reads back
