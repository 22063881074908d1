"""Mission -> MISSION_ITEM_INT conversion and the PX4 / ArduPilot adapter."""
import json
import math

import pytest

from flighttest.adapter import ARDUPILOT, PX4, adapter_for
from flighttest.flight import DEFAULT_CRUISE_SPEED_MS, estimate_landing_s, estimate_mission_s
from flighttest.mission_check import MIN_SPEED_MS
from flighttest.mission_items import mission_items, plan_attachment
from flighttest.telemetry import VehicleState
from planner.mission.mission import Mission, Waypoint
from planner.mission.missionfile import DO_CHANGE_SPEED, NAV_LAND, NAV_RTL, NAV_TAKEOFF, NAV_WAYPOINT

LAT, LON, GROUND = 47.397742, 8.545594, 488.0


def _mission(end="rtl", yaw=None):
    wps = tuple(Waypoint(x=dx, y=0.0, z=30.0, lat_deg=LAT, lon_deg=LON + dx * 1.3e-5,
                         alt_amsl_m=GROUND + 30.0, yaw_deg=yaw, hold_s=1.0, acceptance_m=2.5)
                for dx in (10.0, 50.0, 90.0))
    return Mission(name="t", algorithm="vwsga", launch_lat_deg=LAT, launch_lon_deg=LON,
                   launch_amsl_m=GROUND, takeoff_alt_agl=20.0, waypoints=wps,
                   cruise_speed_ms=6.0, end=end)


def test_px4_items_start_with_takeoff_and_use_amsl_frame():
    result = mission_items(_mission(), PX4)
    commands = [i.command for i in result.items]
    assert commands == [NAV_TAKEOFF, DO_CHANGE_SPEED, NAV_WAYPOINT, NAV_WAYPOINT, NAV_WAYPOINT,
                        NAV_RTL]
    assert [i.seq for i in result.items] == list(range(6))
    takeoff = result.items[0]
    assert takeoff.frame == 0 and takeoff.z == pytest.approx(GROUND + 20.0) and takeoff.current == 1
    assert result.items[1].param2 == 6.0
    assert result.waypoint_seqs == (2, 3, 4) and result.takeoff_seq == 0
    wp = result.items[3]
    assert (wp.frame, wp.param1, wp.param2) == (0, 1.0, 2.5)
    assert wp.x == round(LAT * 1e7) and wp.y == round((LON + 50 * 1.3e-5) * 1e7)
    assert wp.z == pytest.approx(GROUND + 30.0) and math.isnan(wp.param4)
    assert PX4.acceptance_settings(2.5) == ()


def test_ardupilot_items_put_home_first_and_takeoff_relative():
    result = mission_items(_mission(yaw=90.0), ARDUPILOT)
    home, takeoff = result.items[0], result.items[1]
    assert (home.command, home.current, home.frame) == (NAV_WAYPOINT, 1, 0)
    assert [i.current for i in result.items[1:]] == [0] * 6
    assert home.z == GROUND
    assert (takeoff.command, takeoff.frame, takeoff.z) == (NAV_TAKEOFF, 3, 20.0)
    assert result.waypoint_seqs == (3, 4, 5) and result.takeoff_seq == 1
    assert result.items[4].param4 == 90.0
    # ArduCopter ignores param2: the radius goes into WP_RADIUS_M (m, 0.05..10) or,
    # before the 2026 rename, WPNAV_RADIUS (cm, 5..1000).
    assert ARDUPILOT.acceptance_settings(2.5) == (("WP_RADIUS_M", 2.5), ("WPNAV_RADIUS", 250.0))
    assert ARDUPILOT.acceptance_settings(0.01) == (("WP_RADIUS_M", 0.05), ("WPNAV_RADIUS", 5.0))
    assert ARDUPILOT.acceptance_settings(50.0) == (("WP_RADIUS_M", 10.0), ("WPNAV_RADIUS", 1000.0))
    # Armed in GUIDED (custom mode 4), whatever mode an earlier flight left; PX4 as it is.
    assert ARDUPILOT.arm_mode == ("GUIDED", 4) and PX4.arm_mode is None


def test_land_ending_lands_at_the_last_waypoint():
    mission = _mission(end="land")
    last = mission_items(mission, PX4).items[-1]
    assert last.command == NAV_LAND
    assert (last.x, last.y) == (round(mission.waypoints[-1].lat_deg * 1e7),
                                round(mission.waypoints[-1].lon_deg * 1e7))


def test_progress_counts_waypoints_before_the_current_item():
    result = mission_items(_mission(), PX4)
    assert [result.waypoints_before(seq) for seq in range(7)] == [0, 0, 0, 1, 2, 3, 3]


def test_adapter_detection_and_mode_labels():
    assert adapter_for("ARDUPILOT") is ARDUPILOT
    assert adapter_for("px4") is PX4 and adapter_for("generic") is PX4
    assert ARDUPILOT.mode_label("OFFBOARD") == "GUIDED" and ARDUPILOT.mode_label("MISSION") == "AUTO"
    assert PX4.mode_label("MISSION") == "MISSION"


def test_estimates_grow_with_the_route():
    short = _mission()
    long = Mission(**{**short.__dict__, "waypoints": short.waypoints * 3})
    assert estimate_mission_s(long) > 2.5 * estimate_mission_s(short) > 0
    # 90 m east of launch at 30 m: the way back plus the slow descent.
    assert estimate_landing_s(short) == pytest.approx(90.0 * 1.0 / 6.0 + 60.0, rel=0.05)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf, 1e-9])
def test_estimates_never_divide_by_a_speed_that_is_none(speed):
    """A cruise speed of 0 once raised ZeroDivisionError after takeoff; a mission that did
    not go through the pre-flight check is estimated at the autopilot's default speed, or
    at the slowest the check allows."""
    mission = Mission(**{**_mission().__dict__, "cruise_speed_ms": speed})
    at = DEFAULT_CRUISE_SPEED_MS if not (math.isfinite(speed) and speed > 0) else MIN_SPEED_MS
    expected = Mission(**{**_mission().__dict__, "cruise_speed_ms": at})
    assert estimate_mission_s(mission) == estimate_mission_s(expected) > 0
    assert estimate_landing_s(mission) == estimate_landing_s(expected) > 0


def test_plan_attachment_is_the_planner_plan_for_the_autopilot():
    doc = json.loads(plan_attachment(_mission(), ARDUPILOT))
    assert doc["fileType"] == "Plan" and doc["mission"]["firmwareType"] == 3
    assert len(doc["mission"]["items"]) == 6


def test_vehicle_state_falls_back_when_landed_state_is_unknown():
    assert VehicleState(armed=True, alt_rel_m=5.0).in_air
    assert not VehicleState(armed=True, alt_rel_m=5.0).on_ground
    assert VehicleState(armed=False, alt_rel_m=0.2).on_ground
    assert not VehicleState(armed=True, alt_rel_m=0.2, landed_state="ON_GROUND").in_air
    assert VehicleState(armed=False, alt_rel_m=30.0, landed_state="IN_AIR").in_air
    text = VehicleState(mode="MISSION", armed=True, landed_state="IN_AIR", alt_rel_m=12.34,
                        battery_pct=80.0, status_text="Takeoff detected").describe()
    assert text.startswith("last state: mode MISSION, armed, in_air, altitude 12.3 m above home")
    assert text.endswith('last status text: "Takeoff detected"')
