"""The KITTI-360 importer against a fixture of known geometry in the published layout
(tests/kitti360_fixture.py): what it writes, by value, and what it refuses, by file and field."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

import kitti360_fixture as kf
from xdmap import artifacts, labels
from xdmap.drive.kitti360.__main__ import main
from xdmap.drive.kitti360.boxes import BOX_CLASSES, read_boxes
from xdmap.drive.kitti360.calibration import Calibration, read_calibration
from xdmap.drive.kitti360.importer import GNSS_MARGIN_S, import_kitti360
from xdmap.drive.kitti360.layout import Kitti360Error
from xdmap.drive.kitti360.oxts import OXTS_FIELDS, SIGMA_TILT_RAD, SIGMA_VEL_FLOOR_MPS, SIGMA_XY_FLOOR_M, body_velocity
from xdmap.drive.kitti360.velodyne import DEFAULT_COLUMNS, sweep_period
from xdmap.drive.reader import RawDrive
from xdmap.drive.validate import validate_drive
from xdmap.geometry import se3
from xdmap.mapping.quality import map_quality

KEPT = [2, 3, 4, 5, 6, 7, 8, 10]
BIN = f"data_3d_raw/{kf.DRIVE}/velodyne_points/data/0000000003.bin"
POSES = f"data_poses/{kf.DRIVE}/poses.txt"


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> kf.Kitti360Fixture:
    return kf.write_fixture(tmp_path_factory.mktemp("kitti360") / "KITTI-360")


@pytest.fixture(scope="module")
def imported(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("drives") / "k360"
    report = import_kitti360(source.root, kf.DRIVE, out, "k360_00")
    return report, RawDrive.open(out, deep=True)


@pytest.fixture
def copy(source, tmp_path) -> Path:
    """A fresh copy of the fixture's KITTI-360 folder, free to tamper with."""
    return Path(shutil.copytree(source.root, tmp_path / "KITTI-360"))


def rotation_angle(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return se3.relative_error(A, B)[1]


# --------------------------------------------------------------------------- the drive


def test_the_import_is_a_valid_real_drive_with_annotated_objects(imported):
    report, drive = imported
    summary = validate_drive(report.path, deep=True, sequence="k360_00")
    assert summary.n_frames == len(KEPT) and not summary.synthetic
    assert summary.n_points == len(KEPT) * 64 * kf.GEN_COLUMNS and summary.n_empty_scans == 0
    assert drive.meta.world_frame == "kitti360" and drive.meta.frame_rate_hz == 10.0
    assert not drive.has_truth and drive.has_truth_objects
    assert sorted(p.name for p in (report.path / "truth").iterdir()) == ["objects.parquet"]
    with pytest.raises(FileNotFoundError, match="truth"):
        drive.truth_poses()


def test_skipped_poses_are_interpolated_and_frames_outside_the_posed_range_left_out(imported, source):
    report, drive = imported
    assert report.frames.tolist() == KEPT == drive.frames["frame"].tolist()
    assert report.left_out["outside the posed range"] == [0, 1, 11]
    assert report.left_out["no image"] == [9]
    assert sum(len(v) for v in report.left_out.values()) == 4
    assert report.frames[report.interpolated].tolist() == [5, 7]
    np.testing.assert_allclose(drive.frames["t"], source.frame_t[KEPT], atol=1e-9)
    true = source.T_world_vehicle(source.frame_t[KEPT])
    err_t, err_r = se3.relative_error(report.T_world_vehicle, true)
    assert err_t[~report.interpolated].max() < 1e-6 and err_r[~report.interpolated].max() < 1e-9
    # 5 and 7 lie mid-way on a chord of the arc (radius 200 m, 0.2 s): a few mm off it, no more
    assert 1e-4 < err_t[report.interpolated].max() < 5e-3 and err_r[report.interpolated].max() < 1e-6
    assert drive.image(5).shape == (kf.HEIGHT, kf.WIDTH, 3)


def test_point_times_follow_the_azimuth_within_the_sweep(imported, source):
    report, drive = imported
    assert report.sweep_period_s == pytest.approx(0.1, abs=1e-9) and drive.meta.lidar.sweep_period_s == 0.1
    for frame in KEPT:
        scan, truth = drive.scan(frame), source.points[frame]
        t0 = drive.trigger_time(frame)
        assert np.all(np.abs(scan.t - t0) <= 0.05)
        np.testing.assert_allclose(scan.t, truth["t"], atol=1e-7)
        for ring in (0, 40, 63):
            on = scan.ring == ring
            order = np.argsort(scan.column[on], kind="stable")
            assert np.all(np.diff(scan.t[on][order]) > 0)  # later with every clockwise column
        forward = np.abs(np.arctan2(scan.xyz[:, 1], scan.xyz[:, 0])) < np.radians(1.0)
        assert np.abs(scan.t[forward] - t0).max() < 0.001  # facing forward at the trigger


def test_rings_and_columns(imported, source):
    _, drive = imported
    assert drive.meta.lidar.shape == (64, DEFAULT_COLUMNS)
    np.testing.assert_allclose(drive.meta.lidar.elevations_deg, kf.HDL64E)
    for frame in (2, 10):
        scan, truth = drive.scan(frame), source.points[frame]
        assert np.array_equal(scan.ring, truth["ring"])  # fired with beams up to 0.08 deg off the table
        # generating column c (512 per turn, fired at (c + 0.3) / 512 of the turn) falls in drive column 4c + 1
        assert np.array_equal(scan.column, 4 * truth["gen_column"] + 1)
        reflectance = np.array([kf.REFLECTANCE[kf.HIT_NAMES[h]] for h in truth["hit"]], np.float32)
        assert np.array_equal(scan.intensity, reflectance)


F = np.diag([1.0, -1.0, -1.0, 1.0])  # KITTI-360's pose frame (x forward, y right, z down) <-> the vehicle's


def test_the_rig_is_what_the_published_calibration_encodes(imported):
    _, drive = imported
    meta = drive.meta
    np.testing.assert_allclose(meta.T_vehicle_lidar, F @ kf.T_POSE_CAM00 @ np.linalg.inv(kf.T_VELO_CAM00), atol=1e-9)
    # KITTI's rig: the Velodyne upright, 0.84 m above, 0.77 m ahead of and 0.30 m right of the IMU
    np.testing.assert_allclose(meta.T_vehicle_lidar[:3, 3], [0.771, -0.299, 0.836], atol=1e-3)
    assert meta.T_vehicle_lidar[2, 2] > 0.9999
    R_rect = np.eye(4)
    R_rect[:3, :3] = kf.R_RECT_00
    np.testing.assert_allclose(meta.T_vehicle_camera, F @ kf.T_POSE_CAM00 @ np.linalg.inv(R_rect), atol=1e-9)
    # camera 00 0.65 m above the IMU, looking forward and 5.8 deg down, image y pointing down
    np.testing.assert_allclose(meta.T_vehicle_camera[:3, 3], [1.5753, -0.0044, 0.65], atol=1e-4)
    assert meta.T_vehicle_camera[0, 2] > 0.99 and meta.T_vehicle_camera[2, 2] == pytest.approx(-0.1016, abs=1e-3)
    assert meta.T_vehicle_camera[2, 1] < -0.99
    np.testing.assert_allclose(meta.camera.K, kf.P_RECT_00[:, :3])
    assert (meta.camera.width, meta.camera.height) == (1408, 376) and not meta.camera.has_distortion


def test_a_projection_centre_off_the_rectified_frame_moves_the_camera():
    """P_rect = [K | K b]: the projection centre sits at -b in rectified coordinates."""
    K = kf.P_RECT_00[:, :3]
    b = np.array([-0.5, 0.0, 0.0])
    calib = Calibration(kf.T_POSE_CAM00, kf.T_VELO_CAM00, kf.R_RECT_00, np.column_stack([K, K @ b]), (1408, 376))
    X = np.array([2.0, 1.0, 9.0])  # in rectified coordinates
    cam = se3.apply(se3.inverse(calib.T_vehicle_camera) @ F @ kf.T_POSE_CAM00, kf.R_RECT_00.T @ X)
    np.testing.assert_allclose(cam, X + b, atol=1e-12)


def test_the_vehicle_is_the_pose_frame_turned_upright(imported, source):
    """poses.txt's T_world_pose @ F: the same placement of every sensor in the world, the vehicle z up."""
    report, drive = imported
    lines = np.loadtxt(source.root / POSES)
    by_frame = {int(row[0]): np.vstack([row[1:].reshape(3, 4), [0.0, 0.0, 0.0, 1.0]]) for row in lines}
    assert all(T[2, 2] < -0.99 for T in by_frame.values())  # the published pose frame: z down
    for k, frame in enumerate(report.frames):
        if frame in by_frame:
            np.testing.assert_allclose(report.T_world_vehicle[k], by_frame[frame] @ F, atol=1e-9)
            T_pose_velo = kf.T_POSE_CAM00 @ np.linalg.inv(kf.T_VELO_CAM00)
            np.testing.assert_allclose(report.T_world_vehicle[k] @ drive.meta.T_vehicle_lidar,
                                       by_frame[frame] @ T_pose_velo, atol=1e-9)
    assert np.all(report.T_world_vehicle[:, 2, 2] > 0.99)


# --------------------------------------------------------------------------- the official devkit as referee


@pytest.fixture
def devkit(monkeypatch):
    """kitti360scripts 1.0.0 (the only release) as it runs on today's stack: it calls two names that
    numpy 2 (np.int) and matplotlib 3.9 (cm.get_cmap) removed; they are restored for the test, the
    devkit's code runs unchanged."""
    import matplotlib

    monkeypatch.setattr(np, "int", int, raising=False)
    monkeypatch.setattr(matplotlib.cm, "get_cmap", matplotlib.colormaps.get_cmap, raising=False)


def test_the_devkits_calibration_loaders_read_what_the_importer_reads(source):
    from kitti360scripts.devkits.commons.loadCalibration import (loadCalibrationCameraToPose,
                                                                  loadCalibrationRigid, loadPerspectiveIntrinsic)

    calib = read_calibration(source.root)
    cal = source.root / "calibration"
    np.testing.assert_allclose(loadCalibrationCameraToPose(str(cal / "calib_cam_to_pose.txt"))["image_00"],
                               calib.T_pose_cam00, atol=1e-9)  # projected onto SO(3): the file has 10 digits
    np.testing.assert_allclose(loadCalibrationRigid(str(cal / "calib_cam_to_velo.txt")), calib.T_velo_cam00, atol=1e-9)
    intrinsics = loadPerspectiveIntrinsic(str(cal / "perspective.txt"))
    np.testing.assert_array_equal(intrinsics["P_rect_00"][:3], calib.P_rect)
    np.testing.assert_allclose(intrinsics["R_rect_00"], calib.R_rect, atol=1e-6)  # 6 digits, projected onto SO(3)


def test_the_devkits_camera_is_the_drives_camera(imported, source):
    """kitti360scripts' CameraPerspective: cam2world = pose @ camToPose @ inv(R_rect), K = P_rect_00."""
    from kitti360scripts.helpers.project import CameraPerspective

    report, drive = imported
    devkit = CameraPerspective(str(source.root), kf.DRIVE, 0)
    assert (devkit.width, devkit.height) == (drive.meta.camera.width, drive.meta.camera.height)
    np.testing.assert_allclose(devkit.K[:3, :3], drive.meta.camera.K)
    X = np.array([[source.objects[name][a] for a in "xyz"] for name in ("sign", "pole")])
    compared = 0
    for k, frame in enumerate(report.frames):
        if float(frame) not in devkit.cam2world:
            continue  # interpolated: poses.txt has no line for it
        cam2world = devkit.cam2world[float(frame)]
        T_world_camera = report.T_world_vehicle[k] @ drive.meta.T_vehicle_camera
        # the devkit inverts R_rect_00 as printed (6 digits, 1e-6 off orthonormal); the importer its rotation
        np.testing.assert_allclose(T_world_camera, cam2world, atol=1e-6)
        # the devkit's world2cam (its cam2image uses np.int, gone in numpy 2: the division is done here)
        local = devkit.world2cam(X, cam2world[:3, :3], cam2world[:3, 3], inverse=True)
        expected = (devkit.K[:3, :3] @ local)[:2] / local[2]
        uv, in_front = drive.meta.camera.project(se3.apply(se3.inverse(T_world_camera), X))
        assert in_front.all()
        np.testing.assert_allclose(uv, expected.T, atol=1e-3)  # px
        compared += 1
    assert compared == 6


def test_the_devkits_box_parser_reads_what_the_importer_reads(imported, source, devkit):
    from kitti360scripts.helpers.annotation import Annotation3D, KITTI360Bbox3D, local2global
    from kitti360scripts.helpers.labels import kittiId2label

    _, drive = imported
    devkit = Annotation3D(labelDir=str(source.root / "data_3d_bboxes"), sequence=kf.DRIVE)
    ours = read_boxes(source.root, f"data_3d_bboxes/train/{kf.DRIVE}.xml")
    assert devkit.num_bbox == len(ours) == 8
    for box in ours:
        label = kittiId2label[box["semanticId"]]
        obj = devkit.objects[local2global(label.id, box["instanceId"])][box["timestamp"]]
        np.testing.assert_allclose(obj.vertices, box["vertices"], atol=1e-9)
        assert (obj.start_frame, obj.end_frame) == (box["start_frame"], box["end_frame"])
        if box["semanticId"] in BOX_CLASSES:
            assert BOX_CLASSES[box["semanticId"]][1:] == (label.name, label.id)
        # the devkit's 12 lines are true edges: each joins vertices that differ along one box axis
        local = (obj.vertices - obj.T) @ np.linalg.inv(obj.R).T
        for a, b in KITTI360Bbox3D().lines:
            assert np.count_nonzero(np.abs(local[a] - local[b]) > 1e-6) == 1, (box["tag"], a, b)
    truth = drive.truth_objects()
    expected = {local2global(kittiId2label[b["semanticId"]].id, b["instanceId"]) for b in ours
                if b["semanticId"] in BOX_CLASSES and b["timestamp"] == -1 and b["start_frame"] <= 10}
    assert set(truth["instance"]) == expected


def _oxts_pose(values: np.ndarray) -> np.ndarray:
    """The devkit's convertOxtsToPose for one packet, transcribed (the wheel does not ship it): Mercator
    at the lake's scale minus the lake, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    lat0, lon0 = 48.9843445, 8.4295857
    scale, er = np.cos(np.radians(lat0)), 6378137.0

    def mercator(lat, lon):
        return scale * lon * np.pi * er / 180.0, scale * er * np.log(np.tan((90.0 + lat) * np.pi / 360.0))

    (mx, my), (ox, oy) = mercator(values[0], values[1]), mercator(lat0, lon0)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", values[[5, 4, 3]]).as_matrix()
    T[:3, 3] = [mx - ox, my - oy, values[2]]
    return T


def test_poses_are_the_oxts_poses_in_the_devkits_pose_frame(source):
    """The devkit's documented relation poses.txt = OXTS pose @ diag(1, -1, -1) (postprocessPoses), here
    through the fixture's stated world <- Mercator alignment (real poses.txt come from a localisation)."""
    oxts = source.root / f"data_poses_oxts/{kf.DRIVE}/oxts/data"
    lines = {int(row[0]): np.vstack([row[1:].reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
             for row in np.loadtxt(source.root / POSES)}
    # the OXTS samples are 4 ms after the triggers: move the poses there along the known motion
    compared = 0
    for frame, T_world_pose in lines.items():
        if frame in kf.NO_OXTS:
            continue
        at_sample = source.T_world_vehicle(source.oxts_t[frame:frame + 1])[0]
        from_oxts = source.T_world_mercator @ _oxts_pose(np.loadtxt(oxts / f"{frame:010d}.txt")) @ F
        expected = at_sample @ F
        assert np.degrees(rotation_angle(from_oxts[None], expected[None])[0]) < 1e-6
        assert np.linalg.norm(from_oxts[:3, 3] - expected[:3, 3]) < 1e-3
        moved = np.linalg.inv(source.T_world_vehicle(source.frame_t[frame:frame + 1])[0]) @ at_sample
        np.testing.assert_allclose(T_world_pose @ F @ moved @ F, expected, atol=1e-6)
        compared += 1
    assert compared == 6


def _curl(points: np.ndarray, r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The devkit's CurlVelodyneData (accumuLaser/src/utils.cpp), transcribed: a point at azimuth az is
    rotated by s r (Rodrigues) and moved by s t, s = az / (2 pi)."""
    s = 0.5 * np.arctan2(points[:, 1], points[:, 0]) / np.pi
    return Rotation.from_rotvec(s[:, None] * r).apply(points) + s[:, None] * t


def test_the_curl_transcription_on_a_hand_case():
    r, t = np.array([0.0, 0.0, 0.2]), np.array([1.0, 0.0, 0.0])
    # az = 90 deg: s = 1/4, rotated by 0.05 rad about z, moved by 0.25 m in x; az = 0: unchanged
    out = _curl(np.array([[0.0, 10.0, 1.0], [10.0, 0.0, -1.0]]), r, t)
    np.testing.assert_allclose(out[0], [-10 * np.sin(0.05) + 0.25, 10 * np.cos(0.05), 1.0], atol=1e-12)
    np.testing.assert_allclose(out[1], [10.0, 0.0, -1.0], atol=1e-12)


def test_point_times_are_those_the_devkits_curl_implies(imported, source):
    """The devkit deskews a scan into its trigger pose by the curl with the motion to the previous
    frame's pose (CurlParametersFromPoses); the drive's point times deskewed by xdmap.motion must land
    the points where the curl puts them."""
    from xdmap.motion import PoseTrack, compensate

    report, drive = imported
    lines = {int(row[0]): np.vstack([row[1:].reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
             for row in np.loadtxt(source.root / POSES)}
    T_pose_velo = kf.T_POSE_CAM00 @ np.linalg.inv(kf.T_VELO_CAM00)
    track = PoseTrack(report.t, report.T_world_vehicle, margin_s=0.1)
    for frame in (3, 4, 9):
        if frame not in report.frames or frame - 1 not in lines:
            continue
        delta = np.linalg.inv(T_pose_velo) @ np.linalg.inv(lines[frame]) @ lines[frame - 1] @ T_pose_velo
        raw = np.fromfile(source.root / f"data_3d_raw/{kf.DRIVE}/velodyne_points/data/{frame:010d}.bin",
                          "<f4").reshape(-1, 4)[:, :3].astype(np.float64)
        curled = _curl(raw, Rotation.from_matrix(delta[:3, :3]).as_rotvec(), delta[:3, 3])
        scan = drive.scan(frame)
        # the curl's fraction s is the time before the trigger in sweeps: t = t_trigger - s * sweep
        s = 0.5 * np.arctan2(raw[:, 1], raw[:, 0]) / np.pi
        np.testing.assert_allclose(scan.t, drive.trigger_time(frame) - s * report.sweep_period_s, atol=1e-9)
        ours = compensate(scan.xyz, scan.t, drive.trigger_time(frame), track, drive.meta.T_vehicle_lidar)
        # the curl scales rotation and translation apart (first order): it is off by up to angle x distance
        # of the frame's motion, 0.004 rad x 0.8 m = 3.2 mm, from the exact constant-velocity motion
        bound = np.linalg.norm(Rotation.from_matrix(delta[:3, :3]).as_rotvec()) * np.linalg.norm(delta[:3, 3])
        assert 1e-3 < bound < 4e-3 and np.abs(ours - curled).max() < bound


def test_gnss_fixes_lie_on_the_poses(imported, source):
    report, drive = imported
    gnss = drive.gnss
    expected_t = np.delete(source.oxts_t, kf.NO_OXTS)
    np.testing.assert_allclose(gnss["t"], expected_t, atol=1e-9)
    true = source.T_world_vehicle(gnss["t"].to_numpy())[:, :3, 3]
    assert np.linalg.norm(gnss[["x", "y", "z"]].to_numpy() - true, axis=1).max() < 0.01
    assert report.gnss.pairs == 7 and report.gnss.rms_m < 0.005  # OXTS samples inside the posed span
    assert abs(se3.yaw_of(report.gnss.T) - kf.ALIGN_YAW) < 1e-3
    assert np.all(gnss["sigma_xy"] == SIGMA_XY_FLOOR_M) and np.all(gnss["sigma_z"] == 2 * SIGMA_XY_FLOOR_M)


def test_odometry_increments_are_the_true_motion(imported, source):
    _, drive = imported
    odo = drive.odometry
    t = source.oxts_t
    pairs = [(k, k + 1) for k in range(kf.N_FRAMES - 1) if k not in kf.NO_OXTS and k + 1 not in kf.NO_OXTS]
    np.testing.assert_allclose(odo["t0"], t[[a for a, _ in pairs]], atol=1e-9)
    np.testing.assert_allclose(odo["t1"], t[[b for _, b in pairs]], atol=1e-9)
    rel = se3.from_xyz_quat(odo[["dx", "dy", "dz"]].to_numpy(), odo[["qx", "qy", "qz", "qw"]].to_numpy())
    T = source.T_world_vehicle(t)
    true = np.stack([np.linalg.inv(T[a]) @ T[b] for a, b in pairs])
    err_t, err_r = se3.relative_error(rel, true)
    assert err_t.max() < 1e-6 and err_r.max() < 1e-8
    assert np.abs(odo["dx"] - 0.8).max() < 1e-3  # 8 m/s for 0.1 s
    np.testing.assert_allclose(odo["sigma_trans"], SIGMA_VEL_FLOOR_MPS * 0.1)
    np.testing.assert_allclose(odo["sigma_rot"], np.radians(0.2) * 0.1)


def test_the_attitude_is_the_oxts_tilt(imported, source):
    """attitude.parquet: the OXTS roll and pitch of every sample, the vehicle's true tilt."""
    _, drive = imported
    att = drive.attitude
    np.testing.assert_allclose(att["t"], np.delete(source.oxts_t, kf.NO_OXTS), atol=1e-9)
    _, pitch, roll = Rotation.from_matrix(source.T_world_vehicle(att["t"].to_numpy())[:, :3, :3]).as_euler("ZYX").T
    np.testing.assert_allclose(att["roll"], roll, atol=1e-9)
    np.testing.assert_allclose(att["pitch"], pitch, atol=1e-9)
    assert np.all(att["sigma"] == SIGMA_TILT_RAD) and np.all(np.abs(roll) > 0.005)  # the fixture drives tilted


def test_truth_objects_sit_at_the_boxes_with_our_classes(imported, source):
    _, drive = imported
    objects = drive.truth_objects()
    assert len(objects) == 4 and objects["id"].tolist() == [1, 2, 3, 4]
    by_instance = objects.set_index("instance")
    for name, want in source.objects.items():
        row = by_instance.loc[want["instance"]]
        assert row["kind"] == want["kind"] and row["shape"] == want["shape"], name
        assert row["label"] == labels.KINDS[want["kind"]][0]
        for key in ("x", "y", "z", "radius", "height", "width", "yaw"):
            if key in want:
                assert row[key] == pytest.approx(want[key], abs=1e-6), (name, key)
    assert {labels.class_name(c) for c in objects["label"]} == {"pole", "traffic_light", "traffic_sign"}


def test_map_quality_scores_a_real_drive_against_its_annotations(imported):
    report, drive = imported
    objects = drive.truth_objects()
    rows = []
    for k, o in objects.iterrows():
        plate = o["kind"] == "sign"
        rows.append({"element": k, "class": int(o["label"]), "shape": "rectangle" if plate else "cylinder",
                     "x": o["x"] + 0.02, "y": o["y"], "z": o["z"], "radius": o["radius"], "height": o["height"],
                     "width": o["width"], "yaw": o["yaw"], "detections": []})
    table = pd.DataFrame(rows).reindex(columns=artifacts.MAP.names)
    xyz, q = se3.to_xyz_quat(report.T_world_vehicle)
    est = pd.DataFrame({"frame": report.frames, "t": report.t, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                        "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
    counts, errors = map_quality(drive, table, artifacts.DETECTIONS.empty(), est)
    assert set(counts["frame"]) == {"global"} and set(errors["frame"]) == {"global"}
    assert counts.set_index("class")["truth"].to_dict() == {"pole": 2, "traffic_light": 1, "traffic_sign": 1}
    assert (counts["matched"] == counts["truth"]).all()
    np.testing.assert_allclose(errors["position_m"], 0.02, atol=1e-9)
    assert errors["shape_ok"].isna().all()  # the sign's outline is not annotated


# --------------------------------------------------------------------------- variants of the layout


def test_oxts_under_data_poses_and_a_frame_range(copy, tmp_path, source):
    shutil.move(copy / "data_poses_oxts" / kf.DRIVE / "oxts", copy / "data_poses" / kf.DRIVE / "oxts")
    report = import_kitti360(copy, kf.DRIVE, tmp_path / "part", "k360_part", frames=(3, 6))
    assert report.frames.tolist() == [3, 4, 5, 6] and report.interpolated.tolist() == [False, False, True, False]
    drive = RawDrive.open(tmp_path / "part", deep=True)
    assert len(drive.truth_objects()) == 4
    assert drive.gnss["t"].iloc[0] >= source.frame_t[3] - GNSS_MARGIN_S


def test_no_box_xml_writes_no_truth(copy, tmp_path):
    shutil.rmtree(copy / "data_3d_bboxes")
    report = import_kitti360(copy, kf.DRIVE, tmp_path / "plain", "plain")
    assert report.n_objects == -1 and not (tmp_path / "plain" / "truth").exists()
    assert not RawDrive.open(tmp_path / "plain").has_truth_objects


def test_sweep_period_shrinks_to_the_shortest_trigger_interval():
    assert sweep_period(np.array([0.0, 0.1, 0.2, 0.3])) == 0.1
    assert sweep_period(np.array([0.0, 0.1, 0.199, 0.3])) == pytest.approx(0.099)


def test_twist_exponential_and_level_velocity():
    rng = np.random.default_rng(3)
    v, w = rng.normal(0, 1, (5, 3)), rng.normal(0, 0.5, (5, 3))
    for k in range(5):
        xi = np.zeros((4, 4))
        xi[:3, :3] = np.array([[0, -w[k, 2], w[k, 1]], [w[k, 2], 0, -w[k, 0]], [-w[k, 1], w[k, 0], 0]])
        xi[:3, 3] = v[k]
        np.testing.assert_allclose(se3.exp(v[k:k + 1], w[k:k + 1])[0], expm(xi), atol=1e-12)
    np.testing.assert_allclose(se3.exp(v[:1], np.zeros((1, 3)))[0, :3, 3], v[0], atol=1e-15)
    # pitched 5 deg nose down driving along the slope: the level velocity has a downward part
    oxts = pd.DataFrame({"roll": [0.0], "pitch": [np.radians(5.0)], "vf": [np.cos(np.radians(5.0))], "vl": [0.0],
                         "vu": [-np.sin(np.radians(5.0))]})
    np.testing.assert_allclose(body_velocity(oxts)[0], [1.0, 0.0, 0.0], atol=1e-12)


# --------------------------------------------------------------------------- refusals


def _replace_line(path: Path, index: int, mutate) -> None:
    lines = path.read_text().splitlines()
    lines[index] = mutate(lines[index])
    path.write_text("\n".join(lines) + "\n")


def _token(line: str, index: int, value: str) -> str:
    tokens = line.split()
    tokens[index] = value
    return " ".join(tokens)


def _drop_element(xml: Path, name: str) -> None:
    text = xml.read_text()
    start = text.index(f"<{name}>")
    xml.write_text(text[:start] + text[text.index(f"</{name}>", start) + len(name) + 3:])


def _scaled_rotation(line: str) -> str:
    v = np.array(line.split(), float).reshape(3, 4)
    v[:, :3] *= 1.01
    return " ".join(f"{x:.12g}" for x in v.ravel())


def _flipped(text: str, left: bool) -> str:
    """12 numbers of a 3x4 [R | t] in the other pose axes: F @ T (left) or T @ F, F = diag(1, -1, -1)."""
    T = np.vstack([np.array(text.split(), float).reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
    return " ".join(f"{x:.12g}" for x in (F @ T if left else T @ F)[:3].ravel())


def _rotate_oxts(root: Path) -> None:
    """Every OXTS packet's body rates and velocities as if its body frame were the pose frame (x forward,
    y right, z down): y and z components negated."""
    folder = root / f"data_poses_oxts/{kf.DRIVE}/oxts/data"
    names = list(OXTS_FIELDS)
    for path in sorted(folder.iterdir()):
        tokens = path.read_text().split()
        for name in ("vl", "vu", "wy", "wz", "wl", "wu"):
            tokens[names.index(name)] = repr(-float(tokens[names.index(name)]))
        path.write_text(" ".join(tokens) + "\n")


BAD = {
    "missing calibration file": (lambda r: (r / "calibration/calib_cam_to_velo.txt").unlink(),
                                 "calibration/calib_cam_to_velo.txt", "<file>", ["an existing file", "no such file"]),
    "calibration line of 11 numbers": (lambda r: _replace_line(r / "calibration/calib_cam_to_pose.txt", 0,
                                                               lambda s: " ".join(s.split()[:-1])),
                                       "calibration/calib_cam_to_pose.txt", "image_00", ["12 numbers", "11 values"]),
    "calibration value not a number": (lambda r: _replace_line(r / "calibration/perspective.txt", 9,
                                                               lambda s: _token(s, 3, "abc")),
                                       "calibration/perspective.txt", "P_rect_00", ["value 3 = 'abc'"]),
    "calibration key missing": (lambda r: _replace_line(r / "calibration/perspective.txt", 8, lambda s: ""),
                                "calibration/perspective.txt", "R_rect_00", ["a line 'R_rect_00: numbers'"]),
    "calibration not a rotation": (lambda r: _replace_line(r / "calibration/calib_cam_to_velo.txt", 0,
                                                           _scaled_rotation),
                                   "calibration/calib_cam_to_velo.txt", "values", ["a rotation", "R^T R = I"]),
    "calibration of a z-up pose frame": (lambda r: _replace_line(r / "calibration/calib_cam_to_pose.txt", 0,
                                                                 lambda s: "image_00: " + _flipped(s[10:], left=True)),
                                         "calibration/calib_cam_to_pose.txt", "image_00",
                                         ["a Velodyne upright", "x forward, y right, z down", "-1.000"]),
    "poses.txt in a z-up pose frame": (lambda r: _replace_line(r / POSES, 0, lambda s: s.split()[0] + " "
                                                               + _flipped(" ".join(s.split()[1:]), left=False)),
                                       POSES, "line 1: r33", ["a pose frame with z down", "r33 < 0"]),
    "OXTS rates of another body frame": (lambda r: _rotate_oxts(r), f"data_poses_oxts/{kf.DRIVE}/oxts/data",
                                         "wx, wy, wz, vf, vl, vu", ["increments that agree with", POSES,
                                                                    "a median of 0.4584 deg", "yaw the other way in 5 of 5"]),
    "bin size not a multiple of 16": (lambda r: (r / BIN).write_bytes((r / BIN).read_bytes() + b"\0\0\0\0"),
                                      BIN, "<file>", ["multiple of 16 bytes", f"found {64 * 512 * 16 + 4} bytes"]),
    "poses.txt token not a number": (lambda r: _replace_line(r / POSES, 1, lambda s: _token(s, 2, "abc")),
                                     POSES, "line 2: r12", ["a finite number", "'abc'"]),
    "poses.txt line too short": (lambda r: _replace_line(r / POSES, 0, lambda s: " ".join(s.split()[:9])),
                                 POSES, "line 1", ["13 numbers", "9 values"]),
    "poses.txt frames not increasing": (lambda r: _replace_line(r / POSES, 2, lambda s: _token(s, 0, "3")),
                                        POSES, "line 3: frame", ["strictly increasing", "3 after 3"]),
    "timestamp malformed": (lambda r: _replace_line(r / f"data_3d_raw/{kf.DRIVE}/velodyne_points/timestamps.txt", 3,
                                                    lambda s: s.replace(".", ",")),
                            f"data_3d_raw/{kf.DRIVE}/velodyne_points/timestamps.txt", "line 4",
                            ["YYYY-MM-DD HH:MM:SS.fffffffff"]),
    "oxts value not a number": (lambda r: _replace_line(r / f"data_poses_oxts/{kf.DRIVE}/oxts/data/0000000003.txt",
                                                        0, lambda s: _token(s, 0, "north")),
                                f"data_poses_oxts/{kf.DRIVE}/oxts/data/0000000003.txt", "values: lat",
                                ["a finite number", "'north'"]),
    "box without semanticId": (lambda r: _drop_element(r / f"data_3d_bboxes/train/{kf.DRIVE}.xml", "semanticId"),
                               f"data_3d_bboxes/train/{kf.DRIVE}.xml", "object1 (element 0).semanticId",
                               ["an element <semanticId>"]),
    "box transform data short": (lambda r: (r / f"data_3d_bboxes/train/{kf.DRIVE}.xml").write_text(
        (r / f"data_3d_bboxes/train/{kf.DRIVE}.xml").read_text().replace("<rows>4</rows>", "<rows>5</rows>", 1)),
        f"data_3d_bboxes/train/{kf.DRIVE}.xml", "object1 (element 0).transform.data", ["20 numbers", "16 values"]),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_source_data_is_refused_naming_file_and_field(copy, tmp_path, case):
    mutate, file, field, fragments = BAD[case]
    mutate(copy)
    with pytest.raises(Kitti360Error) as info:
        import_kitti360(copy, kf.DRIVE, tmp_path / "out", "bad")
    err = info.value
    assert (err.file, err.field) == (file, field), str(err)
    assert str(err).startswith(f"{file}: field '{field}': expected ")
    for fragment in fragments:
        assert fragment in str(err), str(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["KITTI-360"]  # nothing written


def test_reflectance_outside_the_unit_range_is_clipped_and_counted(copy, tmp_path):
    """The devkit states no reflectance range; the contract wants [0, 1]: clipped, counted, warned."""
    points = np.fromfile(copy / BIN, "<f4").reshape(-1, 4)
    points[:3, 3] = [2.5, -0.25, 1.0]
    points.tofile(copy / BIN)
    report = import_kitti360(copy, kf.DRIVE, tmp_path / "out", "clipped")
    assert report.reflectance_clipped == 2 and report.record(kf.DRIVE)["reflectance_clipped"] == 2
    intensity = RawDrive.open(tmp_path / "out").scan(3).intensity
    assert intensity.min() >= 0.0 and intensity.max() <= 1.0


def test_cam_to_velo_in_three_lines_of_four_is_read_as_the_devkit_reads_it(copy, tmp_path):
    path = copy / "calibration/calib_cam_to_velo.txt"
    values = path.read_text().split()
    path.write_text("\n".join(" ".join(values[4 * k:4 * k + 4]) for k in range(3)) + "\n")
    np.testing.assert_allclose(read_calibration(copy).T_velo_cam00, kf.T_VELO_CAM00, atol=1e-9)


def test_the_odometry_agrees_with_the_poses(imported):
    report, _ = imported
    check = report.odometry
    # the OXTS pairs 2-3, 3-4, 4-5, 5-6, 6-7 lie inside the posed span (8 has no sample)
    assert check.increments == 5 and check.turning == 5 and check.yaw_sign_disagreements == 0
    # the goal is <= 0.01 deg; the 1.5 mm is poses.txt's chord across the skipped frames 5 and 7
    assert check.median_deg < 1e-6 and check.median_m < 2e-3


def test_the_numbers_of_the_readmes_smoke_procedure(imported):
    """What the README's first-ten-frames procedure reads off a real import, on the fixture."""
    report, _ = imported
    record = report.record(kf.DRIVE)
    assert record["image_offset_ms"] == pytest.approx(kf.IMAGE_OFFSET_NS / 1e6, abs=1e-6)
    assert record["reflectance_clipped"] == 0 and record["odometry_median_deg"] < 0.01


def test_command_line(source, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main([str(source.root), kf.DRIVE, str(out), "--sequence", "cli", "--first", "4", "--last", "6"]) == 0
    assert RawDrive.open(out, deep=True).frames["frame"].tolist() == [4, 5, 6]
    assert "wrote 3 frames" in capsys.readouterr().out
    assert main([str(tmp_path / "nowhere"), kf.DRIVE, str(tmp_path / "x"), "--sequence", "x"]) == 1
    assert "calibration/calib_cam_to_pose.txt: field '<file>'" in capsys.readouterr().err
