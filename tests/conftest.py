"""Shared fixtures: small hand-made scenes with known answers, and the ci workflow run once per
session (started in the background when a collected test needs it)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from xdmap import labels
from xdmap.config import load_config
from xdmap.sim.city import OBJECT_COLUMNS, City, CityParams
from xdmap.sim.trajectory import Trajectory

from tests.workflow_support import FACTOR, MEASURED_CI_RUN_S, REPO, BackgroundRun, FinishedRun


CI_RUN = pytest.StashKey[BackgroundRun]()


@pytest.fixture(scope="session", autouse=True)
def _ci_run_in_background(request, tmp_path_factory):
    """Start the ci workflow at the session's first test when any collected test reads it
    (fixture ``ci_run``), so that it runs beside the unit tests; stop it at the end if no
    test waited for it."""
    if not any("ci_run" in item.fixturenames for item in request.session.items):
        yield None
        return
    run = BackgroundRun(tmp_path_factory.mktemp("ci_run"))
    request.config.stash[CI_RUN] = run
    yield run
    run.stop()


def pytest_terminal_summary(terminalreporter, config):
    """The ci run's wall time, which scales the integration tests' timeouts (tests/workflow_support.py)."""
    run = config.stash.get(CI_RUN, None)
    if run is not None and run.finished is not None:
        terminalreporter.write_line(f"ci run: {run.finished.seconds:.0f} s wall on {os.cpu_count()} cores, beside the "
                                    f"unit tests (timeouts: {FACTOR:g} x; MEASURED_CI_RUN_S {MEASURED_CI_RUN_S:.0f} s)")


@pytest.fixture(scope="session")
def ci_run(_ci_run_in_background) -> FinishedRun:
    """The ci workflow (config/ci.yaml) run to its end in a temporary folder, once per session:
    its folder and wall time. Tests read it and never change it (copy it to change it)."""
    return _ci_run_in_background.wait()


@pytest.fixture(scope="session")
def ci_config() -> dict:
    return load_config(REPO / "config" / "ci.yaml")


def straight_city(objects: list[dict], params: CityParams) -> City:
    """One straight road along +x from (-200, 0) to (400, 0) with the given objects and no moving cars."""
    nodes = pd.DataFrame({"node": [0, 1], "i": [0, 1], "j": [0, 0], "x": [-200.0, 400.0], "y": [0.0, 0.0]})
    edges = pd.DataFrame({"edge": [0], "a": [0], "b": [1], "length": [600.0]})
    polylines = {0: np.stack([np.linspace(-200.0, 400.0, 301), np.zeros(301)], axis=1)}
    rows = []
    for k, o in enumerate(objects):
        row = {c: np.nan for c in OBJECT_COLUMNS}
        row.update({"id": 3 + k, "instance": 3 + k, "label": labels.KINDS[o["kind"]][0]})
        row.update(o)
        rows.append(row)
    table = pd.DataFrame(rows, columns=OBJECT_COLUMNS).astype({"id": "int64", "label": "uint8", "instance": "int64"})
    moving = pd.DataFrame({c: pd.Series(dtype="float64") for c in
                           ["id", "edge", "s0", "speed", "direction", "length", "width", "height"]})
    return City("straight", params, nodes, edges, polylines, table, moving)


def straight_trajectory(speed: float, duration: float, x0: float = 0.0) -> Trajectory:
    """Constant speed along +x on y = 0."""
    t = np.linspace(0.0, duration, 2001)
    s = speed * t
    return Trajectory(s=s, x=x0 + s, y=np.zeros_like(s), yaw=np.zeros_like(s), t=t, edges=((0, 1),))


@pytest.fixture(scope="session")
def city_params(ci_config) -> CityParams:
    return CityParams.from_config(ci_config["cities"]["tiny"])


@pytest.fixture(scope="session")
def ci_drive(ci_config, tmp_path_factory) -> Path:
    """The ci_a synthetic drive of config/ci.yaml (16x256 LiDAR, 192x72 camera, ~56 frames)."""
    from xdmap.sim.drive import Rig, city_from_config, simulate_sequence

    spec = ci_config["sequences"]["ci_a"]
    return simulate_sequence("ci_a", city_from_config("tiny", ci_config), [tuple(r) for r in spec["route"]],
                             spec["speed_mps"], Rig.from_config(ci_config["sensors"]), ci_config["seed"],
                             tmp_path_factory.mktemp("drives") / "ci_a")


# The reliability battery (README: Reliability): every bad input, fault and empty input that
# must end in a named error (file, field, expected, found) or a documented, logged choice, and
# leave no output behind. `pytest -m battery` runs it; a test counts it against the README.
BATTERY = {
    "test_drive_contract.py": [
        "test_missing_folder", "test_missing_drive_yaml", "test_missing_lidar_file", "test_missing_table",
        "test_missing_truth_points", "test_truth_folder_requires_synthetic", "test_bad_drive_yaml",
        "test_drive_yaml_not_a_mapping", "test_drive_yaml_unparsable", "test_a_drive_named_otherwise_than_in_the_config",
        "test_corrupt_parquet", "test_bad_table", "test_bad_scan", "test_empty_scan_is_valid_and_counted",
        "test_corrupt_npz", "test_npy_instead_of_npz", "test_camera_image_wrong_size", "test_camera_image_grey",
        "test_corrupt_png", "test_camera_ids_wrong_dtype", "test_truth_points_wrong_count",
        "test_truth_points_wrong_dtype", "test_truth_label_wrong_size", "test_writer_body_raising_leaves_nothing",
        "test_writer_invalid_drive_leaves_nothing_and_keeps_old_drive", "test_reader_unknown_frame",
        "test_reader_open_rejects_invalid_drive", "test_command_line_validator_names_the_offending_file",
        "test_real_drive_with_more_truth_than_annotated_objects_is_rejected",
        "test_real_drive_with_an_empty_truth_folder_is_rejected", "test_synthetic_drive_without_truth_folder_is_rejected",
        "test_bad_annotated_objects", "test_attitude_is_optional_and_checked"],
    "test_kitti360.py": ["test_bad_source_data_is_refused_naming_file_and_field"],
    "test_config.py": [
        "test_bad_config_is_rejected_naming_the_key", "test_unreadable_yaml_names_the_file",
        "test_training_variants_must_be_rendered", "test_a_zero_rate_variant_is_a_config_error",
        "test_duplicate_test_area_names_are_a_config_error", "test_a_template_config_is_refused_unless_allowed",
        "test_a_test_area_that_cannot_split_the_run_is_refused", "test_a_seed_variant_that_no_task_trains_is_refused"],
    "test_artifacts.py": [
        "test_a_table_that_breaks_its_schema_is_not_written", "test_reading_names_the_file_and_the_field",
        "test_poses_with_bad_values_are_refused", "test_a_flipped_bit_in_a_parquet_page_is_caught",
        "test_a_map_of_another_sequence_is_refused", "test_map_values_are_checked_on_save_and_on_read",
        "test_pose_values_are_checked_on_read",
        "test_a_sequence_column_must_agree_with_the_identity",
        "test_pairing_by_name_refuses_a_sequence_twice", "test_an_archive_with_a_wrong_array_is_refused",
        "test_records_round_trip_and_name_a_missing_field", "test_a_directory_where_a_result_file_belongs_is_refused"],
    "test_detect.py": [
        "test_imported_segments_with_an_undefined_category_or_no_ids_stop_the_import",
        "test_imported_masks_of_another_size_or_unmappable_categories_are_errors", "test_a_mask_outside_the_image_is_refused",
        "test_a_checkpoint_whose_classes_cannot_be_mapped_is_an_error"],
    "test_variants.py": ["test_bad_names_are_refused_with_the_expected_form", "test_a_zero_range_or_rate_is_refused_by_name"],
    "test_split.py": [
        "test_a_train_frame_near_a_test_frame_fails_the_split", "test_a_leak_between_two_sequences_fails_the_split",
        "test_an_empty_split_fails", "test_an_object_leak_is_reported_or_refused",
        "test_the_leak_inputs_must_cover_the_same_sequences_and_frames"],
    "test_poses.py": [
        "test_wheel_odometry_chains_increments_and_refuses_gaps", "test_fusion_without_gnss_during_the_drive_is_an_error",
        "test_fusion_with_a_single_gnss_fix_is_an_error_naming_the_file", "test_an_empty_scan_falls_back_to_the_wheels"],
    "test_mapping.py": ["test_empty_detections_give_an_empty_map_and_a_warning",
                        "test_an_empty_city_map_stops_the_run_unless_the_config_accepts_it"],
    "test_breakdown.py": ["test_an_empty_map_file_is_not_rendered_unless_the_config_accepts_it"],
    "test_baselines.py": ["test_no_detections_leaves_background_in_view_and_ignore_outside"],
    "test_xdmap_labels.py": ["test_an_empty_map_labels_every_pixel_and_point_background"],
    "test_motion.py": ["test_empty_scan_compensates_to_empty"],
    "test_range2d.py": ["test_targets_reject_an_unknown_task", "test_the_loss_copes_with_a_frame_without_masks"],
    "test_cylinder3d.py": ["test_params_from_config_rejects_unknown_keys"],
    "test_io.py": ["test_atomic_path_leaves_nothing_on_failure_and_normal_permissions_on_success",
                   "test_a_rerun_removes_what_a_killed_writer_left_and_nothing_else",
                   "test_a_full_disk_is_an_error_naming_the_result_and_keeps_the_previous_version",
                   "test_a_results_folder_turned_read_only_mid_run_is_an_error_naming_the_result",
                   "test_a_job_stopped_by_sigterm_removes_its_temporaries_and_says_why"],
    "test_learn.py": ["test_a_killed_training_resumes_to_the_same_weights_as_an_uninterrupted_one",
                      "test_resume_state_of_another_run_is_not_resumed",
                      "test_a_model_file_that_would_run_code_is_refused_and_runs_nothing",
                      "test_a_resume_state_that_would_run_code_is_refused_and_runs_nothing",
                      "test_a_pretrained_checkpoint_that_would_run_code_runs_nothing"],
    "test_resources.py": ["test_unknown_rule_is_an_error"],
    "test_resolution_study.py": [
        "test_a_bad_lidar_name_is_an_error_naming_the_key_and_the_name",
        "test_the_schema_rejects_a_lidar_name_that_is_not_rows_x_columns",
        "test_summarise_refuses_a_drive_of_another_resolution_or_a_missing_timing"],
    "test_workflow.py": [
        "test_config_typo_stops_the_workflow_before_any_job", "test_a_yte_template_config_is_refused_before_any_job",
        "test_a_drive_that_fails_its_check_gets_no_detections_or_poses",
        "test_killed_three_times_then_resumed_equals_a_clean_run_byte_for_byte",
        "test_a_config_with_every_key_reordered_reruns_nothing",
        "test_a_batch_larger_than_the_training_set_draws_with_replacement_and_says_so",
        "test_a_second_snakemake_on_a_running_directory_is_refused_and_the_first_goes_on"],
}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark the battery's tests (before -m selects); a listed test that a collected file lacks
    is an error, so that a rename cannot drop a case silently. Then put the tests that read the
    ci run last, in their order: every other test runs while the run goes on in the background
    (fixture _ci_run_in_background), none waits behind it."""
    found: dict[str, set[str]] = {}
    for item in items:
        name = item.path.name
        found.setdefault(name, set()).add(item.originalname)
        if item.originalname in BATTERY.get(name, ()):
            item.add_marker(pytest.mark.battery)
    for name, tests in found.items():
        missing = sorted(set(BATTERY.get(name, ())) - tests)
        whole_files = not config.getoption("keyword") and not any("::" in str(a) for a in config.args)
        if missing and whole_files:
            raise pytest.UsageError(f"tests/conftest.py BATTERY names tests that {name} lacks: {missing}")
    items[:] = ([item for item in items if "ci_run" not in item.fixturenames]
                + [item for item in items if "ci_run" in item.fixturenames])
