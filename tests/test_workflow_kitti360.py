"""Integration: a real-drive config (config/kitti360.yaml) on the KITTI-360 fixture in the published
layout (tests/kitti360_fixture.py), with masks cast from the fixture's scene as imported COCO
panoptic detections: import, check, detection, chunked odometry and fusion, the map and its quality
against the drive's 3D boxes, Table 1, the labels, their exports and the network inputs, checked by
value; the steps that need synthetic truth are not planned."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from tests import kitti360_fixture as kf
from tests.conftest import REPO
from tests.workflow_support import planned_jobs, snakemake
from xdmap import artifacts, labels
from xdmap.drive import RawDrive
from xdmap.formats import semantickitti
from xdmap.geometry import se3
from xdmap.poses.table import load_poses
from xdmap.render.inputs import load_inputs
from xdmap.render.labelset import load_labels

pytestmark = pytest.mark.integration
SEQ = "k360_00"
KEPT = [2, 3, 4, 5, 6, 7, 8, 10]  # the fixture's frames with a scan, an image, a timestamp and a pose


def real_config(work) -> "Path":  # noqa: F821
    """config/kitti360.yaml as a user edits it: root and masks pointed at the download, nothing else."""
    config = yaml.safe_load((REPO / "config" / "kitti360.yaml").read_text())
    config["sequences"][SEQ]["kitti360"]["root"] = str(work / "KITTI-360")
    config["detector"]["imported"] = {"json": str(work / "masks" / "panoptic.json"),
                                      "png_dir": str(work / "masks" / "panoptic")}
    path = work / "kitti360.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def k360(tmp_path_factory):
    work = tmp_path_factory.mktemp("kitti360_run")
    kf.write_fixture(work / "KITTI-360")
    seen = kf.write_masks(work / "masks")
    config = real_config(work)
    dry = snakemake(work, "--dry-run", config=config)
    assert dry.returncode == 0, dry.stderr[-4000:]
    result = snakemake(work, config=config)
    assert result.returncode == 0, result.stderr[-4000:]
    return work, seen, planned_jobs(dry.stdout), config


def test_the_dag_imports_the_drive_and_plans_nothing_that_needs_synthetic_truth(k360):
    _, _, jobs, _ = k360
    assert jobs == {"effective_config": 1, "import_kitti360": 1, "check_drive": 1, "detect": 1, "odometry": 4,
                    "estimate_poses": 1, "split": 1, "fit_city_map": 1, "sequence_map": 1, "map_quality": 1,
                    "map_table": 1, "table1": 1,
                    "split_check": 1, "render_labels_part": 3 * 4, "join_labels": 3, "export_labels": 1,
                    "network_inputs": 2, "frame_browser": 1, "all": 1}


def test_the_import_report_counts_every_frame_left_out(k360):
    work = k360[0]
    report = artifacts.KITTI360_IMPORT.load(work / "results" / SEQ / "import.json", sequence=SEQ)
    assert (report["frames"], report["first_frame"], report["last_frame"]) == (len(KEPT), 2, 10)
    left = {reason: entry["frames"] for reason, entry in report["left_out"].items() if entry["count"]}
    assert left == {"no image": [9], "outside the posed range": [0, 1, 11]}
    assert report["interpolated_poses"] == 2 and report["objects"] == 4 and report["sweep_period_s"] == 0.1
    drive = RawDrive.open(work / "results" / "drives" / SEQ)
    assert drive.frames["frame"].tolist() == KEPT and not drive.meta.synthetic and drive.has_truth_objects


def test_detections_are_the_imported_masks_of_the_kept_frames(k360):
    work, seen, _, _ = k360
    detections = artifacts.DETECTIONS.load(work / "results" / SEQ / "detections.parquet")
    assert sorted(set(detections["frame"])) == KEPT
    names = {labels.POLE: ("pole", "smallpole"), labels.TRAFFIC_LIGHT: ("traffic_light",),
             labels.TRAFFIC_SIGN: ("sign",)}
    for label, objects in names.items():
        expected = sum(name in seen[f] for f in KEPT for name in objects)
        assert int((detections["class"] == label).sum()) == expected, label


def test_the_map_finds_the_boxed_poles_and_sign_and_is_scored_against_them(k360):
    work = k360[0]
    elements = artifacts.MAP.load(work / "results" / SEQ / "map.parquet")
    assert sorted(elements["class"].tolist()) == [1, 1, 2, 3]
    quality = pd.read_csv(work / "results" / "tables" / "map_quality.csv")
    rows = quality[(quality["sequence"] == SEQ) & (quality["frame"] == "global")].set_index("class")
    assert rows.loc["pole", ["truth", "elements", "matched"]].tolist() == [2, 2, 2]
    assert rows.loc["traffic_sign", ["truth", "matched"]].tolist() == [1, 1]
    assert rows.loc["traffic_light", ["truth", "elements", "matched"]].tolist() == [1, 1, 1]
    for name in ("pole", "traffic_light", "traffic_sign"):  # the goal: <= 0.15 m against the boxes
        assert rows.loc[name, "median_position_m"] <= 0.15, name
    assert rows.loc["traffic_sign", "median_facing_deg"] < 5
    table1 = pd.read_csv(work / "results" / "tables" / "table1.csv").set_index("sequence")
    assert table1.loc[SEQ, ["f_train", "f_eval", "n_TS", "n_TL", "n_P"]].tolist() == [len(KEPT), 0, 1, 1, 2]


def test_the_lidar_poses_are_upright_and_where_the_fixture_drove(k360):
    """The pose stage on the converted frames (KITTI-360's z-down pose frame read as z-down): the
    LiDAR poses within 5 cm and 0.5 deg of the truth (the goal). The fixture drives rolled and
    pitched 0.57 deg each (0.81 deg off level) for 0.8 s: no GNSS track that short observes the
    tilt, and the level prior alone left 0.92 deg; the OXTS roll and pitch (attitude.parquet) hold it."""
    work = k360[0]
    drive = RawDrive.open(work / "results" / "drives" / SEQ)
    assert drive.attitude is not None and len(drive.attitude) == kf.N_FRAMES - len(kf.NO_OXTS)
    poses = load_poses(work / "results" / SEQ / "poses.parquet", sequence=SEQ).table
    T = se3.from_xyz_quat(poses[["x", "y", "z"]].to_numpy(), poses[["qx", "qy", "qz", "qw"]].to_numpy())
    true = kf.vehicle_poses(poses["t"].to_numpy())
    err_m, err_rad = se3.relative_error(T @ kf.T_VEHICLE_LIDAR, true @ kf.T_VEHICLE_LIDAR)
    assert err_m.max() <= 0.05 and np.degrees(err_rad).max() <= 0.5 and np.all(T[:, 2, 2] > 0.99)


def test_labels_exports_and_inputs_cover_every_kept_frame_at_the_drives_resolution(k360):
    """The labels were rendered in labels.chunks parts and joined (config/kitti360.yaml sets 4)."""
    work = k360[0]
    assert not (work / "results" / "labels" / "xdmap_r50_f10_mc" / SEQ / "parts").exists()  # temp: removed
    drive = RawDrive.open(work / "results" / "drives" / SEQ)
    shape = (len(drive.meta.lidar.elevations_deg), drive.meta.lidar.columns)
    assert shape == (64, 2048)
    for variant in ("xdmap_r50_f10_mc", "b1_r50_f10_mc", "b2_r50_f10_mc"):
        rendered = load_labels(work / "results" / "labels" / variant / SEQ / "labels.npz", variant=variant)
        assert rendered.frames.tolist() == KEPT and rendered.image_shape == shape
        point_poles = sum(int((rendered.point_semantic[k] == labels.POLE).sum()) for k in range(len(KEPT)))
        assert point_poles > 0, variant
    xdmap = load_labels(work / "results" / "labels" / "xdmap_r50_f10_mc" / SEQ / "labels.npz")
    export = work / "results" / "exports" / "xdmap_r50_f10_mc" / SEQ / "semantickitti"
    assert sorted(p.stem for p in (export / "velodyne").iterdir()) == [f"{f:06d}" for f in KEPT]
    for k, frame in enumerate(KEPT):
        semantic, instance = semantickitti.read_label(export / "labels" / f"{frame:06d}.label")
        points = np.fromfile(export / "velodyne" / f"{frame:06d}.bin", dtype=np.float32).reshape(-1, 4)
        assert len(points) == len(semantic) == len(drive.scan(frame))
        assert np.array_equal(semantic, xdmap.point_semantic[k])
    for mc in ("mc", "nomc"):
        inputs = load_inputs(work / "results" / "inputs" / mc / SEQ / "inputs.npz", sequence=SEQ, mc=mc)
        assert inputs.channels.shape == (len(KEPT), 5, *shape)


def test_a_finished_real_run_has_nothing_left_to_do(k360):
    work, _, _, config = k360
    again = snakemake(work, "--dry-run", config=config)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr
