"""No-fly zones (issue 23.1): a .plan's whole QGroundControl geofence — inclusion and
exclusion polygons and circles — is read, kept, checked before flight (a waypoint or leg
inside an exclusion or outside every inclusion is refused, exit 2, naming the zone and
the item), uploaded to the autopilot as fence items and enforced by the embedded SITL."""
import asyncio
import dataclasses
import json

import numpy as np
import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from flight_fixtures import MEADOWBROOK, local_mission
from flighttest.adapter import adapter_for
from flighttest.geofence import (CIRCLE_EXCLUSION, POLYGON_EXCLUSION, POLYGON_INCLUSION, FenceWatch, fence_items)
from flighttest.mission_check import check_mission_flyable
from flighttest.mission_items import mission_items
from planner.geometry.geodesy import enu_to_geodetic, geodetic_to_enu
from planner.geometry.proxy import GeoOrigin
from planner.mission.geozones import Zone
from planner.mission.missionfile import MissionError, read_mission, write_plan
from test_sim_mavsdk import GUARD_S, HOME, config, vehicle, wait_healthy


def lat_lon(origin, xy):
    lla = enu_to_geodetic(origin, np.column_stack([np.asarray(xy, float), np.zeros(len(xy))]))
    return tuple((float(a), float(b)) for a, b, _ in lla)


def square(origin, cx, cy, half):
    return lat_lon(origin, [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
                            [cx - half, cy + half]])


def circle(origin, x, y, radius):
    (lat, lon), = lat_lon(origin, [[x, y]])
    return lat, lon, radius


def mission_with(zones, points=((0, 0, 12), (60, 0, 12), (60, 60, 12)), origin=MEADOWBROOK):
    mission = local_mission(origin, list(points), name="zones", takeoff_alt_agl=12.0)
    return dataclasses.replace(mission, zones=tuple(zones))


def test_the_whole_qgc_geofence_is_read_kept_and_written(tmp_path):
    zones = (Zone(False, polygon=square(MEADOWBROOK, 30, 30, 5), label="geoFence.polygons[0]"),
             Zone(False, circle=circle(MEADOWBROOK, 100, 100, 15.0), label="geoFence.circles[0]"),
             Zone(True, circle=circle(MEADOWBROOK, 0, 0, 500.0), label="geoFence.circles[1]"))
    write_plan(mission_with(zones), tmp_path / "z.plan")
    doc = json.loads((tmp_path / "z.plan").read_text())["geoFence"]
    assert [p["inclusion"] for p in doc["polygons"]] == [False]
    assert [(c["inclusion"], c["circle"]["radius"]) for c in doc["circles"]] == [(False, 15.0), (True, 500.0)]
    back = read_mission(tmp_path / "z.plan")
    assert back.zones == zones and back.fence == ()
    # extract writes the recording's mission back through the same writer: a second round trip holds
    write_plan(back, tmp_path / "again.plan")
    assert read_mission(tmp_path / "again.plan").zones == zones
    bad = json.loads((tmp_path / "z.plan").read_text())
    bad["geoFence"]["circles"][0]["circle"]["radius"] = -3
    (tmp_path / "bad.plan").write_text(json.dumps(bad))
    with pytest.raises(MissionError, match=r"geoFence.circles\[0\].circle.radius"):
        read_mission(tmp_path / "bad.plan")


def test_a_mission_into_a_no_fly_zone_is_refused_naming_the_zone_and_the_item(tmp_path):
    around = Zone(False, polygon=square(MEADOWBROOK, 60, 0, 6), label="geoFence.polygons[1]")
    with pytest.raises(MissionError, match=r"item \d+ \(NAV_WAYPOINT\): position .* is inside no-fly zone "
                                           r"geoFence.polygons\[1\] \(exclusion polygon, 4 vertices\)"):
        check_mission_flyable(mission_with([around]))
    across = Zone(False, circle=circle(MEADOWBROOK, 30, 0, 5.0), label="geoFence.circles[0]")  # on the first leg
    with pytest.raises(MissionError, match=r"the leg from .* to item \d+ \(NAV_WAYPOINT\) crosses no-fly zone "
                                           r"geoFence.circles\[0\] \(exclusion circle, radius 5 m\)"):
        check_mission_flyable(mission_with([across]))
    home_run = Zone(False, circle=circle(MEADOWBROOK, 30, 30, 5.0), label="geoFence.circles[0]")  # on the way home
    with pytest.raises(MissionError, match="crosses no-fly zone"):
        check_mission_flyable(mission_with([home_run]))
    small = Zone(True, circle=circle(MEADOWBROOK, 0, 0, 40.0), label="geoFence.circles[0]")
    with pytest.raises(MissionError, match=r"outside every inclusion zone, e.g. geofence zone geoFence.circles\[0\]"):
        check_mission_flyable(mission_with([small]))
    aside = Zone(False, polygon=square(MEADOWBROOK, -40, -40, 5), label="geoFence.polygons[0]")
    check_mission_flyable(mission_with([aside, dataclasses.replace(small, circle=circle(MEADOWBROOK, 0, 0, 200.0))]))

    # The case as a user meets it: an exclusion drawn round the waypoints in QGroundControl
    from flighttest.cli import main
    write_plan(mission_with([]), tmp_path / "m.plan")
    doc = json.loads((tmp_path / "m.plan").read_text())
    doc["geoFence"]["polygons"].append({"inclusion": False, "version": 1, "polygon": [
        list(v) for v in square(MEADOWBROOK, 30, 30, 45)]})
    (tmp_path / "m.plan").write_text(json.dumps(doc))
    assert main(["fly", str(tmp_path / "m.plan"), "--out", str(tmp_path / "m.mcap"), "--gcs", "none"]) == 2
    assert not (tmp_path / "m.mcap").exists()


def test_every_zone_goes_up_as_fence_items_and_the_harness_watches_them():
    zones = (Zone(False, polygon=square(MEADOWBROOK, 30, 30, 5)), Zone(False, circle=circle(MEADOWBROOK, 90, 0, 8.0)))
    mission = dataclasses.replace(mission_with(zones), fence=square(MEADOWBROOK, 30, 30, 200))
    items = fence_items(mission)
    assert [i.command for i in items] == [POLYGON_INCLUSION] * 4 + [POLYGON_EXCLUSION] * 4 + [CIRCLE_EXCLUSION]
    assert items[-1].param1 == 8.0 and [i.seq for i in items] == list(range(9))
    watch = FenceWatch(mission)
    (lat, lon), = lat_lon(MEADOWBROOK, [[0, 0]])
    assert watch.advance(1.0, lat, lon) is None
    (lat, lon), = lat_lon(MEADOWBROOK, [[91, 1]])
    breach = watch.advance(2.0, lat, lon)
    assert breach is not None and "entered no-fly zone" in breach.describe() and 6.0 < breach.outside_m < 8.0


async def test_the_embedded_autopilot_holds_at_a_no_fly_zone_it_flies_into():
    """Uploaded by MAVSDK as a ground station does (fence items read back alike); a mission
    straight through an exclusion circle, started without the harness's check: PX4's
    GF_ACTION 2 holds at the edge, as for leaving an inclusion fence."""
    origin = GeoOrigin(*HOME)
    zone = Zone(False, circle=circle(origin, 40, 0, 8.0), label="geoFence.circles[0]")
    mission = mission_with([zone], points=((0, 0, 10), (80, 0, 10)), origin=origin)
    async with vehicle(config()) as (_, drone):
        raw, telemetry = MissionRawAsync(drone), TelemetryAsync(drone)
        await raw.upload_mission([i.to_mavsdk() for i in mission_items(mission, adapter_for("px4")).items])
        await raw.upload_geofence(fence_items(mission))
        back = await raw.download_geofence()
        assert [(i.command, i.param1) for i in back] == [(CIRCLE_EXCLUSION, 8.0)]
        await asyncio.wait_for(wait_healthy(telemetry), GUARD_S)
        action = ActionAsync(drone)
        await action.arm()
        await raw.start_mission()

        async def held_short():
            async for p in telemetry.subscribe_position():
                if await telemetry.flight_mode() == FlightMode.HOLD and p.relative_altitude_m > 5:
                    return geodetic_to_enu(origin, [[p.latitude_deg, p.longitude_deg, origin.ground_amsl_m]])[0, 0]
        x = await asyncio.wait_for(held_short(), GUARD_S * 3)
        assert 25.0 < x < 40.0, x   # held at (not through) the zone's edge at x = 32
        await action.land()


# ----------------------------------------------------------------------------- no-fly zones in the map

def zoned_map():
    from planner.geometry.proxy import NoFlyZone
    from planner.maps.generators import monte_carlo_map
    from planner.maps.mapfile import circle_ring
    proxy = monte_carlo_map(7)
    (x0, y0), (x1, y1) = proxy.boundary.min(axis=0), proxy.boundary.max(axis=0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    zones = (NoFlyZone("helipad", circle_ring(cx, cy, 6.0), (cx, cy, 6.0)),
             NoFlyZone("powerline", np.array([[x0 + 5, cy + 12], [x1 - 5, cy + 12], [x1 - 5, cy + 15], [x0 + 5, cy + 15]])))
    return dataclasses.replace(proxy, no_fly=zones)


def test_map_no_fly_zones_are_read_written_and_checked(tmp_path):
    from planner.geometry.proxy import ProxyError
    from planner.maps.mapfile import dumps_map, loads_map
    proxy = zoned_map()
    back = loads_map(dumps_map(proxy))
    assert [z.name for z in back.no_fly] == ["helipad", "powerline"] and back.no_fly[0].circle == proxy.no_fly[0].circle
    assert np.allclose(back.no_fly[1].ring, proxy.no_fly[1].ring)
    doc = json.loads(dumps_map(proxy))
    for zone, message in (({"name": "x"}, "either polygon .* or circle"), ({"circle": [1, 2]}, r"no_fly\[2\].circle"),
                          ({"polygon": [[0, 0], [1, 1]]}, "3 or more"), ({"circle": [1, 2, 3], "radius": 4}, "radius"),
                          ({"polygon": [[0, 0], [2, 2], [2, 0], [0, 2]]}, r"no_fly\[2\]")):
        bad = dict(doc, no_fly=[*doc["no_fly"], zone])
        with pytest.raises(ProxyError, match=message):
            from planner.geometry.validation import validate_map
            validate_map(loads_map(json.dumps(bad)))


@pytest.mark.parametrize("algorithm", ["vwsga+", "optimal", "lawn70"])
def test_the_planner_keeps_out_of_the_maps_no_fly_zones(algorithm):
    """No waypoint inside (or within the margin of) a zone, no leg through one (detours
    round it, as round a notch of the fence), and the mission carries the zones as
    exclusion zones, which the pre-flight check then passes."""
    from shapely.geometry import LineString, Point, Polygon

    from planner.constraints import Constraints
    from planner.geometry.geodesy import geodetic_to_enu
    from planner.pipeline import plan_mission
    from planner.route.nofly import ZONE_MARGIN_M
    proxy = zoned_map()
    result = plan_mission(proxy, Constraints(alpha_deg=46, z_min=25, z_max=40), algorithm,
                          options={"time_limit": 60} if algorithm == "optimal" else {})
    mission = result.mission
    xy = geodetic_to_enu(proxy.origin, [[w.lat_deg, w.lon_deg, w.alt_amsl_m] for w in mission.waypoints])[:, :2]
    route = np.vstack([[0.0, 0.0], xy, [0.0, 0.0]])
    for zone in proxy.no_fly:
        shape = Polygon(zone.ring)
        assert not any(shape.buffer(ZONE_MARGIN_M - 0.01).contains(Point(p)) for p in xy), zone.name
        assert not shape.intersects(LineString(route)), (algorithm, zone.name)
    assert [z.label for z in mission.zones] == ["no_fly 'helipad'", "no_fly 'powerline'"]
    assert all(not z.inclusion for z in mission.zones) and mission.zones[0].circle[2] == 6.0
    check_mission_flyable(mission)


@pytest.mark.slow
def test_a_mission_planned_round_no_fly_zones_flies_clean(tmp_path):
    from flighttest.cli import main
    from flighttest.recorder import read_recording
    from planner.maps.mapfile import save_map
    save_map(zoned_map(), tmp_path / "zoned.map.json")
    assert main(["plan", str(tmp_path / "zoned.map.json"), "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
                 "--z-max", "40", "--out", str(tmp_path / "z.plan")]) == 0
    assert main(["fly", str(tmp_path / "z.plan"), "--map", str(tmp_path / "zoned.map.json"), "--speedup", "30",
                 "--gcs", "none", "--out", str(tmp_path / "z.mcap")]) == 0
    recording = read_recording(tmp_path / "z.mcap")
    uploaded = [e["detail"] for e in recording.topic("/flight/event") if e["event"] == "uploaded"][0]
    assert "1 exclusion polygon" in uploaded and "1 exclusion circle" in uploaded
    assert not [e for e in recording.topic("/flight/event") if e["event"] == "geofence_breach"]


def test_review_draws_the_flights_fence_and_no_fly_zones(tmp_path):
    """The zones a recording's mission carried, in review's 3D and map views."""
    from rerun.chunk import RrdReader

    from flight_fixtures import leg_flight, write_flight
    from flighttest.cli import main
    from planner.mission.missionfile import plan_document
    zones = (Zone(False, polygon=square(MEADOWBROOK, 30, 30, 5), label="geoFence.polygons[1]"),
             Zone(False, circle=circle(MEADOWBROOK, 90, 0, 8.0), label="geoFence.circles[0]"))
    mission = dataclasses.replace(mission_with(zones), fence=square(MEADOWBROOK, 30, 30, 200))
    path = write_flight(tmp_path / "z.mcap", leg_flight(),
                        attachments={"mission.plan": json.dumps(plan_document(mission)).encode()})
    assert main(["review", str(path), "--save", str(tmp_path / "z.rrd")]) == 0
    entities = {c.entity_path for c in RrdReader(tmp_path / "z.rrd").stream()}
    for entity in ("fence/0", "nofly/1", "nofly/2"):
        assert any(e.startswith("/world/") and e.endswith(entity) for e in entities), (entity, sorted(entities))
        assert any(e.startswith("/geo/") and e.endswith(entity) for e in entities), entity
