"""The Rerun review: save an .rrd and read it back to prove what it holds."""
import numpy as np
import pytest
from rerun.chunk import RrdReader

from flight_fixtures import small_study
from flighttest.cli import main
from logs.review import DRI_RGB, footprints
from planner.vehicle.camera import THERMAL_46


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    d = tmp_path_factory.mktemp("review")
    study = small_study(d)
    out = d / "review.rrd"
    assert main(["review", *map(str, study[:2]), "--save", str(out)]) == 0
    return out


def test_recording_holds_every_entity(rrd):
    reader = RrdReader(rrd)
    assert reader.recordings() and reader.blueprints()  # data plus the layout
    chunks = list(reader.stream())
    by_entity: dict[str, list] = {}
    for c in chunks:
        by_entity.setdefault(c.entity_path, []).append(c)
    for name in ("lawn", "vwsga_plus"):
        for entity in ("planned", "flown", "vehicle", "footprint", "targets"):
            assert f"/world/{name}/{entity}" in by_entity, entity
        for q in ("altitude", "speed", "battery", "distance"):
            series = by_entity[f"/series/{q}/{name}"]
            assert "vehicle_time" in series[0].timeline_names
            assert sum(c.num_rows for c in series) > 10
        for entity in ("track", "vehicle", "targets"):
            assert f"/geo/{name}/{entity}" in by_entity
    # The map view has the area without tiles: boundary and tree outlines as geo lines.
    assert {"/geo/map/boundary", "/geo/map/polyhedra"} <= set(by_entity)
    mesh = by_entity["/world/map/polyhedra"][0].to_record_batch()
    assert any("Mesh3D:vertex_positions" in n for n in mesh.schema.names)
    # Footprint over time: one closed outline per pose sample, on the vehicle timeline.
    fp = by_entity["/world/lawn/footprint"]
    assert sum(c.num_rows for c in fp) == sum(c.num_rows for c in by_entity["/world/lawn/vehicle"])


def test_targets_are_coloured_by_dri_class(rrd):
    chunk = next(c for c in RrdReader(rrd).stream() if c.entity_path == "/world/vwsga_plus/targets")
    batch = chunk.to_record_batch()
    col = next(n for n in batch.schema.names if n.endswith("Points3D:colors"))
    colours = batch.column(col).to_pylist()[0]
    labels = batch.column(next(n for n in batch.schema.names if n.endswith("Points3D:labels"))).to_pylist()[0]
    assert labels[0] == "vwsga+: A 25 px recognizable" and "undetectable" in labels[1]
    # Flight 2 of 2: its balls stand on the second level of each target's stack, and the
    # target names are written once, on the ground.
    z = batch.column(next(n for n in batch.schema.names if n.endswith("Points3D:positions"))).to_pylist()[0]
    names = next(c for c in RrdReader(rrd).stream() if c.entity_path == "/world/targets").to_record_batch()
    ground = names.column(next(n for n in names.schema.names if n.endswith("Points3D:positions"))).to_pylist()[0]
    assert [p[2] - g[2] for p, g in zip(z, ground)] == pytest.approx([1.0 + 2.5] * 2)
    assert names.column(next(n for n in names.schema.names if n.endswith("Points3D:labels"))).to_pylist()[0] == [
        "A", "G"]

    def rgba(rgb):
        r, g, b = rgb
        return (r << 24) | (g << 16) | (b << 8) | 255

    assert colours == [rgba(DRI_RGB["recognizable"]), rgba(DRI_RGB["undetectable"])]


def test_footprint_of_a_level_nadir_camera():
    fp = footprints(THERMAL_46, np.array([[0.0, 0.0, 40.0]]), np.zeros((1, 3)))[0]
    half_w = 40 * np.tan(np.radians(23))
    half_h = 40 * 256 / THERMAL_46.focal_px
    assert fp[:, 2] == pytest.approx(np.zeros(5))
    assert fp[0] == pytest.approx(fp[4])  # closed
    assert np.abs(fp[:, 0]).max() == pytest.approx(half_w)
    assert np.abs(fp[:, 1]).max() == pytest.approx(half_h)
    # over a valley floor 100 m down the same camera sees 140 m: a footprint 3.5 times as wide
    low = footprints(THERMAL_46, np.array([[0.0, 0.0, 40.0]]), np.zeros((1, 3)), np.array([-100.0]))[0]
    assert low[:, 2] == pytest.approx(np.full(5, -100.0))
    assert np.abs(low[:, 0]).max() == pytest.approx(3.5 * half_w)


def test_a_flight_over_another_map_brings_its_own(tmp_path):
    from flight_fixtures import MEADOWBROOK, leg_flight, write_flight
    from logs.review import write_rerun
    from planner.geometry.proxy import Polyhedron, ProxyMap
    from planner.maps.mapfile import dumps_map

    def one_tree(cx):
        sq = lambda h, z: np.array([[cx - h, -h, z], [cx + h, -h, z], [cx + h, h, z], [cx - h, h, z]])  # noqa: E731
        boundary = np.array([[-60, -60], [160, -60], [160, 60], [-60, 60]], dtype=float)
        return ProxyMap(boundary, (Polyhedron(sq(3, 0), sq(1, 12), "t"),), MEADOWBROOK)

    paths = [write_flight(tmp_path / f"{name}.mcap", leg_flight(), algorithm=name,
                          attachments={"map.json": dumps_map(one_tree(cx)).encode()})
             for name, cx in (("first", 20.0), ("second", 60.0))]
    out = write_rerun(paths, save=tmp_path / "two.rrd")
    entities = {c.entity_path for c in RrdReader(out).stream()}
    assert "/world/map/polyhedra" in entities and "/world/second/map/polyhedra" in entities
    assert "/world/first/map/polyhedra" not in entities


def test_review_without_save_on_a_headless_machine_says_so(tmp_path, monkeypatch, capsys):
    from flight_fixtures import leg_flight, write_flight

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = write_flight(tmp_path / "f.mcap", leg_flight())
    assert main(["review", str(path)]) == 2
    assert "use --save FILE.rrd" in capsys.readouterr().err


def test_events_and_status_texts_come_as_a_text_log_and_series_carry_the_flights_colour(tmp_path):
    """A real flight (embedded SITL through MAVSDK) reviewed: its story as a TextLog on
    the flight's timelines, each series named and coloured after its flight."""
    import asyncio
    from flight_fixtures import MEADOWBROOK, local_mission
    from flighttest.backends import sitl
    from flighttest.flight import fly_mission
    from logs.review import PALETTE, write_rerun

    async def fly():
        mission = local_mission(MEADOWBROOK, [[0, 0, 15], [30, 0, 15]], name="line", takeoff_alt_agl=15)
        home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
        async with sitl("embedded", home=home, speedup=20.0) as url:
            return await fly_mission(mission, url=url, out=tmp_path / "f.mcap", speedup=20.0)
    assert asyncio.run(fly()).status == "completed"
    out = write_rerun([tmp_path / "f.mcap"], save=tmp_path / "f.rrd")
    chunks = list(RrdReader(out).stream())
    logs = [c for c in chunks if c.entity_path == "/log/test"]
    assert logs and "mission_time" in logs[0].timeline_names
    texts = [text for c in logs for row in c.to_record_batch().column(
        next(n for n in c.to_record_batch().schema.names if n.endswith("TextLog:text"))).to_pylist() for text in row]
    assert any(t.startswith("takeoff") for t in texts) and any(t.startswith("autopilot: Takeoff detected") for t in texts)
    style = next(c for c in chunks if c.entity_path == "/series/altitude/test"
                 and any("SeriesLines:colors" in n for n in c.to_record_batch().schema.names)).to_record_batch()
    colour = style.column(next(n for n in style.schema.names if "SeriesLines:colors" in n)).to_pylist()[0][0]
    r, g, b = PALETTE[0]
    assert colour == (r << 24) | (g << 16) | (b << 8) | 0xFF


def test_show_a_plan_before_flying_it(tmp_path, capsys):
    """`flighttest show PLAN --map MAP`: the route, numbered waypoints, geofence, map view
    and the height profile with the limits the planner recorded."""
    from planner.constraints import Constraints
    from planner.maps.generators import monte_carlo_map
    from planner.maps.mapfile import save_map
    from planner.mission.missionfile import write_plan
    from planner.pipeline import plan_mission

    proxy = monte_carlo_map(5)
    mission = plan_mission(proxy, Constraints(alpha_deg=60.0, z_min=30.0, z_max=40.0), "vwsga+").mission
    write_plan(mission, tmp_path / "m.plan")
    save_map(proxy, tmp_path / "map.json")
    out = tmp_path / "plan.rrd"
    assert main(["show", str(tmp_path / "m.plan"), "--map", str(tmp_path / "map.json"), "--save", str(out)]) == 0
    assert f"plan m.plan ({mission.n} waypoints)" in capsys.readouterr().out
    reader = RrdReader(out)
    assert reader.blueprints()
    by_entity: dict[str, list] = {}
    for c in reader.stream():
        by_entity.setdefault(c.entity_path, []).append(c)
    assert {"/world/map/polyhedra", "/world/plan/route", "/world/plan/waypoints", "/world/plan/launch",
            "/world/plan/geofence", "/geo/plan/route", "/geo/plan/geofence", "/geo/map/polyhedra"} <= set(by_entity)
    batch = by_entity["/world/plan/waypoints"][0].to_record_batch()
    labels = batch.column(next(n for n in batch.schema.names if n.endswith("Points3D:labels"))).to_pylist()[0]
    assert labels[0].startswith("1: ") and len(labels) == mission.n
    # The profile: every route vertex (launch, climb, waypoints, return, descent) against metres
    # along the route, the limits, and axes ticked in metres (issue 24.10: not '#0 #100').
    def column(entity, suffix):
        batch = by_entity[entity][0].to_record_batch()
        return batch.column(next(n for n in batch.schema.names if n.endswith(suffix))).to_pylist()[0]
    strip = column("/profile/height", "LineStrips2D:strips")[0]
    assert len(strip) == mission.n + 4 and strip[0][0] == 0.0
    assert column("/profile/z_max", "LineStrips2D:labels") == ["z_max 40 m"]
    ticks = column("/profile/ticks", "Points2D:labels")
    assert "0 m" in ticks and any(t.endswith(" m AGL") for t in ticks) and not any("#" in t for t in ticks)


def test_show_recordings_and_refuses_a_mix(tmp_path, capsys):
    study = small_study(tmp_path)
    out = tmp_path / "flights.rrd"
    assert main(["show", *map(str, study[:2]), "--save", str(out)]) == 0
    assert "/world/vwsga_plus/flown" in {c.entity_path for c in RrdReader(out).stream()}
    (tmp_path / "m.plan").write_text("{}")
    assert main(["show", str(study[0]), str(tmp_path / "m.plan"), "--save", str(out)]) == 2
    assert "give one plan" in capsys.readouterr().err
    assert main(["show", str(study[0]), "--map", "x.json", "--save", str(out)]) == 2
    assert "brings its own map" in capsys.readouterr().err
    assert main(["show", str(tmp_path / "m.plan"), "--save", str(out)]) == 2   # not a plan: named
    assert "m.plan" in capsys.readouterr().err


def test_over_a_terrain_the_map_stands_on_it_in_the_flights_frame():
    """The flights' positions are above the origin's ground; the map's points (heights
    above the ground under them) are raised by the terrain there, and the terrain itself
    is a mesh at its heights, so a path 30 m above a valley floor is drawn 30 m above it."""
    from logs.terrain_frame import on_terrain, terrain_mesh
    from planner.geometry.proxy import GeoOrigin, Polyhedron, ProxyMap
    from planner.geometry.terrain import Terrain

    gx = -10.0 + 2.0 * np.arange(61)
    terrain = Terrain(-10.0, -10.0, 2.0, np.tile(400.0 - 100.0 * np.clip(1 - np.abs(gx - 50.0) / 30.0, 0, None),
                                                 (21, 1)))
    square = np.array([[48.0, 8.0], [52.0, 8.0], [52.0, 12.0], [48.0, 12.0]])
    tree = Polyhedron(np.column_stack([square, np.zeros(4)]), np.column_stack([square, np.full(4, 15.0)]))
    proxy = ProxyMap(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 20.0], [0.0, 20.0]]), (tree,),
                     GeoOrigin(46.0, 7.0, 400.0), terrain=terrain)
    raised = on_terrain(proxy, [[50.0, 10.0, 15.0], [0.0, 10.0, 15.0]])
    assert raised[:, 2] == pytest.approx([-100.0 + 15.0, 15.0])     # the tree's top on the valley floor
    vertices, triangles = terrain_mesh(proxy)
    assert len(vertices) == 61 * 21 and len(triangles) == 2 * 60 * 20
    assert vertices[:, 2].min() == pytest.approx(-100.0) and vertices[:, 2].max() == pytest.approx(0.0)
    coarse, _ = terrain_mesh(proxy, max_nodes=31)
    assert len(coarse) == 31 * 11                                      # every 2nd node
    flat = ProxyMap(proxy.boundary, (tree,), proxy.origin)
    assert on_terrain(flat, [[50.0, 10.0, 15.0]])[0, 2] == 15.0


def test_show_a_plan_over_a_terrain_in_true_altitudes(tmp_path, capsys):
    """Over the valley map: the terrain mesh is drawn, the waypoints stand at their
    altitude above the origin's ground (down in the valley), labelled by their height
    above the ground (100 m), and the route's altitudes AMSL are what the autopilot flies."""
    from planner.constraints import Constraints
    from planner.maps.mapfile import save_map
    from planner.mission.missionfile import write_plan
    from planner.mission.plan_figure import route_amsl
    from planner.pipeline import plan_mission

    from test_terrain import valley_map

    proxy = valley_map()
    mission = plan_mission(proxy, Constraints(alpha_deg=85, z_min=100, z_max=110), "lawn30", launch_xy=(-2.0, -2.0),
                           transect_angle_deg=90).mission
    amsl = route_amsl(mission)
    assert len(amsl) == mission.n + 4 and amsl[0] == mission.launch_amsl_m and amsl[-2] == amsl[-3]
    write_plan(mission, tmp_path / "v.plan")
    save_map(proxy, tmp_path / "valley.json")
    out = tmp_path / "v.rrd"
    assert main(["show", str(tmp_path / "v.plan"), "--map", str(tmp_path / "valley.json"), "--save", str(out)]) == 0
    capsys.readouterr()
    by_entity = {c.entity_path: c for c in RrdReader(out).stream()}
    assert "/world/map/terrain" in by_entity
    batch = by_entity["/world/plan/waypoints"].to_record_batch()
    z = np.array(batch.column(next(n for n in batch.schema.names if n.endswith("Points3D:positions"))).to_pylist()[0])
    assert z[:, 2] == pytest.approx([w.alt_amsl_m - 400.0 for w in mission.waypoints])
    assert z[:, 2].min() == pytest.approx(0.0)                       # 100 m over the valley floor at 300 m
    labels = batch.column(next(n for n in batch.schema.names if n.endswith("Points3D:labels"))).to_pylist()[0]
    assert labels[0] == "1: 100.0 m"


def test_time_series_open_on_the_whole_flight():
    """Issue 24.10: the visible range chooses the data; the x axis's own range is what
    the plot opens on (without it: -20 s .. +30 s round the cursor, seen under Xvfb)."""
    from logs.review import blueprint

    def views(c):
        for x in getattr(c, "contents", []):
            yield x
            yield from views(x)
    series = [v for v in views(blueprint(["a", "b"]).root_container) if type(v).__name__ == "TimeSeriesView"]
    assert len(series) == 4 and all({"TimeAxis", "VisibleTimeRanges"} <= set(v.properties) for v in series)
