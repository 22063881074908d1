"""Issue 24.3: a map from another site is refused (exit 2, naming both places and the
distance) by fly --map, fly-operation --map and show --map; the map a plan was made on,
with its launch point outside the area, is accepted."""
import json

import pytest

from flighttest.cli import main
from planner.maps.mapfile import load_map
from planner.mission.map_fit import map_mismatch
from planner.mission.missionfile import read_mission


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    for name, algorithm, launch in (("vwsga", "vwsga+", "-15,-15"), ("lawn", "lawn70", "0,0")):
        assert main(["plan", "--generate", "montecarlo:3", "--algorithm", algorithm, "--alpha", "46",
                     "--z-min", "25", "--z-max", "40", f"--launch={launch}", "--out", str(d / f"{name}.plan"),
                     "--save-map", str(d / "map.json")]) == 0
    doc = json.loads((d / "map.json").read_text())
    doc["origin"]["lat_deg"] += 15.0   # the same forest, 1,670 km north
    (d / "elsewhere.json").write_text(json.dumps(doc))
    return d


def test_the_plans_own_map_fits(planned):
    proxy = load_map(planned / "map.json")
    for name in ("vwsga", "lawn"):
        assert map_mismatch(read_mission(planned / f"{name}.plan"), proxy) is None


def test_a_map_of_another_site_is_refused_by_name_and_distance(planned):
    why = map_mismatch(read_mission(planned / "vwsga.plan"), load_map(planned / "elsewhere.json"))
    assert why is not None and "home" in why and "km from the map's area" in why


@pytest.mark.parametrize("command", [
    ["fly", "{plan}", "--sitl", "embedded", "--map", "{map}", "--out", "{out}"],
    ["fly-operation", "{plan}", "--map", "{map}", "--out", "{outdir}"],
    ["show", "{plan}", "--map", "{map}", "--save", "{rrd}"],
])
def test_commands_refuse_a_map_that_does_not_hold_the_mission(planned, tmp_path, capsys, command):
    args = [a.format(plan=planned / "vwsga.plan", map=planned / "elsewhere.json", out=tmp_path / "f.mcap",
                     outdir=tmp_path / "op", rrd=tmp_path / "p.rrd") for a in command]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "elsewhere.json" in err and "does not hold the mission" in err and "km" in err
    assert not (tmp_path / "f.mcap").exists() and not (tmp_path / "p.rrd").exists()


def test_fly_says_before_arming_when_the_plan_lands_below_the_reserve(planned):
    """Issue 24.6: plan's battery verdict is repeated by fly before anything starts."""
    import argparse

    from flighttest.commands import FlyInputError, battery_warning

    mission = read_mission(planned / "vwsga.plan")
    args = argparse.Namespace(sitl="embedded", vehicle="mavic2-ea", reserve=0.25)
    assert battery_warning(mission, args) is None              # a small plan lands well above 25 %
    args.reserve = 0.99
    warning = battery_warning(mission, args)
    assert "below the 99% reserve" in warning and "--sorties auto" in warning
    args.sitl = "udpout://127.0.0.1:14580"                     # a real vehicle: its battery is not modelled
    assert battery_warning(mission, args) is None
    with pytest.raises(FlyInputError, match="--reserve"):
        battery_warning(mission, argparse.Namespace(sitl="embedded", vehicle="mavic2-ea", reserve=1.5))


def test_a_generated_plan_brings_its_map_and_targets(tmp_path, capsys):
    """Issue 24.4-5: plan --generate writes the map and targets beside the plan; show
    takes that map by itself; fly takes those targets (said on stderr)."""
    from flighttest.commands import _beside_plan
    from logs.targets import load_targets

    plan = tmp_path / "m.plan"
    assert main(["plan", "--generate", "voronoi:4", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
                 "--z-max", "40", "--out", str(plan)]) == 0
    out = capsys.readouterr().out
    assert f"map {tmp_path / 'm.map.json'}" in out and f"targets {tmp_path / 'm.targets.json'}" in out
    proxy = load_map(tmp_path / "m.map.json")
    assert map_mismatch(read_mission(plan), proxy) is None
    targets = load_targets(tmp_path / "m.targets.json")
    assert [t.occlusion for t in targets] == ["none", "partial", "heavy"]
    from shapely.geometry import Point, Polygon
    area = Polygon(proxy.boundary)
    assert all(area.contains(Point(t.x, t.y)) for t in targets)
    assert _beside_plan(plan, "targets.json", "--targets") == tmp_path / "m.targets.json"
    assert main(["show", str(plan), "--save", str(tmp_path / "p.rrd")]) == 0
    assert "found beside the plan" in capsys.readouterr().err and (tmp_path / "p.rrd").stat().st_size > 1000


def test_a_target_without_its_size_is_said_to_be_missing(planned, tmp_path, capsys):
    (tmp_path / "t.json").write_text('[{"name": "A", "x": 1, "y": 2}]')
    assert main(["fly", str(planned / "vwsga.plan"), "--targets", str(tmp_path / "t.json"),
                 "--out", str(tmp_path / "f.mcap")]) == 2
    assert "('A'): width_m, length_m missing" in capsys.readouterr().err and not (tmp_path / "f.mcap").exists()
    from logs.targets import load_targets
    from logs.errors import LogError
    with pytest.raises(LogError, match="field 'width_m' is missing"):
        load_targets(tmp_path / "t.json")
