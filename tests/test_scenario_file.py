"""The declarative scenario form: TOML parses into a Scenario; malformed files name
the line and the field."""
from pathlib import Path

import pytest

from planner.maps.generators import monte_carlo_map
from planner.maps.mapfile import save_map
from scenarios.criteria import BatteryUsedAtMost, Completed, CoverageAtLeast, Exceeds
from scenarios.registry import BUILTIN_DIR, builtin_scenarios, find_scenario
from scenarios.scenariofile import ScenarioFileError, key_line, load_scenario, loads_scenario

GOOD = """\
name = "two"
description = "two flights"
launch = [2.0, 3.0]

[map]
source = "montecarlo"
seed = 5

[sitl]
speedup = 45
wind = { speed_ms = 6, direction_deg = 90 }

[defaults]
altitude = "amsl"
z_min = 160
z_max = 195

[criteria]
completed = true
battery_used_max = 70

[[flights]]
label = "plus"
algorithm = "vwsga+"
criteria = { coverage_min = 100 }

[[flights]]
label = "lawn"
algorithm = "lawn70"
camera = "visual"
transect_angle_deg = 48
faults = [{ kind = "battery_low", at_s = 30, value = 15 }]
criteria = { exceeds = { flight = "plus", metrics = ["time_s"] } }

[[targets]]
name = "A"
kind = "person"
x = 10
y = 12
width_m = 0.5
length_m = 1.7
height_m = 0.3
occlusion = "heavy"
"""


def test_good_file_parses_into_scenario(tmp_path):
    s = loads_scenario(GOOD, tmp_path / "two.toml")
    assert s.name == "two" and s.map.kind == "montecarlo" and s.map.seed == 5
    assert s.sitl.speedup == 45 and s.sitl.wind.speed_ms == 6
    assert s.launch_xy == (2.0, 3.0)
    assert s.criteria == (Completed(True), BatteryUsedAtMost(70.0))
    plus, lawn = s.flights
    assert plus.criteria == (CoverageAtLeast(100.0),)
    assert lawn.camera == "visual" and lawn.transect_angle_deg == 48
    assert lawn.faults[0].kind == "battery_low" and lawn.faults[0].value == 15
    assert lawn.criteria == (Exceeds("plus", ("time_s",)),)
    assert s.targets[0].occlusion == "heavy"


def test_sitl_params_are_boot_parameters_of_the_embedded_autopilot(tmp_path):
    text = GOOD.replace("speedup = 45", "speedup = 45\nparams = { COM_LOW_BAT_ACT = 0, RTL_RETURN_ALT = 40.5 }")
    s = loads_scenario(text, tmp_path / "two.toml")
    assert s.sitl.params == (("COM_LOW_BAT_ACT", 0.0), ("RTL_RETURN_ALT", 40.5))
    for bad, needle in (('params = { rtl_alt = 40 }', "parameter name"), ('params = { RTL_ALT = "high" }', "number"),
                        ('params = 3', "table")):
        err = _error(GOOD.replace("speedup = 45", f"speedup = 45\n{bad}"))
        assert err.field.startswith("sitl.params") and needle in str(err)


def test_amsl_altitudes_become_agl_against_the_map_ground(tmp_path):
    from planner.maps.meadowbrook_forest import meadowbrook_map

    s = loads_scenario(GOOD, tmp_path / "two.toml")
    c = s.flights[0].constraints(meadowbrook_map(0))
    assert c.z_min == pytest.approx(160 - 126.9) and c.z_max == pytest.approx(195 - 126.9)
    assert c.alpha_deg == 46.0  # the thermal camera's field of view


def test_relative_map_path_is_taken_from_the_file_folder(tmp_path):
    save_map(monte_carlo_map(5), tmp_path / "area.json")
    text = GOOD.replace('source = "montecarlo"\nseed = 5', 'source = "file"\npath = "area.json"')
    s = loads_scenario(text, tmp_path / "two.toml")
    assert Path(s.map.path) == (tmp_path / "area.json").resolve()


@pytest.mark.parametrize("edit, field, message", [
    (('seed = 5', 'seed = 5\npath = "nowhere.json"\n'), "map.path", "no such file"),
    (('algorithm = "vwsga+"', 'algorithm = "vwsga+"\nalpha_deg = 180'), "flights[0].alpha_deg", "(0, 180)"),
    (('z_min = 160', 'z_min = -600'), "defaults.z_min", "[-500, 10000]"),
    (('altitude = "amsl"\nz_min = 160\nz_max = 195', 'z_min = -5'), "defaults.z_min", "[0, 1000]"),
    (('speedup = 45', 'speedup = inf'), "sitl.speedup", "finite"),
    (('speedup = 45', 'speedup = 45\nvehicle = "x-wing"'), "sitl.vehicle", "not a vehicle profile"),
    (('launch = [2.0, 3.0]', 'launch = [2.0, 3.0]\ntrials = 1000000000000'), "trials", "1..1000"),
    (('launch = [2.0, 3.0]', 'launch = [1e9, 3.0]'), "launch", "[-100000, 100000]"),
    (('direction_deg = 90', 'direction_deg = 90, gust_ms = 1e9'), "sitl.wind", "0..60 m/s"),
])
def test_out_of_range_values_are_refused_at_load_with_their_line(edit, field, message):
    text = GOOD.replace(*edit, 1)
    assert text != GOOD
    err = _error(text)
    assert err.field == field, err
    assert message in str(err)
    assert err.line is not None


def test_broken_map_file_and_non_utf8_scenario_are_bad_input(tmp_path):
    (tmp_path / "area.json").write_text('{"format": "occlusion-proxy-map", "version": 1, "origin": {}}')
    text = GOOD.replace('source = "montecarlo"\nseed = 5', 'source = "file"\npath = "area.json"')
    with pytest.raises(ScenarioFileError, match="origin.lat_deg"):
        loads_scenario(text, tmp_path / "two.toml")
    (tmp_path / "bad.toml").write_bytes(b'name = "\xff"\n')
    with pytest.raises(ScenarioFileError, match="not UTF-8"):
        load_scenario(tmp_path / "bad.toml")


def _error(text: str) -> ScenarioFileError:
    with pytest.raises(ScenarioFileError) as info:
        loads_scenario(text, "bad.toml")
    return info.value


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("old,new,field,needle", [
    ('z_max = 195', 'z_max = "high"', "defaults.z_max", 'z_max = "high"'),
    ('algorithm = "lawn70"', 'algorithm = "lawn90"', "flights[1].algorithm", 'algorithm = "lawn90"'),
    ('battery_used_max = 70', 'battery_used_max = "lots"', "criteria.battery_used_max", "battery_used_max"),
    ('kind = "battery_low"', 'kind = "meteor"', "flights[1].faults[0].kind", "faults = "),
    ('occlusion = "heavy"', 'occlusion = "total"', "targets[0].occlusion", 'occlusion = "total"'),
    ('transect_angle_deg = 48', 'transect_angle = 48', "flights[1].transect_angle", "transect_angle = 48"),
    ('speedup = 45', 'speedup = -1', "sitl.speedup", "speedup = -1"),
    ('criteria = { coverage_min = 100 }', 'criteria = { coverage_over = 100 }', "flights[0].criteria.coverage_over",
     "coverage_over"),
])
def test_malformed_file_names_line_and_field(old, new, field, needle):
    text = GOOD.replace(old, new)
    err = _error(text)
    assert err.field == field
    assert err.line == _line_of(text, needle)
    assert f"bad.toml:{err.line}" in str(err) and field in str(err)


def test_syntax_error_reports_tomllib_line():
    text = GOOD.replace('seed = 5', 'seed = = 5')
    err = _error(text)
    assert err.line == _line_of(text, "seed = = 5") and err.field == "(syntax)"


def test_missing_required_parts():
    assert _error(GOOD.replace('name = "two"\n', '')).field == "name"
    err = _error(GOOD.replace('label = "lawn"', 'label = "plus"'))
    assert err.field == "flights[1].label" and "duplicate" in str(err)
    assert _error(GOOD.split("[[flights]]")[0]).field == "flights"


def test_key_line_falls_back_to_the_enclosing_table():
    text = "a = 1\n[sitl]\nspeedup = 3\n[[flights]]\nlabel = 'x'\n[[flights]]\nlabel = 'y'\n"
    assert key_line(text, ("sitl", "speedup")) == 3
    assert key_line(text, ("flights", 1, "label")) == 7
    assert key_line(text, ("flights", 1, "z_min")) == 6
    assert key_line(text, ("sitl", "wind")) == 2


def test_unreadable_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioFileError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")


def test_builtin_files_parse_and_registry_lists_them():
    from scenarios.registry import unavailable_builtins
    from scenarios.scenariofile import SampleDataMissing

    names, missing = builtin_scenarios(), unavailable_builtins()
    for path in BUILTIN_DIR.glob("*.toml"):
        try:
            assert load_scenario(path).name in names
        except SampleDataMissing:   # only on a machine without the LiDAR samples
            assert path.stem in missing
    assert {"meadowbrook", "table41", "smoke", "drill-battery", "drill-link", "drill-gps", "drill-wind"} <= set(names)
    assert find_scenario("smoke").flights[0].algorithm == "vwsga+"


def _canopy_scenario(tmp_path, extra: str = "") -> Path:
    from planner.maps.lidar.samples import sample_dir
    folder = sample_dir()
    if folder is None or not (folder / "lidR_MixedConifer.laz").is_file():
        pytest.skip("LiDAR samples not present")
    path = tmp_path / "conifer.toml"
    path.write_text(f'''name = "conifer"
launch = [-2.0, -2.0]
[map]
source = "canopy"
path = "{folder / 'lidR_MixedConifer.laz'}"
{extra}
[[flights]]
label = "lawn30"
algorithm = "lawn30"
camera = "thermal"
z_min = 45
z_max = 60
''')
    return path


def test_a_normalised_cloud_needs_the_scenario_to_give_its_ground(tmp_path):
    from scenarios.mapsource import resolve_map
    s = load_scenario(_canopy_scenario(tmp_path, "ground_amsl = 2000"))
    assert dict(s.map.options) == {"ground_amsl": 2000.0}
    assert resolve_map(s.map).origin.ground_amsl_m == 2000.0
    with pytest.raises(ScenarioFileError, match="map.ground_amsl.*canopy source only"):
        loads_scenario(GOOD.replace("seed = 5", "seed = 5\nground_amsl = 10"), tmp_path / "x.toml")


def test_a_flight_that_cannot_be_planned_fails_the_scenario(tmp_path, capsys):
    from flighttest.cli import main
    code = main(["run", str(_canopy_scenario(tmp_path)), "--out", str(tmp_path / "runs")])
    out = capsys.readouterr()
    assert code == 1
    assert "FAIL" in out.out + out.err and "height-normalised" in out.out + out.err


def test_a_builtin_whose_lidar_sample_is_absent_hides_no_other(monkeypatch, tmp_path):
    """Without the LiDAR samples, operation-pycrown is listed as not available and
    refused by name when run; every other built-in scenario still loads."""
    from scenarios.registry import listing, unavailable_builtins
    from scenarios.scenariofile import SampleDataMissing

    monkeypatch.setenv("FLIGHTTEST_LIDAR_DIR", str(tmp_path / "absent"))
    assert "operation-pycrown" in unavailable_builtins() and "operation-pycrown" not in builtin_scenarios()
    assert find_scenario("smoke").flights[0].algorithm == "vwsga+"
    assert any(line.startswith("operation-pycrown") and "not available here" in line for line in listing())
    with pytest.raises(SampleDataMissing, match=r"operation-pycrown\.toml:\d+: field 'map\.path': lidar:pycrown_CHM\.tif: "
                                                r"the LiDAR sample folder is not there"):
        find_scenario("operation-pycrown")
