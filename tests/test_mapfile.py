"""Map file format: round trips, and errors that name the file and the JSON path."""
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner.geometry.proxy import ProxyError
from planner.maps.generators import monte_carlo_map, voronoi_map
from planner.maps.mapfile import dumps_map, load_map, loads_map, save_map

EXAMPLE = {
    "format": "occlusion-proxy-map", "version": 1, "name": "one-tree",
    "origin": {"lat_deg": 47.5172, "lon_deg": -121.8062, "ground_amsl_m": 126.9},
    "epsilon_m": 0.5,
    "boundary": [[0, 0], [40, 0], [40, 40], [0, 40]],
    "polyhedra": [{"name": "oak", "bottom": [[10, 10, 0], [16, 10, 0], [16, 16, 0], [10, 16, 0]],
                   "top": [[11, 11, 18], [15, 11, 18], [15, 15, 18], [11, 15, 18]]}],
    "meta": {"source": "hand-made"},
}


def same_map(a, b):
    assert a.name == b.name and a.origin == b.origin and a.epsilon == b.epsilon and a.meta == b.meta
    assert np.array_equal(a.boundary, b.boundary)
    assert len(a.polyhedra) == len(b.polyhedra)
    for p, q in zip(a.polyhedra, b.polyhedra):
        assert p.name == q.name and np.array_equal(p.bottom, q.bottom) and np.array_equal(p.top, q.top)


def test_documented_example_loads(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(json.dumps(EXAMPLE))
    proxy = load_map(path)
    assert proxy.name == "one-tree" and proxy.epsilon == 0.5 and proxy.origin.ground_amsl_m == 126.9
    assert proxy.polyhedra[0].name == "oak" and proxy.z_top == 18.0
    assert proxy.meta == {"source": "hand-made"}


def test_documented_terrain_example_loads_and_round_trips():
    """docs/map-format.md's terrain: 5 m rise to the east, 1 m to the north over 40 m."""
    doc = json.loads(json.dumps(EXAMPLE))
    doc["terrain"] = {"x0_m": 0, "y0_m": 0, "cell_m": 20,
                      "heights_amsl_m": [[126.9, 129.4, 131.9], [127.4, 129.9, 132.4], [127.9, 130.4, 132.9]]}
    proxy = loads_map(json.dumps(doc))
    assert proxy.terrain.shape == (3, 3) and proxy.terrain.relief_m == pytest.approx(6.0)
    again = loads_map(dumps_map(proxy))
    same_map(again, proxy)
    assert np.array_equal(again.terrain.heights_amsl, proxy.terrain.heights_amsl)
    assert loads_map(json.dumps(EXAMPLE)).terrain is None


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_generated_maps_round_trip_exactly(seed, voronoi):
    proxy = (voronoi_map if voronoi else monte_carlo_map)(seed)
    again = loads_map(dumps_map(proxy))
    same_map(loads_map(dumps_map(again)), again)
    assert len(again.polyhedra) == len(proxy.polyhedra)


def test_save_then_load(tmp_path):
    proxy = monte_carlo_map(3)
    save_map(proxy, tmp_path / "m.json")
    same_map(load_map(tmp_path / "m.json"), loads_map(dumps_map(proxy)))


def broken(change):
    doc = json.loads(json.dumps(EXAMPLE))
    change(doc)
    return json.dumps(doc)


@pytest.mark.parametrize("change, fragments", [
    (lambda d: d["polyhedra"][0]["top"].__setitem__(2, [15, 15]), ["polyhedra[0].top[2]", "expected [x, y, z]"]),
    (lambda d: d["polyhedra"][0]["bottom"][1].__setitem__(0, "ten"), ["polyhedra[0].bottom[1]", "number"]),
    (lambda d: d.pop("version"), ["version", "missing"]),
    (lambda d: d.__setitem__("version", 7), ["version", "7"]),
    (lambda d: d["origin"].pop("lat_deg"), ["origin.lat_deg"]),
    (lambda d: d.__setitem__("polyhedron", []), ["unknown field 'polyhedron'"]),
    (lambda d: d["polyhedra"][0].pop("top"), ["polyhedra[0].top", "missing"]),
    (lambda d: d.__setitem__("boundary", [[0, 0], [1, 1]]), ["boundary", "at least 3"]),
    (lambda d: d["polyhedra"][0]["top"].pop(), ["polyhedron 0 ('oak')", "vertices"]),
    (lambda d: d.__setitem__("epsilon_m", -2), ["epsilon"]),
])
def test_errors_name_file_and_path(tmp_path, change, fragments):
    path = tmp_path / "bad.json"
    path.write_text(broken(change))
    with pytest.raises(ProxyError) as info:
        load_map(path)
    message = str(info.value)
    assert message.startswith(str(path))
    for fragment in fragments:
        assert fragment in message


def test_nan_literal_is_rejected():
    text = json.dumps(EXAMPLE).replace('"epsilon_m": 0.5', '"epsilon_m": NaN')
    with pytest.raises(ProxyError, match="NaN"):
        loads_map(text, source="x.json")


def test_not_json_and_missing_file(tmp_path):
    with pytest.raises(ProxyError, match=r"x\.json: not valid JSON"):
        loads_map("{", source="x.json")
    with pytest.raises(ProxyError, match="cannot read map file"):
        load_map(tmp_path / "absent.json")
