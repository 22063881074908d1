"""The autopilot's parameters: the embedded personas' tables (PX4's from its source), the
MAVLink parameter protocol as MAVSDK's param plugin and pymavlink see it, the full set in
every recording, and `fly --params`."""
from __future__ import annotations

import asyncio
import socket
import struct
import time
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.param import ParamAsync
from pymavlink import mavutil

from flighttest.cli import main
from flighttest.param_sync import ATTACHMENT
from flighttest.recorder import read_recording
from flighttest.sim import SimConfig, SitlProcess
from flighttest.sim.params import PX4_TABLES, default_params, px4_source
from planner.vehicle.paramfile import (ParamFileError, ParamValue, checked_request, format_qgc_params, read_param_lines,
                                       read_params)
from planner.vehicle.vehicle import VEHICLES

HOME = (47.5172, -121.8062, 126.9)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sim_config(**kwargs) -> SimConfig:
    return SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2],
                     port=free_udp_port(), speedup=20.0, **kwargs)


def test_px4_tables_are_pX4s_run_time_values_per_version():
    sih = VEHICLES["px4-sih-quadx"]
    v116, main_ = default_params(sih, "v1.16"), default_params(sih, "main")
    for table in (v116, main_):
        assert len(table) >= 300
        assert table["RTL_RETURN_ALT"].value == 30.0 and table["RTL_DESCEND_ALT"].value == 10.0
        assert table["SYS_AUTOSTART"] == ParamValue(10040.0, True)
        assert table["CA_ROTOR_COUNT"].value == 4     # the SIH airframe file's
        assert table["MPC_XY_CRUISE"] == ParamValue(5.0, False)
    # rc.mc_defaults' NAV_ACC_RAD 2 is in v1.16 and gone on main (PX4 #27738, June 2026).
    assert v116["NAV_ACC_RAD"].value == 2.0 and main_["NAV_ACC_RAD"].value == 10.0
    for version in PX4_TABLES:
        line = px4_source(version)
        assert "rc.mc_defaults" in line and "10040_sihsim_quadx" in line and "commit" in line
    # Another PX4 profile keeps the table and its own limits.
    mavic = default_params(VEHICLES["mavic2-ea"])
    assert mavic["MPC_Z_VEL_MAX_UP"].value == VEHICLES["mavic2-ea"].max_climb_ms
    assert mavic["SYS_AUTOSTART"].value == VEHICLES["mavic2-ea"].px4_autostart


def test_param_files_read_write_and_refuse_bad_lines(tmp_path):
    params = {"NAV_ACC_RAD": ParamValue(2.0), "SYS_AUTOSTART": ParamValue(10040.0, True)}
    text = format_qgc_params(params, header=["made here"])
    assert text.startswith("# made here\n")
    assert "1\t1\tNAV_ACC_RAD\t2.0\t9" in text and "1\t1\tSYS_AUTOSTART\t10040\t6" in text
    assert read_params(text) == params
    parm = tmp_path / "a.parm"
    parm.write_text("# ArduPilot\nWPNAV_SPEED 500\nRTL_ALT_M,20.5\n")
    assert read_params(parm) == {"WPNAV_SPEED": ParamValue(500.0, True), "RTL_ALT_M": ParamValue(20.5)}
    with pytest.raises(ParamFileError, match="line 2"):
        read_params("A 1\nB two\n")
    known = {"NAV_ACC_RAD": ParamValue(2.0), "COM_RC_IN_MODE": ParamValue(4.0, True)}
    ranges = {"NAV_ACC_RAD": (0.05, 200.0)}
    wanted, skipped = checked_request(read_param_lines("NAV_ACC_RAD 3\nFOO 1\n"), known, where="f",
                                      ranges=ranges, ignore_unknown=True)
    assert wanted == {"NAV_ACC_RAD": ParamValue(3.0)} and skipped == ["FOO"]
    # another version's dump: a name typed otherwise is skipped too, and says so
    wanted, skipped = checked_request(read_param_lines("1\t1\tNAV_ACC_RAD\t3\t6\n1\t1\tCOM_RC_IN_MODE\t4\t6\n"),
                                      known, where="f", ignore_unknown=True)
    assert wanted == {"COM_RC_IN_MODE": ParamValue(4.0, True)} and skipped == ["NAV_ACC_RAD (INT32, here REAL32)"]
    for text, match in (("FOO 1", "line 1: FOO is not a parameter"), ("COM_RC_IN_MODE 1.5", "integer"),
                        ("1\t1\tNAV_ACC_RAD\t3\t6", "float"), ("\nNAV_ACC_RAD 500", "line 2.*range")):
        with pytest.raises(ParamFileError, match=match):
            checked_request(read_param_lines(text), known, where="f", ranges=ranges)


async def test_mavsdk_param_plugin_sees_and_changes_the_full_px4_list():
    cfg = sim_config(vehicle="px4-sih-quadx")
    async with SitlProcess(cfg) as sitl:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(sitl.url)
            drone = await sdk.first_autopilot(timeout_s=10.0)
            param = ParamAsync(drone)
            every = await asyncio.wait_for(param.get_all_params(), 60.0)
            ints = {p.name: p.value for p in every.int_params}
            floats = {p.name: p.value for p in every.float_params}
            assert len(ints) + len(floats) == len(default_params(VEHICLES["px4-sih-quadx"]))
            assert floats["NAV_ACC_RAD"] == pytest.approx(2.0) and ints["SYS_AUTOSTART"] == 10040
            await param.set_param_int("COM_LOW_BAT_ACT", 2)    # INT32, bytewise on the wire
            assert await param.get_param_int("COM_LOW_BAT_ACT") == 2
            await param.set_param_float("RTL_RETURN_ALT", 42.5)
            assert await param.get_param_float("RTL_RETURN_ALT") == pytest.approx(42.5)


# ArduCopter's DISARM_DELAY is an AP_Int8: INT8 on the wire, as a real SITL lists it.
@pytest.mark.parametrize("autopilot, int_name, bytewise, int_type", [
    ("px4", "SYS_AUTOSTART", True, mavutil.mavlink.MAV_PARAM_TYPE_INT32),
    ("ardupilot", "DISARM_DELAY", False, mavutil.mavlink.MAV_PARAM_TYPE_INT8)])
def test_pymavlink_list_indices_types_and_set_echo(autopilot, int_name, bytewise, int_type):
    cfg = sim_config(vehicle="px4-sih-quadx" if autopilot == "px4" else "ardupilot-sitl-quad",
                     autopilot=autopilot)
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cfg.port}", source_system=255, dialect="common")
    try:
        with SitlProcess(cfg):
            link.wait_heartbeat(timeout=5)
            link.mav.param_request_list_send(cfg.system_id, 1)
            seen, count, deadline = {}, None, time.monotonic() + 20.0
            while (count is None or len(seen) < count) and time.monotonic() < deadline:
                m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
                if m is not None:
                    count = m.param_count
                    seen[m.param_index] = m
            assert count is not None and sorted(seen) == list(range(count)), "every index once"
            by_name = {m.param_id: m for m in seen.values()}
            m = by_name[int_name]
            assert m.param_type == int_type
            wire = struct.unpack("<i", struct.pack("<f", m.param_value))[0] if bytewise else m.param_value
            expected = {"SYS_AUTOSTART": 10040, "DISARM_DELAY": 10}[int_name]
            assert wire == expected
            # PARAM_SET: echoed as PARAM_VALUE with the new value, its index and count.
            new = expected + 1
            value = struct.unpack("<f", struct.pack("<i", new))[0] if bytewise else float(new)
            link.mav.param_set_send(cfg.system_id, 1, int_name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
            echo = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=5.0)
            while echo is not None and echo.param_id != int_name:
                echo = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=5.0)
            assert echo is not None and echo.param_index == m.param_index and echo.param_count == count
            got = struct.unpack("<i", struct.pack("<f", echo.param_value))[0] if bytewise else echo.param_value
            assert got == new
            # PARAM_REQUEST_READ by index.
            link.mav.param_request_read_send(cfg.system_id, 1, b"", m.param_index)
            read = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=5.0)
            assert read is not None and read.param_id == int_name
    finally:
        link.close()


def _recorded_params(path):
    recording = read_recording(path)
    return read_params(recording.attachments[ATTACHMENT].decode()), recording.metadata["params"], recording


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    """A short planner mission (29 waypoints, ends in LAND): a reference's attachment."""
    out = tmp_path_factory.mktemp("plan") / "land.plan"
    ref = read_recording(Path(__file__).parent / "data" / "reference" / "px4" / "land-vwsgaplus.mcap")
    out.write_bytes(ref.attachments["mission.plan"])
    return out


def test_recording_holds_the_full_parameter_set_and_fly_params_changes_it(plan, tmp_path, capsys):
    plain = tmp_path / "plain.mcap"
    assert main(["fly", str(plan), "--vehicle", "px4-sih-quadx", "--speedup", "40", "--out", str(plain)]) == 0
    params, meta, _ = _recorded_params(plain)
    assert len(params) >= 300 and meta["count"] == str(len(params))
    assert meta["source"] == "mavlink" and meta["autopilot"] == "px4" and meta["version"] == "1.16.0"
    assert (params["NAV_ACC_RAD"].value, params["RTL_DESCEND_ALT"].value, params["RTL_RETURN_ALT"].value) \
        == (2.0, 10.0, 30.0)
    given = tmp_path / "given.params"
    given.write_text("# mine\n1\t1\tNAV_ACC_RAD\t4.0\t9\n1\t1\tRTL_RETURN_ALT\t35.0\t9\n")
    changed = tmp_path / "changed.mcap"
    assert main(["fly", str(plan), "--vehicle", "px4-sih-quadx", "--speedup", "40", "--params", str(given),
                 "--out", str(changed)]) == 0
    params, _, recording = _recorded_params(changed)
    assert params["NAV_ACC_RAD"].value == 4.0 and params["RTL_RETURN_ALT"].value == 35.0
    events = [e["detail"] for e in recording.topic("/flight/event") if e["event"] == "parameters"]
    assert events and "2 given, 2 changed" in events[0]
    # report lists what differs between the two flights, and only that.
    assert main(["report", str(plain), str(changed), "--out", str(tmp_path / "report")]) == 0
    table = (tmp_path / "report" / "parameters.txt").read_text()
    assert "parameters that differ (2)" in table
    rows = {line.split()[0]: line.split()[1:] for line in table.splitlines()[2:]}
    assert rows == {"NAV_ACC_RAD": ["2", "4"], "RTL_RETURN_ALT": ["30", "35"]}
    # Extract writes the set out as it was recorded.
    out_dir = tmp_path / "extract"
    assert main(["extract", str(changed), "--out", str(out_dir)]) == 0
    assert read_params(out_dir / ATTACHMENT)["NAV_ACC_RAD"].value == 4.0


def test_fly_params_refuses_bad_input_before_anything_flies(plan, tmp_path, capsys):
    cases = {"unknown.parm": ("NAV_ACC_RAD 3\nNO_SUCH_PARAM 1\n", "line 2: NO_SUCH_PARAM"),
             "range.parm": ("NAV_ACC_RAD 900\n", "line 1: NAV_ACC_RAD = 900 is outside"),
             "type.params": ("1\t1\tSYS_AUTOSTART\t4001.5\t9\n", "line 1: SYS_AUTOSTART is an integer")}
    for name, (text, message) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        out = tmp_path / f"{name}.mcap"
        code = main(["fly", str(plan), "--vehicle", "px4-sih-quadx", "--speedup", "40", "--params", str(path),
                     "--out", str(out)])
        assert code == 2, name
        assert message in capsys.readouterr().err
        assert not out.exists()
    skipped = tmp_path / "skipped.mcap"
    assert main(["fly", str(plan), "--vehicle", "px4-sih-quadx", "--speedup", "40",
                 "--params", str(tmp_path / "unknown.parm"), "--params-ignore-unknown", "--out", str(skipped)]) == 0
    params, _, recording = _recorded_params(skipped)
    assert params["NAV_ACC_RAD"].value == 3.0
    assert any("1 unknown skipped (NO_SUCH_PARAM)" in e["detail"] for e in recording.topic("/flight/event"))


def test_fly_params_by_url_checks_the_vehicles_own_list(plan, tmp_path, capsys):
    cfg = SimConfig(home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_amsl_m=HOME[2], port=0,
                    speedup=40.0, vehicle="px4-sih-quadx")
    bad = tmp_path / "bad.parm"
    bad.write_text("RTL_RETURN_ALT 33\nNOT_ON_THIS_ONE 2\n")
    with SitlProcess(cfg) as sitl:
        code = main(["fly", str(plan), "--sitl", sitl.url, "--speedup", "40", "--params", str(bad),
                     "--out", str(tmp_path / "bad.mcap")])
        assert code == 2
        assert "line 2: NOT_ON_THIS_ONE" in capsys.readouterr().err
        recording = read_recording(tmp_path / "bad.mcap")
        assert recording.metadata["outcome"]["status"] == "failed"
        assert not recording.topic("/flight/event") or all(e["event"] != "armed" for e in recording.topic("/flight/event"))


def test_a_scenario_flight_names_a_parameter_file(tmp_path):
    from scenarios.scenariofile import ScenarioFileError, loads_scenario

    text = ('name = "p"\n[map]\nsource = "montecarlo"\nseed = 1\n[[flights]]\nlabel = "a"\n'
            'algorithm = "vwsga+"\nparams = "vehicle.params"\n')
    (tmp_path / "vehicle.params").write_text("1\t1\tNAV_ACC_RAD\t4.0\t9\n")
    flight, = loads_scenario(text, tmp_path / "p.toml").flights
    assert flight.params_file == str((tmp_path / "vehicle.params").resolve())
    (tmp_path / "vehicle.params").write_text("NAV_ACC_RAD four\n")
    with pytest.raises(ScenarioFileError, match="line 1: NAV_ACC_RAD = 'four'") as err:
        loads_scenario(text, tmp_path / "p.toml")
    assert err.value.field == "flights[0].params"
    with pytest.raises(ScenarioFileError, match="no such file"):
        loads_scenario(text.replace("vehicle.params", "missing.parm"), tmp_path / "p.toml")


def test_the_v116_table_is_what_a_real_v116_sitl_reports():
    """The embedded px4-sih-quadx's v1.16 table against the full dump of a real PX4 v1.16.0
    SIH SITL (tests/data/reference/px4-v1.16/autopilot.params): every name the real one
    lists is in it but the board-generated outputs, and the values differ only where
    rcS sets them at first boot or from a variable, where EKF2 learns them, or where this
    harness sets its own (NAV_DLL_ACT)."""
    real = read_params(Path(__file__).parent / "data" / "reference" / "px4-v1.16" / "autopilot.params")
    table = default_params(VEHICLES["px4-sih-quadx"], "v1.16")
    assert len(real) >= 900
    assert {n for n in real if n not in table} == {f"PWM_MAIN_FUNC{k}" for k in range(1, 17)} | {"PWM_MAIN_REV"}
    differ = {n for n, p in real.items() if n in table and abs(p.value - table[n].value) > 1e-5 * max(1, abs(p.value))}
    explained = ({n for n in differ if n.startswith(("CAL_", "SIH_LOC_"))}
                 | {"COM_DL_LOSS_T", "COM_OBC_LOSS_T", "COM_OF_LOSS_T", "COM_RC_LOSS_T",   # x the speed factor
                    "EKF2_MAG_DECL", "IMU_GYRO_RATEMAX", "SENS_DPRES_OFF", "NAV_DLL_ACT"})
    assert differ <= explained, sorted(differ - explained)
    for name in ("NAV_ACC_RAD", "RTL_RETURN_ALT", "RTL_DESCEND_ALT", "MPC_YAWRAUTO_MAX", "MPC_XY_CRUISE"):
        assert table[name].value == pytest.approx(real[name].value), name
        assert table[name].is_int == real[name].is_int, name
