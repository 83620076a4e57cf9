"""Pose estimation: wheel chaining, LiDAR odometry on a simulated drive, GTSAM fusion, quality."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import REPO
from xdmap import artifacts
from xdmap.config import load_config
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.poses import graph
from xdmap.poses.estimate import PoseParams, estimate_poses
from xdmap.poses.lidar_odometry import LIDAR, WHEEL, IcpParams, LidarOdometry
from xdmap.poses.quality import GOALS, align_rigid, pose_quality, quality_table
from xdmap.poses.table import load_poses
from xdmap.poses.wheel import WheelOdometry


def _curve(n=200, dt=0.1, speed=10.0, yaw_rate=0.15):
    t = 0.05 + dt * np.arange(n)
    yaw = yaw_rate * t
    xy = np.stack([np.sin(yaw), 1 - np.cos(yaw)], axis=1) * speed / yaw_rate + [100.0, 50.0]
    return t, se3.from_xyz_yaw(np.c_[xy, np.zeros(n)], yaw)


def _increments(t, T):
    rel = se3.compose(se3.inverse(T[:-1]), T[1:])
    xyz, q = se3.to_xyz_quat(rel)
    return pd.DataFrame({"t0": t[:-1], "t1": t[1:], "dx": xyz[:, 0], "dy": xyz[:, 1], "dz": xyz[:, 2],
                         "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
                         "sigma_trans": 0.002, "sigma_rot": 0.0002})


def test_wheel_odometry_chains_increments_and_refuses_gaps():
    t, T = _curve(50)
    table = _increments(t, T)
    wheel = WheelOdometry(table)
    rel = wheel.relative(t[3], t[10])
    assert np.allclose(rel.T, se3.compose(se3.inverse(T[3]), T[10]), atol=1e-9)
    assert rel.sigma_trans == pytest.approx(0.002 * np.sqrt(7))
    gapped = WheelOdometry(table.drop(index=[20, 21]).reset_index(drop=True))
    assert gapped.relative(t[15], t[25]) is None  # across the gap the wheels know nothing
    assert gapped.relative(t[23], t[30]) is not None
    bad = table.copy()
    bad.loc[7, "dx"] = np.nan
    with pytest.raises(ValueError, match="odometry.parquet: 1 increment.*row 7"):
        WheelOdometry(bad)


def _gnss(t_fix, T_track_t, T_track, rng, sigma=0.3, bias=0.0):
    xyz = np.stack([np.interp(t_fix, T_track_t, T_track[:, i, 3]) for i in range(3)], axis=1)
    noise = rng.normal(0, sigma, xyz.shape) + bias
    return pd.DataFrame({"t": t_fix, "x": xyz[:, 0] + noise[:, 0], "y": xyz[:, 1] + noise[:, 1],
                         "z": xyz[:, 2] + noise[:, 2], "sigma_xy": sigma, "sigma_z": sigma})


def _motions(T, rng, sigma_t=0.002, sigma_r=1e-4):
    rel = se3.compose(se3.inverse(T[:-1]), T[1:])
    noisy = [r @ se3.from_xyz_yaw(rng.normal(0, sigma_t, 3), rng.normal(0, sigma_r)) for r in rel]
    return [graph.Motion(m, sigma_t, sigma_r) for m in noisy]


def test_fusion_recovers_a_curve_from_noisy_gnss_and_odometry():
    rng = np.random.default_rng(1)
    t, T = _curve()
    fine_t, fine_T = _curve(2000, dt=0.01)
    gnss = _gnss(np.arange(0.0, t[-1], 0.1), fine_t, fine_T, rng)
    params = graph.FusionParams(gnss_bias_sigma_m=0.0, level_sigma_deg=0.2)
    fused = graph.fuse(t, _motions(T, rng), gnss, params)
    q = pose_quality(fused.T, T)
    # fixes are off by 0.3 m * sqrt(3) ~ 0.5 m each; together with the odometry's shape far less
    assert q["ate_trans_rmse_m"] < 0.1
    assert q["rpe_trans_rmse_m"] < 0.02 and q["rpe_rot_rmse_deg"] < 0.05  # 2 mm random error per step
    assert fused.frames_without_gnss == 0 and fused.n_gnss_factors == len(gnss)
    sig_t, _ = graph.world_sigmas(fused.T, fused.covariance)
    assert 0.005 < np.median(sig_t[:, 0]) < 0.1


def test_a_gnss_outage_is_bridged_by_odometry_and_shows_in_the_sigmas():
    rng = np.random.default_rng(2)
    t, T = _curve()
    fine_t, fine_T = _curve(2000, dt=0.01)
    fix_t = np.arange(0.0, t[-1], 0.1)
    fix_t = fix_t[(fix_t < 8.0) | (fix_t > 12.0)]  # 4 s without GNSS
    motions = _motions(T, rng, sigma_t=0.02, sigma_r=2e-3)  # poor odometry, so that the gap shows
    fused = graph.fuse(t, motions, _gnss(fix_t, fine_t, fine_T, rng), graph.FusionParams(gnss_bias_sigma_m=0))
    # the last fix before the outage is at 7.9 s, the first after it at 12.1 s
    assert fused.frames_without_gnss == int(((t > 7.9 + 0.5) & (t < 12.1 - 0.5)).sum())
    sig_t, _ = graph.world_sigmas(fused.T, fused.covariance)
    gap = (t > 9.5) & (t < 10.5)
    assert sig_t[gap, :2].mean() > 1.5 * sig_t[(t > 14) & (t < 16), :2].mean()
    assert pose_quality(fused.T, T)["ate_trans_rmse_m"] < 0.3


def test_fusion_with_a_bias_state_follows_the_odometry_not_the_bias():
    """A bias that drifts by 1 m over the drive: treated as white noise it bends the trajectory; the
    Gauss-Markov bias state absorbs it and the shape stays the odometry's."""
    rng = np.random.default_rng(3)
    t, T = _curve()
    fine_t, fine_T = _curve(2000, dt=0.01)
    fix_t = np.arange(0.0, t[-1], 0.1)
    gnss = _gnss(fix_t, fine_t, fine_T, rng, sigma=0.1)
    gnss["x"] += np.linspace(0.0, 1.0, len(fix_t))  # a slow wander
    motions = _motions(T, rng)
    white = pose_quality(graph.fuse(t, motions, gnss, graph.FusionParams(gnss_bias_sigma_m=0)).T, T)
    biased = pose_quality(graph.fuse(t, motions, gnss, graph.FusionParams(gnss_bias_sigma_m=0.5, gnss_bias_tau_s=60)).T, T)
    assert biased["ate_aligned_trans_rmse_m"] < 0.5 * white["ate_aligned_trans_rmse_m"]
    assert biased["rpe_trans_rmse_m"] < white["rpe_trans_rmse_m"]


def test_fusion_without_gnss_during_the_drive_is_an_error():
    t, T = _curve(30)
    gnss = pd.DataFrame({"t": [100.0], "x": [0.0], "y": [0.0], "z": [0.0], "sigma_xy": [0.3], "sigma_z": [0.3]})
    with pytest.raises(ValueError, match="gnss.parquet: fewer than 2 frames have a GNSS fix"):
        graph.fuse(t, _motions(T, np.random.default_rng(0)), gnss, graph.FusionParams())


def test_fusion_with_a_single_gnss_fix_is_an_error_naming_the_file():
    """Many frames lie within 1 s of one fix: a position, but no heading; GTSAM would fail with
    an 'Indeterminate linear system' instead."""
    t, T = _curve(30)
    gnss = pd.DataFrame({"t": [float(t[len(t) // 2])], "x": [0.0], "y": [0.0], "z": [0.0], "sigma_xy": [0.3],
                         "sigma_z": [0.3]})
    with pytest.raises(ValueError, match="gnss.parquet: the frames' GNSS fixes within 1 s are 1 distinct fix"):
        graph.fuse(t, _motions(T, np.random.default_rng(0)), gnss, graph.FusionParams())


def test_quality_known_answers():
    t, T = _curve(100)
    q = pose_quality(T, T)
    assert q["ate_trans_rmse_m"] == 0 and q["rpe_trans_rmse_m"] < 1e-9 and q["rpe_rot_rmse_deg"] < 1e-6
    shifted = se3.make(np.eye(3), [0.3, -0.4, 0.0]) @ T  # a constant offset of 0.5 m
    q = pose_quality(shifted, T)
    assert q["ate_trans_rmse_m"] == pytest.approx(0.5)
    assert q["ate_aligned_trans_rmse_m"] < 1e-9 and q["rpe_trans_rmse_m"] < 1e-9
    path = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1))]
    assert q["rpe_pairs"] == int((path + 10.0 <= path[-1]).sum())
    R = se3.from_xyz_yaw(np.zeros(3), 0.3)
    assert np.allclose(align_rigid(T[:, :3, 3], se3.apply(R, T[:, :3, 3])), R)
    table = quality_table({"a": {**pose_quality(shifted, T), "median_sigma_xy_m": 0.1},
                           "b": {**pose_quality(T, T), "median_sigma_xy_m": 0.2}})
    assert table.iloc[-1]["sequence"] == "all"
    assert table.iloc[-1]["ate_trans_rmse_m"] == pytest.approx(np.sqrt(0.25 / 2))
    assert list(table["ate_trans_rmse_m_meets_goal"]) == [False, True, False]


@pytest.fixture(scope="module")
def odometry_run(ci_drive):
    drive = RawDrive.open(ci_drive)
    wheel = WheelOdometry(drive.odometry)
    odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s, wheel, IcpParams())
    steps = []
    for frame, t in zip(drive.frames["frame"][:20], drive.frames["t"][:20]):
        scan = drive.scan(int(frame))
        steps.append(odometry.step(scan.xyz, scan.t, float(t)))
    return drive, wheel, steps


def test_lidar_odometry_beats_the_wheels_on_a_simulated_drive(odometry_run):
    drive, wheel, steps = odometry_run
    assert steps[0] is None and all(s.source == LIDAR for s in steps[1:])
    t = drive.frames["t"].to_numpy()[:20]
    _, T_true = RawDrive.poses_matrix(drive.truth_poses().iloc[:20])
    true_rel = se3.compose(se3.inverse(T_true[:-1]), T_true[1:])
    lidar_t, lidar_r = se3.relative_error(np.stack([s.T for s in steps[1:]]), true_rel)
    wheel_t, _ = se3.relative_error(np.stack([wheel.relative(a, b).T for a, b in zip(t[:-1], t[1:])]), true_rel)
    assert np.median(lidar_t) < 0.01 and np.degrees(np.median(lidar_r)) < 0.05
    assert np.median(lidar_t) < np.median(wheel_t)  # the wheels have a 1 % scale error


def test_an_empty_scan_falls_back_to_the_wheels(ci_drive):
    drive = RawDrive.open(ci_drive)
    wheel = WheelOdometry(drive.odometry)
    odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s, wheel, IcpParams())
    t = drive.frames["t"].to_numpy()
    first = drive.scan(0)
    odometry.step(first.xyz, first.t, float(t[0]))
    step = odometry.step(np.zeros((0, 3), np.float32), np.zeros(0), float(t[1]))
    assert step.source == WHEEL and np.isnan(step.fitness)
    assert np.allclose(step.T, wheel.relative(t[0], t[1]).T)
    assert odometry.counts[WHEEL] == 1


def test_estimate_poses_writes_the_documented_table(ci_drive, tmp_path):
    drive = RawDrive.open(ci_drive)
    table = estimate_poses(drive, PoseParams())
    assert list(table.columns) == artifacts.POSES.names and len(table) == len(drive.frames)
    assert (table["motion"].iloc[1:] == LIDAR).all() and table["motion"].iloc[0] == "start"
    _, T_est = RawDrive.poses_matrix(table)
    _, T_true = RawDrive.poses_matrix(drive.truth_poses())
    q = pose_quality(T_est, T_true)
    # the goals (RPE over 10 m); ATE only after alignment: the GNSS bias (0.5 m sigma) is in the absolute error
    assert q["rpe_trans_rmse_m"] <= GOALS["rpe_trans_rmse_m"] and q["rpe_rot_rmse_deg"] <= GOALS["rpe_rot_rmse_deg"]
    assert q["ate_aligned_trans_rmse_m"] <= GOALS["ate_trans_rmse_m"] and q["ate_trans_rmse_m"] < 2.0
    path = tmp_path / "poses.parquet"
    artifacts.POSES.save(path, table, sequence="ci_a")
    poses = load_poses(path, sequence="ci_a")
    assert poses.sequence == "ci_a" and np.allclose(poses.track.at(table["t"].to_numpy()), T_est)


def _planes_scene(rng, n=3000):
    """Points on a floor and two walls (the three constrain all six degrees of freedom), normals."""
    floor = np.c_[rng.uniform(-20, 20, (n, 2)), np.zeros(n)]
    wall_x = np.c_[np.full(n, 12.0), rng.uniform(-20, 20, n), rng.uniform(0, 5, n)]
    wall_y = np.c_[rng.uniform(-20, 20, n), np.full(n, -9.0), rng.uniform(0, 5, n)]
    points = np.concatenate([floor, wall_x, wall_y])
    normals = np.repeat(np.eye(3)[[2, 0, 1]], n, axis=0)
    return points, normals


def test_point_to_plane_icp_recovers_a_known_motion():
    from xdmap.poses import icp
    rng = np.random.default_rng(3)
    points, normals = _planes_scene(rng)
    target = icp.Target.of(points, normals)
    truth = se3.compose(se3.from_xyz_yaw(np.array([[0.4, -0.3, 0.05]]), np.array([0.03])))[0]
    source = se3.apply(se3.inverse(truth), points[rng.permutation(len(points))[:4000]])
    result = icp.point_to_plane(source, target, np.eye(4), max_correspondence_m=1.0, robust_kernel_m=0.2,
                                max_iterations=30)
    dt, dr = se3.relative_error(result.T[None], truth[None])
    assert dt[0] < 1e-6 and dr[0] < 1e-8
    assert result.fitness == 1.0 and result.inlier_rmse < 0.2 and 1 < result.iterations < 30


def test_icp_reports_the_fitness_of_the_correspondences_of_its_last_update():
    """A converged update (< converged_m, < converged_deg) ends the loop without a new search, so
    the fitness and RMSE are those of the correspondences before it: within the update's
    0.5 mm of a search at the result."""
    from xdmap.poses import icp

    rng = np.random.default_rng(3)
    ground = np.c_[rng.uniform(-20, 20, (3000, 2)), np.zeros(3000)]
    wall = np.c_[rng.uniform(-20, 20, 1500), np.full(1500, 8.0), rng.uniform(0, 4, 1500)]
    side = np.c_[np.full(1500, -6.0), rng.uniform(-20, 20, 1500), rng.uniform(0, 4, 1500)]
    points = np.vstack([ground, wall, side])
    normals = np.repeat([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]], [3000, 1500, 1500], axis=0)
    target = icp.Target.of(points, normals)
    truth = se3.from_xyz_yaw(np.array([[0.3, 0.2, 0.0]]), np.array([0.02]))[0]
    source = se3.apply(se3.inverse(truth), points[rng.permutation(len(points))[:3000]]) + rng.normal(0, 0.01, (3000, 3))
    result = icp.point_to_plane(source, target, np.eye(4), 1.0, 0.2, 30)
    _, _, fitness, rmse = icp._score(target, se3.apply(result.T, source), 1.0)
    assert 1 < result.iterations < 30
    assert abs(result.fitness - fitness) < 1e-3 and abs(result.inlier_rmse - rmse) < 5e-4


def test_a_normal_is_refitted_only_while_scans_touch_its_voxel():
    """Normals are due every refit_scans scans, but one whose voxel the newest scan does not touch
    keeps its value (its mean has not moved) until a scan touches it again."""
    from xdmap.poses.lidar_odometry import LocalMap

    rng = np.random.default_rng(4)
    def patch(x0):  # a 2 x 2 m patch of ground, 1 cm noise
        return np.c_[rng.uniform(x0, x0 + 2, (800, 2)), rng.normal(0, 0.01, 800)]
    local = LocalMap(0.25, 10, 1.2, refit_scans=2)
    local.add(patch(0.0))
    first = local.target()
    keys_a = local.normal_keys[first.points[:, 0] < 5]
    for k in range(3):  # three scans of another patch: a's normals fall due, but no scan touches a
        local.add(patch(10.0))
        t = local.target()
        assert np.array_equal(t.normals[np.isin(local.normal_keys, keys_a)], first.normals[first.points[:, 0] < 5]), k
    a = np.isin(local.normal_keys, keys_a)
    assert (local.normal_due[a] <= local.added).all()  # due, and kept
    local.add(patch(0.0))  # a touched again: its due normals are refitted
    local.target()
    a = np.isin(local.normal_keys, keys_a)
    assert (local.normal_due[a] > local.added).all()


def _ci_target_and_source(drive):
    """The map of scan 5 (normals fitted in it) and scan 6's voxel means, as the odometry builds them."""
    from xdmap.poses.lidar_odometry import LocalMap, downsample
    p = IcpParams()
    sweep = drive.meta.lidar.sweep_period_s
    local = LocalMap(p.voxel_m, p.local_map_scans, p.normal_radius_m, p.normal_refit_scans)
    scan5, scan6 = drive.scan(5), drive.scan(6)
    local.add(downsample(scan5.xyz, scan5.t, p.voxel_m, sweep)[0])
    return local.target(), downsample(scan6.xyz, scan6.t, p.voxel_m, sweep)[0]


def test_point_to_plane_icp_is_bitwise_repeatable(ci_drive):
    """Open3D's registration sums over threads in varying order (four calls, four results);
    odometry chains those bits into every pose, so two runs of a drive must use this ICP."""
    from xdmap.poses import icp
    drive = RawDrive.open(ci_drive)
    target, source = _ci_target_and_source(drive)
    results = [icp.point_to_plane(source, target, np.eye(4), 1.0, 0.2, 30).T.tobytes() for _ in range(4)]
    assert len(set(results)) == 1


def test_the_whole_lidar_odometry_is_bitwise_repeatable(ci_drive):
    """Two runs over the same frames give the same steps, byte for byte (downsampling, map,
    normals, ICP and the pose chain together)."""
    drive = RawDrive.open(ci_drive)
    scans = [(drive.scan(int(f)), float(t)) for f, t in zip(drive.frames["frame"][:12], drive.frames["t"][:12])]
    runs = []
    for _ in range(2):
        odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s,
                                 WheelOdometry(drive.odometry), IcpParams())
        runs.append([odometry.step(s.xyz, s.t, t) for s, t in scans])
    first, second = ([s.T.tobytes() + np.float64(s.fitness).tobytes() for s in run[1:]] for run in runs)
    assert first == second
    assert all(se3.is_rigid(s.T, tol=1e-12) for s in runs[0][1:])


def test_joint_and_rounds_deskew_find_the_same_motion(ci_drive):
    """Deskewing inside the ICP loop (joint, the default) and in two registrations (rounds) land
    within a millimetre of each other and of the truth, joint in fewer ICP iterations; an
    unknown mode is refused, naming the key."""
    import dataclasses

    drive = RawDrive.open(ci_drive)
    frames, times = drive.frames["frame"].to_numpy()[:12], drive.frames["t"].to_numpy()[:12]
    scans = [drive.scan(int(f)) for f in frames]
    _, T_true = RawDrive.poses_matrix(drive.truth_poses().iloc[:12])
    true_rel = se3.compose(se3.inverse(T_true[:-1]), T_true[1:])
    steps, iterations = {}, {}
    for mode in ("joint", "rounds"):
        odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s,
                                 WheelOdometry(drive.odometry), dataclasses.replace(IcpParams(), deskew=mode))
        run = [odometry.step(s.xyz, s.t, float(t)) for s, t in zip(scans, times)]
        steps[mode] = np.stack([s.T for s in run[1:]])
        iterations[mode] = odometry.icp_iterations
    apart, _ = se3.relative_error(steps["joint"], steps["rounds"])
    error, _ = se3.relative_error(steps["joint"], true_rel)
    assert np.median(apart) < 1e-3 and np.median(error) < 0.01
    assert iterations["joint"] < iterations["rounds"]
    with pytest.raises(ValueError, match=r"poses.icp.deskew: expected one of joint, rounds, got 'twice'"):
        IcpParams(deskew="twice")


@settings(max_examples=20, deadline=None)
@given(st.tuples(*[st.floats(-3000.0, 3000.0)] * 3), st.floats(-np.pi, np.pi))
def test_icp_does_not_depend_on_where_the_target_frame_is(offset, yaw):
    """The same registration expressed km from the target frame's origin gives the same motion:
    the updates rotate about the moved source's centroid, not that origin."""
    from xdmap.poses import icp
    rng = np.random.default_rng(3)
    points, normals = _planes_scene(rng, 1500)
    truth = se3.from_xyz_yaw(np.array([0.3, -0.2, 0.04]), 0.02)
    source = se3.apply(se3.inverse(truth), points[rng.permutation(len(points))[:2000]])
    near = icp.point_to_plane(source, icp.Target.of(points, normals), np.eye(4), 1.0, 0.2, 30)
    far_frame = se3.from_xyz_yaw(np.array(offset), yaw)  # T_far_near
    R = far_frame[:3, :3]
    far_target = icp.Target.of(se3.apply(far_frame, points), normals @ R.T)
    far = icp.point_to_plane(source, far_target, far_frame, 1.0, 0.2, 30)
    dt, dr = se3.relative_error(se3.inverse(far_frame) @ far.T, near.T)
    assert dt < 1e-6 and dr < 1e-8
    dt, dr = se3.relative_error(se3.inverse(far_frame) @ far.T, truth)
    assert dt < 1e-5 and dr < 1e-7


def test_the_small_update_stop_reaches_the_strict_answer():
    """Stopping once an update moves < 0.1 mm and turns < 0.001 deg lands within a fraction of
    that of the answer that iterating to the end gives, in fewer iterations."""
    from xdmap.poses import icp
    rng = np.random.default_rng(5)
    points, normals = _planes_scene(rng)
    points = points + rng.normal(0.0, 0.02, points.shape)  # noisy: the fit never becomes exact
    target = icp.Target.of(points, normals)
    truth = se3.from_xyz_yaw(np.array([0.5, -0.3, 0.05]), 0.04)
    source = se3.apply(se3.inverse(truth), points[rng.permutation(len(points))[:4000]])
    quick = icp.point_to_plane(source, target, np.eye(4), 1.0, 0.2, 50)
    strict = icp.point_to_plane(source, target, np.eye(4), 1.0, 0.2, 50, converged_m=0.0, converged_deg=0.0)
    assert strict.iterations == 50 and quick.iterations < 10
    dt, dr = se3.relative_error(quick.T, strict.T)
    assert dt < 1e-4 and np.degrees(dr) < 1e-3


def test_without_wheels_the_prediction_keeps_the_last_velocity():
    """A frame after a 0.1 s step that comes 0.15 s later is predicted to move 1.5 times as far
    (and turn 1.5 times as much), not by the last step."""
    odometry = LidarOdometry(np.eye(4), 0.1, None, IcpParams())
    odometry.prev_t, odometry.prev_dt = 1.0, 0.1
    odometry.prev_step = se3.from_xyz_yaw(np.array([1.0, 0.2, 0.0]), 0.02)
    predicted, source = odometry._predict(1.15, 0.15)
    assert source == "constant_velocity"
    assert np.allclose(predicted, se3.from_xyz_yaw(np.array([1.5, 0.3, 0.0]), 0.03), atol=1e-12)


@given(st.integers(0, 400), st.integers(1, 30))
def test_chunks_measure_every_step_exactly_once(n_frames, chunks):
    from xdmap.poses.estimate import chunk_steps
    steps = [k for c in range(chunks) for k in chunk_steps(n_frames, c, chunks)]
    assert steps == list(range(max(n_frames - 1, 0)))
    sizes = [len(chunk_steps(n_frames, c, chunks)) for c in range(chunks)]
    assert max(sizes) - min(sizes) <= 1


def test_chunked_odometry_joins_to_poses_as_accurate_as_unchunked(ci_drive):
    """Three chunks of the ci drive, each warmed up on the 20 frames before it (the default
    poses.chunk_overlap_frames): ATE and RPE within 10 % of one chunk's (the scatter-gather goal);
    a chunk left out is an error naming the gap."""
    from xdmap.parallel import parse_scatter_item as parse_chunk
    from xdmap.poses.estimate import fuse_poses, join_chunks, odometry_chunk
    drive = RawDrive.open(ci_drive)
    _, T_true = RawDrive.poses_matrix(drive.truth_poses())
    whole = estimate_poses(drive)
    overlap = load_config(REPO / "config" / "config.yaml")["poses"]["chunk_overlap_frames"]
    assert overlap == 20
    parts = {f"{c + 1}-of-3": odometry_chunk(drive, PoseParams(), c, 3, overlap_frames=overlap) for c in range(3)}
    assert sum(len(p) for p in parts.values()) == len(drive.frames) - 1
    chunked = fuse_poses(drive, join_chunks(drive, parts))
    q_whole = pose_quality(RawDrive.poses_matrix(whole)[1], T_true)
    q_chunked = pose_quality(RawDrive.poses_matrix(chunked)[1], T_true)
    for key in ("ate_trans_rmse_m", "ate_aligned_trans_rmse_m", "rpe_trans_rmse_m", "rpe_rot_rmse_deg"):
        assert q_chunked[key] <= 1.1 * q_whole[key] + 1e-9, (key, q_chunked[key], q_whole[key])
    # the first chunk is the unchunked run's start: its steps are the same bytes
    first = odometry_chunk(drive, PoseParams(), 0, 1)
    assert parts["1-of-3"].equals(first.iloc[:len(parts["1-of-3"])].reset_index(drop=True))
    with pytest.raises(ValueError, match=r"odometry chunks \['1-of-3', '3-of-3'\]: expected one step per pair"):
        join_chunks(drive, {k: v for k, v in parts.items() if k != "2-of-3"})
    assert parse_chunk("2-of-3") == (1, 3)
    with pytest.raises(ValueError, match="expected 1 <= i <= n"):
        parse_chunk("4-of-3")


def test_a_chunk_longer_than_the_local_maps_packing_range_is_refused(ci_drive):
    """The odometry frame starts at a chunk's first frame; with 1e-4 m voxels the keys reach
    +-105 m, less than the ci drive's 66 m plus the LiDAR's 80 m range."""
    from xdmap.poses.estimate import odometry_chunk
    drive = RawDrive.open(ci_drive)
    tiny = PoseParams(IcpParams(voxel_m=1e-4))
    with pytest.raises(ValueError, match=r"ci_a: an odometry chunk of 6\d m .* voxel packing range of \+-105 m "
                                         r"\(poses.icp.voxel_m = 0.0001\); raise poses.chunks"):
        odometry_chunk(drive, tiny, 0, 1)
