"""The split between `make test` and `make test-all` (issue 26.5).

`make test` runs every test not marked `campaign`, over two workers; `make test-all`
runs those and then the campaign: the slow tests that fly again what a faster test
already flies (each reference mission beyond one per autopilot, a second fuzz seed, a
two-vehicle scenario, the process-pool variants). Every capability keeps at least one
real MAVSDK flight in `make test`. CI runs both.

CAMPAIGN lists them by node id (a whole test, or one parameter of it) in one place, so
the split can be read and changed here; an entry that names no collected test is an
error when the whole suite is collected, so a renamed test cannot drop out silently.
"""
from __future__ import annotations

import pytest

CAMPAIGN = (
    # One reference mission per autopilot stays in make test (below); the held-out ones are
    # reported by make test-all.
    "test_fidelity_reference.py::test_embedded_flies_the_reference_mission_like_the_autopilot",
    "test_fidelity_reference.py::test_held_out_missions_are_flown_and_reported_apart",
    "test_fuzz.py::test_fuzz_adversarial[signal-1]",
    "test_fuzz.py::test_fuzz_adversarial[signal-2]",
    "test_fuzz.py::test_fuzz_adversarial[full disk-1]",
    "test_fuzz.py::test_fuzz_adversarial[full disk-2]",
    "test_fuzz.py::test_fuzz_adversarial[special file-1]",
    "test_fuzz.py::test_fuzz_adversarial[special file-2]",
    "test_fuzz.py::test_fuzz_adversarial[concurrent-1]",
    "test_fuzz.py::test_fuzz_adversarial[concurrent-2]",
    "test_fuzz.py::test_fuzz_mission",
    "test_fuzz.py::test_fuzz_plan_options",
    "test_scenario_operation.py::test_operation_2uav_two_vehicles_at_once_keep_apart_and_land_with_the_reserve",
    "test_optimal.py::test_an_optimal_mission_flies_on_the_embedded_sitl",
    "test_interrupts.py::test_run_stopped_mid_flight_judges_and_reports_what_finished[processes]",
    "test_full_disk.py::test_other_outputs_onto_a_full_disk_are_refused_by_path_leaving_nothing",
    "test_scenario_drills.py::test_wind_drill_through_a_process_pool",
    "test_scenario_run.py::test_cli_lists_scenarios_and_rejects_bad_files",
    "test_scenario_run.py::test_failing_criterion_makes_run_exit_nonzero",
    "test_scenario_run.py::test_run_folders_keep_each_flights_mission_files_and_extract_gives_the_flown_plan",
    "test_camera_flight.py::test_hand_fly_and_report_give_dri_with_no_camera_options",
    "test_camera_missionfile.py::test_plan_defaults_video_for_viewpoints_and_distance_for_lawnmowers",
    "test_detour.py::test_plans_on_a_concave_area_keep_every_leg_inside_the_fence",
    "test_operation_flight.py::test_a_planned_operation_flies_with_one_command_from_its_operation_file",
    "test_operation_flight.py::test_a_vehicle_whose_sitl_dies_before_connecting_does_not_hold_the_others",
    "test_operation_flight.py::test_autopilots_given_by_url_fly_a_vehicle_each_and_keep_their_battery_between_flights",
    "test_live.py::test_an_operation_streams_every_vehicle_in_one_rerun_recording",
    "test_signals_anytime.py::test_a_signal_while_connecting_says_nothing_was_recorded_and_why",
    "test_signals_anytime.py::test_a_second_ctrl_c_while_ending_is_still_one_line",
    "test_plan_cli.py::test_plan_predicts_the_flight_and_says_when_it_needs_sorties",
    "test_flight.py::test_recorded_flight_does_not_depend_on_the_speedup",
    "test_flight.py::test_a_long_hold_at_the_last_waypoint_is_waited_for",
    "test_flight.py::test_ground_station_killed_mid_flight_leaves_a_readable_recording",
    "test_flight.py::test_two_flights_side_by_side",
    "test_flight.py::test_a_harness_that_cannot_keep_up_records_mavsdk_dropping_its_callbacks",
    "test_crosstalk.py::test_two_harnesses_calling_one_simulator_only_the_first_is_answered",
    "test_fidelity.py::test_recording_form_flies_its_mission_again",
    "test_collision.py::test_report_finds_the_trees_a_flight_flew_through_when_nobody_watched",
    "test_collision.py::test_the_same_line_over_the_tree_completes",
    "test_sorties.py::test_one_sortie_of_an_operation_flies_on_the_embedded_sitl_and_lands_with_the_reserve",
    "test_scenario_drills.py::test_link_drill_records_the_outage_the_return_and_the_landing",
    "test_operation_flight.py::test_crossing_routes_at_one_altitude_are_one_loss_of_separation_in_both_recordings",
    "test_flight.py::test_missed_deadline_names_the_step_and_brings_the_vehicle_back",
    "test_flight.py::test_vehicle_that_returned_and_landed_out_of_contact_is_a_failsafe",
    "test_telemetry_gaps.py::test_a_clean_flight_has_no_gap_events",
    "test_crosstalk.py::test_two_vehicles_pushing_to_one_port_each_flight_records_only_its_own",
    "test_fuzz.py::test_fuzz_scenario",
    "test_fuzz.py::test_fuzz_fly_options",
    # Five minutes on 2 cores: the operation scenarios' own flights (fly-operation and the
    # sortie tests fly operations in make test).
    "test_scenario_operation.py::test_operation_pycrown_one_vehicle_swaps_batteries_between_sorties",
    "test_lidar_samples.py::test_flighttest_plan_accepts_the_proxy_map",
    "test_detour.py::test_flighttest_plan_on_a_concave_area_writes_legs_inside_its_geofence",
    "test_signals_anytime.py::test_a_signal_while_starting_is_one_line[15-0.2]",
    "test_signals_anytime.py::test_a_signal_while_starting_is_one_line[15-0.5]",
    "test_signals_anytime.py::test_a_signal_while_starting_is_one_line[2-0.8]",
    # Issue 23, round 3: make test keeps a second writer refused for plan, report, review and
    # repair (and fly), and Ctrl-C to a report's process group; the rest repeat them.
    "test_outputs.py::test_a_second_writer_of_any_output_is_refused_naming_the_first[calibrate]",
    "test_outputs.py::test_a_second_writer_of_any_output_is_refused_naming_the_first[convert]",
    "test_outputs.py::test_a_second_writer_of_any_output_is_refused_naming_the_first[extract]",
    "test_outputs.py::test_a_second_writer_of_any_output_is_refused_naming_the_first[show]",
    "test_signals_anytime.py::test_ctrl_c_to_the_whole_group_of_a_process_pool_run_is_the_runners_alone",
    "test_outputs.py::test_a_second_writer_of_a_flying_commands_folder_is_refused",
    "test_signals_anytime.py::test_ctrl_c_at_any_moment_of_the_start_is_one_line",
)
# Kept in make test although the entries above would take them.
KEPT = (
    "test_fidelity_reference.py::test_embedded_flies_the_reference_mission_like_the_autopilot[px4/dense-vwsgaplus]",
    "test_fidelity_reference.py::test_embedded_flies_the_reference_mission_like_the_autopilot"
    "[ardupilot-4.6/dense-vwsgaplus]",
    "test_fidelity_reference.py::test_embedded_flies_the_reference_mission_like_the_autopilot"
    "[px4-v1.16/land-vwsgaplus-sf1]",
)


def _matches(nodeid: str, entry: str) -> bool:
    file, _, name = nodeid.partition("::")   # "tests/test_x.py::name[param]" -> "test_x.py::name[param]"
    path = f"{file.rsplit('/', 1)[-1]}::{name}"
    return path == entry or path.startswith(entry + "[")


@pytest.hookimpl(tryfirst=True)   # before -m deselects by the marks added here
def pytest_collection_modifyitems(session, config, items):
    used = set()
    for item in items:
        hit = [entry for entry in CAMPAIGN if _matches(item.nodeid, entry)]
        used.update(hit)
        if hit and not any(_matches(item.nodeid, keep) for keep in KEPT):
            item.add_marker(pytest.mark.campaign)
    whole = {str(a) for a in config.args} in ({"tests"}, {str(config.rootpath / "tests")}) or not config.args
    if whole and not config.option.keyword:
        stale = sorted(set(CAMPAIGN) - used)
        if stale:
            raise pytest.UsageError("tests/conftest.py CAMPAIGN names no collected test: " + ", ".join(stale))
