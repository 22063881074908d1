"""`flighttest calibrate`: the embedded flight model fitted to real flights, written as a
profile file that the embedded simulator flies."""
import json
from pathlib import Path

import pytest

from flighttest.cli import main
from logs.calibrate import calibrate
from logs.compare import battery_at_landing
from logs.flightlog import read_flight
from logs.metrics import flight_metrics
from planner.vehicle.vehicle import VEHICLES
from planner.vehicle.vehiclefile import VehicleFileError, format_vehicle_file, read_vehicle_file, vehicle_profile

DATA = Path(__file__).parent / "data"
ARDU_LAWN = DATA / "reference" / "ardupilot" / "lawn-meadowbrook.mcap"
PX4_LAND = DATA / "reference" / "px4" / "land-vwsgaplus.mcap"
LOG171 = DATA / "logs" / "arducopter-3.3-log171.bin"


def test_power_fitted_from_a_real_ardupilot_sitl_flight_is_its_airframes():
    """ArduPilot SITL's quad draws its power by SIM_Frame's model, which the
    ardupilot-sitl-quad profile was built from: fitting its flight's V x I gives that
    profile's efficiency and drag area back."""
    fitted = calibrate([read_flight(ARDU_LAWN)], base="ardupilot-sitl-quad")
    base = VEHICLES["ardupilot-sitl-quad"]
    assert fitted.profile.propulsion_efficiency == pytest.approx(base.propulsion_efficiency, rel=0.05)
    assert fitted.profile.drag_area_m2 == pytest.approx(base.drag_area_m2, rel=0.15)
    assert "hover power" in fitted.fit["propulsion_efficiency"]["source"]


def test_an_autopilots_parameters_are_taken_as_they_are(tmp_path, capsys):
    out = tmp_path / "log171.toml"
    assert main(["calibrate", str(LOG171), "--out", str(out)]) == 0
    vf = read_vehicle_file(out)
    params = read_flight(LOG171).parameters
    assert vf.profile.cruise_speed_ms == pytest.approx(params["WPNAV_SPEED"] / 100)
    assert vf.profile.max_accel_ms2 == pytest.approx(params["WPNAV_ACCEL"] / 100)
    assert dict(vf.params)["WP_RADIUS_M"] == pytest.approx(params["WPNAV_RADIUS"] / 100)
    assert vf.base == "ardupilot-sitl-quad" and "WPNAV_SPEED" in capsys.readouterr().out


def test_profile_file_round_trip_and_refusals(tmp_path):
    fitted = calibrate([read_flight(PX4_LAND)])
    path = tmp_path / "p.toml"
    path.write_text(format_vehicle_file(fitted))
    again = read_vehicle_file(path)
    assert again.profile == vehicle_profile(str(path)) and again.base == "px4-sih-quadx"
    assert again.profile.battery_capacity_wh == pytest.approx(fitted.profile.battery_capacity_wh, rel=1e-3)
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "px4-sih-quadx"\n[profile]\nwarp_factor = 9\n')
    with pytest.raises(VehicleFileError, match="warp_factor"):
        read_vehicle_file(bad)
    bad.write_text('base = "nothing"\n')
    with pytest.raises(VehicleFileError, match="base"):
        read_vehicle_file(bad)
    never = DATA / "logs" / "px4-fmuv4pro-never-armed.ulg"
    assert main(["calibrate", str(never), "--out", str(tmp_path / "n.toml")]) == 2


@pytest.mark.slow
def test_fitted_profile_flies_the_flight_it_came_from(tmp_path):
    """Fit on a real PX4 SITL flight, fly its mission again with the fitted profile on
    the embedded simulator: mission time within 5 %, battery at landing within 2 points."""
    profile = tmp_path / "px4.toml"
    assert main(["calibrate", str(PX4_LAND), "--out", str(profile)]) == 0
    out = tmp_path / "again"
    main(["fidelity", str(PX4_LAND), "--embedded", str(profile), "--speedup", "40", "--out", str(out)])
    flown = read_flight(out / "candidate.mcap")
    assert flown.flight["vehicle_profile"].endswith("px4.toml") or "px4" in flown.flight["vehicle_profile"]
    real = read_flight(PX4_LAND)
    assert flight_metrics(flown).mission_time_s == pytest.approx(flight_metrics(real).mission_time_s, rel=0.05)
    assert battery_at_landing(flown) == pytest.approx(battery_at_landing(real), abs=2.0)
    assert json.loads((out / "fidelity.json").read_text())["candidate"]["phases"]
