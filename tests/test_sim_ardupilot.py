"""The embedded simulator's ArduCopter persona (`--autopilot ardupilot`), flown by real
MAVSDK and by the harness's ArduPilot adapter path, plus unit tests of its mode and
parameter mapping and of the WPNAV S-curve it plans."""
from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import time

import numpy as np
import pymap3d
import pytest
from mavsdk.asyncio import Autopilot
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from pymavlink import mavutil

from flighttest.adapter import ARDUCOPTER_GUIDED, set_custom_mode
from flighttest.backends import embedded_boot_params, sitl
from flighttest.flight import fly_mission
from flighttest.recorder import read_recording
from flighttest.sim import Fault, SimConfig, SitlProcess
from flighttest.sim.__main__ import parse_config
from flighttest.sim.arducopter import ArduCopter as ArduCopterModel
from flighttest.sim.arducopter import (
    PARAM_ALIASES, CopterMode, default_params, mode_from_custom, plan_leg, return_altitude,
)
from flighttest.sim.config import VEHICLES, parse_param_file, to_argv
from flighttest.sim.frame import LocalFrame
from flighttest.sim.persona import ARDUPILOT, PX4, PERSONAS
from flighttest.sim.smoothing import plan_move
from planner.constraints import Constraints
from planner.maps.generators import monte_carlo_map
from planner.pipeline import plan_mission
from test_flight import HOME, ORIGIN, assert_flown_as_planned, square_mission
from test_sim_mavsdk import GUARD_S, Recorder, free_udp_port, until_disarmed, vehicle, wait_healthy

SPEEDUP = 30.0
PROFILE = "ardupilot-sitl-quad"


def copter(**kwargs) -> SimConfig:
    kwargs.setdefault("params", embedded_boot_params("ardupilot"))
    return SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2], port=free_udp_port(),
                     speedup=SPEEDUP, vehicle=PROFILE, autopilot="ardupilot", **kwargs)


# ----------------------------------------------------------------------- unit tests

def test_copter_mode_numbers_are_arducopters():
    expected = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}
    assert {name: CopterMode[name].custom_mode for name in expected} == expected
    assert mode_from_custom(4) is CopterMode.GUIDED and mode_from_custom(8) is None
    assert ARDUCOPTER_GUIDED == CopterMode.GUIDED.value   # the harness's number for GUIDED
    assert ARDUPILOT.mode_for_command(17, 0) is CopterMode.BRAKE
    assert ARDUPILOT.custom_mode_name(9) == "LAND" and PX4.custom_mode_name((4 << 16) | (4 << 24)) == "MISSION"


def test_personas_say_what_differs():
    assert (ARDUPILOT.mav_autopilot, PX4.mav_autopilot) == (mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                            mavutil.mavlink.MAV_AUTOPILOT_PX4)
    assert ARDUPILOT.home_is_item0 and not PX4.home_is_item0
    assert PX4.streams_from_boot and not ARDUPILOT.streams_from_boot
    assert PX4.params_bytewise and not ARDUPILOT.params_bytewise
    assert set(PERSONAS) == {"px4", "ardupilot"}


def test_parameters_are_those_of_the_real_sitl():
    params = default_params(VEHICLES[PROFILE], "4.7-dev")
    values = {name: p.value for name, p in params.items()}
    # ArduCopter V4.7.0-dev (Feb 2026) SITL defaults after copter.parm.
    assert values["WPNAV_SPEED"] == 1000 and values["WPNAV_ACCEL"] == 250 and values["WPNAV_JERK"] == 1
    assert values["WPNAV_SPEED_UP"] == 250 and values["WPNAV_SPEED_DN"] == 150 and values["WPNAV_RADIUS"] == 100
    assert values["RTL_ALT_M"] == 15 and values["RTL_LOIT_TIME"] == 5000 and values["LAND_SPD_MS"] == 0.5
    assert values["LAND_ALT_LOW_M"] == 10 and values["DISARM_DELAY"] == 10
    assert all(values[f"{prefix}{group}"] == 0 for prefix in ("MAV1_", "SR0_") for group in ("POSITION", "EXTRA1"))
    assert params["RTL_LOIT_TIME"].is_int and not params["WPNAV_SPEED"].is_int
    assert PARAM_ALIASES["WP_RADIUS_M"] == ("WPNAV_RADIUS", 100.0)


def test_the_46_table_is_the_real_sitls_full_list_and_the_model_reads_the_same_values():
    """The default table (4.6) is a real V4.6.2 SITL's own dump, every name and value but
    what the harness's boot file (read with it) set, which that file sets again at boot; the
    4.7 names the model reads answer 4.6's in 4.7's units, so with the boot file both
    versions fly alike."""
    from pathlib import Path

    from planner.vehicle.paramfile import read_params

    real = read_params(Path(__file__).parent / "data" / "reference" / "ardupilot-4.6" / "autopilot.params")
    table = default_params(VEHICLES[PROFILE])
    assert len(table) == len(real) == 1397 and set(table) == set(real)
    boot = embedded_boot_params("ardupilot")
    differ = {n for n, p in real.items() if (table[n].value, table[n].is_int) != (p.value, p.is_int)}
    assert differ and differ <= {n for n, _ in boot} and table["SR0_POSITION"].value == 0
    # each with the MAV_PARAM_TYPE that SITL reported: AP_Int8 / AP_Int16 are INT8 / INT16
    assert {n: p.mav_type for n, p in table.items()} == {n: p.mav_type for n, p in real.items()}
    assert (table["ACRO_TRAINER"].mav_type, table["SR0_POSITION"].mav_type) == (2, 4)
    booted = dict(table, **{n: dataclasses.replace(table[n], value=v) for n, v in boot if n in table})
    assert all(booted[n].value == p.value for n, p in real.items())
    v46 = ArduCopterModel(copter(params=boot, firmware="4.6"))
    v47 = ArduCopterModel(copter(params=boot, firmware="4.7-dev"))
    assert v46.firmware_version == ((4, 6, 2), 255) and v47.firmware_version == ((4, 7, 0), 0)
    import re

    import flighttest.sim.arducopter as model
    read = set(re.findall(r'\bp(?:aram)?\("([A-Z0-9_]+)"\)', Path(model.__file__).read_text()))
    read |= {f"{prefix}{group}" for prefix in ("MAV1_", "SR0_") for group in model.STREAM_GROUPS}
    assert len(read) > 50 and "RTL_ALT_M" in read and "PSC_D_ACC_I" in read
    assert {n: v46.param(n) for n in read} == {n: v47.param(n) for n in read}
    assert v46.param("RTL_ALT_M") == 15.0 and v46.get_param("RTL_ALT_M") == 15.0 and v46.param("RTL_ALT") == 1500
    assert v46.set_param("LAND_SPD_MS", 0.6) == "LAND_SPEED" and v46.param("LAND_SPEED") == pytest.approx(60.0)


def test_autopilot_option_and_boot_parameters_round_trip():
    config = SimConfig(autopilot="ardupilot", vehicle=PROFILE, params=(("MAV1_POSITION", 10.0), ("WP_RADIUS_M", 0.5)))
    assert parse_config(to_argv(config)) == config
    assert parse_config([]).autopilot == "px4"
    assert dict(parse_param_file("# c\nMAV1_POSITION 10\nSR0_EXTRA1,4  # x\n")) == {"MAV1_POSITION": 10.0,
                                                                                    "SR0_EXTRA1": 4.0}
    assert dict(embedded_boot_params("ardupilot"))["MAV1_POSITION"] == 10.0
    assert embedded_boot_params("px4") == ()
    with pytest.raises(ValueError, match="autopilot"):
        SimConfig(autopilot="inav")


def test_s_curve_move_is_rest_to_rest_within_its_limits():
    for length in (0.5, 3.0, 12.0, 150.0):
        move = plan_move(length, 5.0, 2.5, 1.0, snap=5.24)
        times = np.linspace(0.0, move.duration, 2000)
        states = np.array([move.at(t) for t in times])
        assert states[-1, 0] == pytest.approx(length, abs=1e-6)
        assert abs(states[-1, 1]) < 1e-6 and np.all(np.diff(states[:, 0]) >= -1e-9)
        assert states[:, 1].max() <= 5.0 + 1e-6 and np.abs(states[:, 2]).max() <= 2.5 + 1e-6
        assert move.time_accel_end <= move.time_decel_start + 1e-9
    # Jerk 1 m/s^3 (WPNAV_JERK) is what makes a short leg slow: 10 m take about 7 s.
    assert 6.8 < plan_move(10.0, 5.0, 2.5, 1.0, snap=5.24).duration < 7.4


def test_leg_limits_scale_onto_its_direction():
    up = plan_leg((0, 0, 0), (0, 0, 20), speed_xy=5, speed_up=2.5, speed_down=1.5, accel_xy=2.5, accel_z=1, jerk=1)
    assert up.max_speed == pytest.approx(2.5)
    slant = plan_leg((0, 0, 0), (30, 0, -30), speed_xy=5, speed_up=2.5, speed_down=1.5, accel_xy=2.5,
                     accel_z=1, jerk=1)
    assert slant.max_speed == pytest.approx(1.5 * math.sqrt(2))   # the descent limits it


def test_return_altitude_as_arducopter_picks_it():
    rtl = dict(rtl_alt=15.0, climb_min=0.0, cone_slope=3.0)
    assert return_altitude(5.0, 0.0, 100.0, **rtl) == 15.0     # climbs to RTL_ALT_M
    assert return_altitude(40.0, 0.0, 100.0, **rtl) == 40.0    # never descends to it
    assert return_altitude(5.0, 0.0, 3.0, **rtl) == 9.0        # the cone near home
    assert return_altitude(5.0, 0.0, 100.0, **{**rtl, "climb_min": 20.0}) == 25.0


def _texts(copter_ap) -> list[str]:
    return [e.text for e in copter_ap.events if e.kind == "text"]


def test_arming_checks_as_a_real_sitl_words_them():
    from flighttest.sim.arducopter import ArduCopter
    from flighttest.sim.vehicle import MAV_RESULT_ACCEPTED, MAV_RESULT_FAILED, MissionItem as Item

    ap = ArduCopter(copter())
    assert ap.command_set_mode(CopterMode.AUTO) == MAV_RESULT_ACCEPTED     # AUTO on the ground, no mission
    assert ap.command_arm(True) == MAV_RESULT_FAILED and _texts(ap)[-1] == "Arm: Mode requires mission"
    ap.set_mission((Item(0, 0, 16, 1, 1, 0, 0, 0, 0, 0, 0, 0.0), Item(1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, 10.0)))
    assert ap.command_set_mode(CopterMode.AUTO) == MAV_RESULT_ACCEPTED
    assert ap.command_arm(True) == MAV_RESULT_FAILED
    assert _texts(ap)[-3:] == ["Flight plan received", "Mission: 1 Takeoff", "Arm: Auto mode not armable"]
    no_gps = ArduCopter(copter(faults=(Fault("gps_loss", at_s=0.0),)))
    no_gps.mode = CopterMode.GUIDED
    assert no_gps.command_arm(True) == MAV_RESULT_FAILED and _texts(no_gps)[-1] == "Arm: GPS 1: Bad fix"
    no_gps.mode = CopterMode.STABILIZE                                     # needs no position
    assert no_gps.command_arm(True) == MAV_RESULT_ACCEPTED and _texts(no_gps)[-1] == "Arming motors"


# ------------------------------------------------------------------ MAVLink / MAVSDK

def _messages(link, seconds: float) -> dict[str, int]:
    seen: dict[str, int] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        link.mav.heartbeat_send(6, 8, 0, 0, 0)
        message = link.recv_match(blocking=True, timeout=0.05)
        while message is not None:
            seen[message.get_type()] = seen.get(message.get_type(), 0) + 1
            message = link.recv_match(blocking=False)
    return seen


def test_streams_are_off_until_requested():
    cfg = copter(params=())     # no stream-rate parameters: ArduCopter's own defaults
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cfg.port}", source_system=255)
    try:
        with SitlProcess(cfg):
            heartbeat = link.wait_heartbeat(timeout=5)
            assert heartbeat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert heartbeat.custom_mode == CopterMode.STABILIZE.value
            quiet = _messages(link, 0.5)
            assert "GLOBAL_POSITION_INT" not in quiet and "SYS_STATUS" not in quiet
            link.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                       mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5, 0, 0, 0, 0, 0)
            link.mav.request_data_stream_send(1, 1, mavutil.mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
            asked = _messages(link, 0.5)
            assert asked.get("GLOBAL_POSITION_INT", 0) > 5 and asked.get("SYS_STATUS", 0) >= 1
            assert "ATTITUDE" not in asked
    finally:
        link.close()


def _param_value(link, name: str, timeout: float = 5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None and m.param_id == name:
            return m
    raise AssertionError(f"no PARAM_VALUE of {name}")


def test_parameters_answer_with_their_own_types_and_set_as_ardupilot_casts():
    """PARAM_VALUE carries each parameter's own MAV_PARAM_TYPE (INT8 / INT16 / INT32 /
    REAL32, as a real SITL lists them); a PARAM_SET is taken whatever its param_type says
    and cast into the parameter's type as AP_Param::set_float does (0.01 away from zero,
    truncated, clamped to the type's range), the echo in the parameter's type."""
    cfg = copter()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cfg.port}", source_system=255)
    m = mavutil.mavlink
    try:
        with SitlProcess(cfg):
            link.wait_heartbeat(timeout=5)
            link.mav.heartbeat_send(6, 8, 0, 0, 0)
            kinds = {}
            for name in ("ACRO_TRAINER", "SR0_POSITION", "RTL_LOIT_TIME", "WPNAV_SPEED"):
                link.mav.param_request_read_send(1, 1, name.encode(), -1)
                kinds[name] = _param_value(link, name).param_type
            assert kinds == {"ACRO_TRAINER": m.MAV_PARAM_TYPE_INT8, "SR0_POSITION": m.MAV_PARAM_TYPE_INT16,
                             "RTL_LOIT_TIME": m.MAV_PARAM_TYPE_INT32, "WPNAV_SPEED": m.MAV_PARAM_TYPE_REAL32}
            link.mav.param_set_send(1, 1, b"ACRO_TRAINER", 0.996, m.MAV_PARAM_TYPE_REAL32)   # 0.996 + 0.01 -> 1
            echo = _param_value(link, "ACRO_TRAINER")
            assert (echo.param_value, echo.param_type) == (1.0, m.MAV_PARAM_TYPE_INT8)
            link.mav.param_set_send(1, 1, b"DISARM_DELAY", 300.0, m.MAV_PARAM_TYPE_INT32)     # INT8: at most 127
            echo = _param_value(link, "DISARM_DELAY")
            assert (echo.param_value, echo.param_type) == (127.0, m.MAV_PARAM_TYPE_INT8)
            link.mav.param_set_send(1, 1, b"SR0_POSITION", -2.5, m.MAV_PARAM_TYPE_REAL32)     # toward zero
            assert _param_value(link, "SR0_POSITION").param_value == -2.0
    finally:
        link.close()


async def test_mavsdk_sees_arducopter_with_its_parameters_and_home_as_item_0():
    frame = LocalFrame(*HOME)
    async with vehicle(copter()) as (_, drone):
        assert await drone.autopilot_type() == Autopilot.ARDUPILOT
        telemetry, params, mission = TelemetryAsync(drone), ParamAsync(drone), MissionRawAsync(drone)
        await asyncio.wait_for(wait_healthy(telemetry), GUARD_S)
        assert await telemetry.flight_mode() == FlightMode.STABILIZED
        await params.set_param_float("WP_RADIUS_M", 2.0)          # the renamed parameter...
        assert await params.get_param_float("WPNAV_RADIUS") == pytest.approx(200.0)   # ...is this one
        await params.set_param_int("RTL_LOIT_TIME", 1000)
        assert await params.get_param_int("RTL_LOIT_TIME") == 1000
        await params.set_param_int("DISARM_DELAY", 5)              # an INT8 on the wire
        assert await params.get_param_int("DISARM_DELAY") == 5
        lat, lon, amsl = frame.to_geodetic(20.0, 30.0, 25.0)
        items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, 0, 0, 0.0, 0),   # home, rewritten by the vehicle
                 MissionItem(1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, 10.0, 0),
                 MissionItem(2, 0, 16, 0, 1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), amsl, 0)]
        await mission.upload_mission(items)
        downloaded = await mission.download_mission()
        assert len(downloaded) == 3 and downloaded[2].command == 16
        home = downloaded[0]
        assert (home.x, home.y) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7))
        assert home.z == pytest.approx(HOME[2], abs=0.01)


async def test_arming_refused_in_auto_names_the_reason():
    async with vehicle(copter()) as (_, drone):
        telemetry, action, mission = TelemetryAsync(drone), ActionAsync(drone), MissionRawAsync(drone)
        await asyncio.wait_for(wait_healthy(telemetry), GUARD_S)
        await mission.upload_mission([MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, 0, 0, 0.0, 0),
                                      MissionItem(1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, 10.0, 0)])
        await set_custom_mode(drone, "AUTO", CopterMode.AUTO.value)
        async with Recorder(telemetry) as rec:
            with pytest.raises(ActionError):
                await action.arm()
            await asyncio.sleep(0.3)
        # As a real 4.7 SITL words it; MAVSDK's arm() first asks an AUTO vehicle to HOLD,
        # which ArduCopter flies as BRAKE: refused too.
        assert {"Arm: Auto mode not armable", "Arm: Brake mode not armable"} & set(rec.texts), rec.texts
        assert not await telemetry.armed()


@pytest.mark.parametrize("ending", ["rtl", "land"])
async def test_guided_takeoff_then_rtl_or_land_ends_landed_and_disarmed(ending):
    frame = LocalFrame(*HOME)
    async with vehicle(copter()) as (_, drone):
        telemetry, action, params = TelemetryAsync(drone), ActionAsync(drone), ParamAsync(drone)
        await asyncio.wait_for(wait_healthy(telemetry), GUARD_S)
        await params.set_param_int("RTL_LOIT_TIME", 1000)
        await action.set_takeoff_altitude(12.0)
        async with Recorder(telemetry) as rec:
            await set_custom_mode(drone, "GUIDED", ARDUCOPTER_GUIDED)
            await action.arm()
            await action.takeoff()

            async def until_up():
                async for p in telemetry.subscribe_position():
                    if p.relative_altitude_m > 11.5:
                        return
            await asyncio.wait_for(until_up(), GUARD_S)
            lat, lon, amsl = frame.to_geodetic(25.0, 10.0, 20.0)
            await action.goto_location(lat, lon, amsl, 0.0)

            async def until_there():
                async for p in telemetry.subscribe_position():
                    e, n, u = frame.to_local(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)
                    if math.dist((e, n, u), (25.0, 10.0, 20.0)) < 1.0:
                        return
            await asyncio.wait_for(until_there(), GUARD_S)
            await (action.return_to_launch() if ending == "rtl" else action.land())
            await asyncio.wait_for(until_disarmed(telemetry), GUARD_S)
            await asyncio.sleep(0.2)
            last = await telemetry.position()
        assert not await telemetry.in_air()
        e, n, u = frame.to_local(last.latitude_deg, last.longitude_deg, last.absolute_altitude_m)
        if ending == "rtl":
            assert FlightMode.RETURN_TO_LAUNCH in rec.modes and math.hypot(e, n) < 1.0
        else:
            assert FlightMode.LAND in rec.modes and math.hypot(e - 25.0, n - 10.0) < 1.0
        assert abs(u) < 0.2
        assert "Arming motors" in rec.texts and "Disarming motors" in rec.texts


# ------------------------------------------------------------ the harness's ArduPilot path

async def test_harness_flies_a_planner_mission_the_ardupilot_way(tmp_path):
    planned = plan_mission(monte_carlo_map(3), Constraints(alpha_deg=46.0, z_min=30.0, z_max=60.0), "vwsga+")
    mission = planned.mission
    out = tmp_path / "ap.mcap"
    home = (mission.launch_lat_deg, mission.launch_lon_deg, mission.launch_amsl_m)
    seen = []
    async with sitl("embedded", home=home, speedup=SPEEDUP, vehicle=PROFILE, autopilot="ardupilot") as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP, progress=seen.append,
                                   process_exit=url.process_exit)
    assert result.status == "completed", result.reason
    assert (result.waypoints_reached, result.waypoints_total, result.autopilot) == (mission.n, mission.n, "ardupilot")
    assert_flown_as_planned(mission, out, autopilot="ardupilot")
    recording = read_recording(out)
    uploaded = next(e for e in recording.topic("/flight/event") if e["event"] == "uploaded")
    assert uploaded["detail"].startswith("set WP_RADIUS_M = ")          # the waypoint radius parameter
    modes = [m["mode"] for m in recording.topic("/vehicle/flight_mode")]
    assert modes.index("OFFBOARD") < modes.index("MISSION")            # GUIDED takeoff, then AUTO
    assert "RETURN_TO_LAUNCH" not in modes                             # the RTL item runs inside AUTO
    progress = recording.topic("/mission/progress")
    assert progress[-1]["total"] == mission.n + 4                      # home, takeoff, speed, ..., RTL
    assert min(p["current"] for p in progress if p["current"] > 0) == 1   # from item 1: item 0 is home
    texts = [t["message"] for t in recording.topic("/vehicle/status_text")]
    assert "Flight plan received" in texts and "Disarming motors" in texts
    assert any(t.startswith("Reached command #") for t in texts)
    assert {"GUIDED", "AUTO"} <= {e.mode for e in seen}                # the adapter's names


async def test_harness_mission_ending_in_land(tmp_path):
    mission = dataclasses.replace(square_mission(), end="land")
    out = tmp_path / "land.mcap"
    async with sitl("embedded", home=HOME, speedup=SPEEDUP, vehicle=PROFILE, autopilot="ardupilot") as url:
        result = await fly_mission(mission, url=url, out=out, speedup=SPEEDUP)
    assert result.status == "completed", result.reason
    recording = read_recording(out)
    last_fix = recording.topic("/vehicle/global_position")[-1]
    wp = mission.waypoints[-1]
    e, n, _ = pymap3d.geodetic2enu(last_fix["lat_deg"], last_fix["lon_deg"], 0.0, wp.lat_deg, wp.lon_deg, 0.0)
    assert math.hypot(e, n) < 1.0 and last_fix["alt_rel_m"] < 0.3
    final = recording.topic("/vehicle/state")[-1]
    assert (final["armed"], final["landed_state"]) == (False, "ON_GROUND")
    assert "LANDING" in {s["landed_state"] for s in recording.topic("/vehicle/state")}


async def test_harness_reports_the_arming_refusal(tmp_path):
    async with sitl("embedded", home=HOME, speedup=SPEEDUP, vehicle=PROFILE, autopilot="ardupilot",
                    faults=(Fault("battery_low", at_s=0.0, value=3.0),)) as url:
        result = await fly_mission(square_mission(), url=url, out=tmp_path / "r.mcap", speedup=SPEEDUP)
    assert result.status == "failed"
    assert "Arm: Battery 1 low voltage failsafe" in result.reason, result.reason


# ------------------------------------------------------------------------- plumbing

def test_scenario_file_picks_the_persona(tmp_path):
    from scenarios.scenariofile import ScenarioFileError, loads_scenario
    from test_scenario_file import GOOD

    text = GOOD.replace("speedup = 45", 'speedup = 45\nautopilot = "ardupilot"\nvehicle = "ardupilot-sitl-quad"')
    assert loads_scenario(text, tmp_path / "ap.toml").sitl.autopilot == "ardupilot"
    assert loads_scenario(GOOD, tmp_path / "px4.toml").sitl.autopilot == "px4"
    with pytest.raises(ScenarioFileError, match="sitl.autopilot"):
        loads_scenario(text.replace('"ardupilot"', '"inav"', 1), tmp_path / "bad.toml")


def test_fly_command_flies_the_arducopter_persona(tmp_path):
    from flighttest.cli import main
    from planner.mission.missionfile import write_plan

    plan, out = tmp_path / "square.plan", tmp_path / "square.mcap"
    write_plan(square_mission(), plan)
    assert main(["fly", str(plan), "--autopilot", "ardupilot", "--vehicle", PROFILE, "--speedup", "40",
                 "--out", str(out)]) == 0
    flight = read_recording(out).metadata["flight"]
    assert (flight["autopilot"], flight["vehicle_profile"]) == ("ardupilot", PROFILE)
