"""LiDAR odometry of the field's libraries side by side, on one thread.

Input: 150 default-size scans (32 x 1024) simulated along seq1 of the default city from 5 s on,
raw (each point in the LiDAR frame of its own firing time), and the rig's simulated wheel
odometry (1 % scale error, gyro bias, white noise: ``sensors.odometry``). Every method that takes
a prediction gets the same one, the wheel motion between the two frames; a method that does not
deskew itself gets the scan deskewed with that prediction. Per method: CPU ms/frame (one thread,
the faster of two runs), RPE over 10 m of its steps chained from the true first pose (no GNSS)
against the truth, the median step error, and whether the two runs give the same bytes.

- own: xdmap.poses.lidar_odometry (point-to-plane ICP on voxel means, normals from the map);
- kiss-icp (wheel): KISS-ICP 1.3.0, default config, its prediction and deskew motion replaced by
  the wheel motion;
- kiss-icp (own constant velocity): KISS-ICP's pipeline as shipped, default config;
- small_gicp VGICP: small_gicp 1.0.1, VGICP against an incremental Gaussian voxel map (1 m
  voxels, voxels unseen for 20 scans dropped), the source downsampled at 0.25 m; every scan,
  the first too, deskewed with the wheel motion (the first with the first step's, as the own
  odometry deskews its first scan).
A library that does not import is skipped, with the reason. Both are benchmark-only
dependencies (envs/requirements-dev.txt).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from benchmarks.common import REPO, seq1_scene
from xdmap import seeding
from xdmap.geometry import se3
from xdmap.motion import compensate, constant_velocity_track
from xdmap.poses.estimate import PoseParams
from xdmap.poses.lidar_odometry import LidarOdometry
from xdmap.poses.quality import pose_quality
from xdmap.poses.wheel import WheelOdometry
from xdmap.sim import sensors
from xdmap.sim.drive import Rig

ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class Case:
    """The scans, their trigger times [N] (s), the truth T_world_vehicle [N,4,4], the wheel
    predictions T_{v_k v_k+1} [N-1,4,4] and the rig."""

    def __init__(self, n_frames: int = 150):
        s1 = seq1_scene()
        self.rig = rig = Rig.from_config(s1.default["sensors"])
        self.times = 5.0 + np.arange(n_frames) / rig.frame_rate_hz
        self.scans = [sensors.lidar_scan(s1.scene, rig.lidar, rig.T_vehicle_lidar, s1.trajectory, t, rig.lidar_noise,
                                         seeding.rng(0, "bench", k), 1)[0] for k, t in enumerate(self.times)]
        self.truth = s1.trajectory.poses(self.times)
        self.wheel = WheelOdometry(sensors.odometry(s1.trajectory, rig.odometry, seeding.rng(0, "bench", "odometry")))
        self.predictions = np.stack([self.wheel.relative(a, b).T for a, b in zip(self.times[:-1], self.times[1:])])

    def deskewed(self, k: int, motion: np.ndarray) -> np.ndarray:
        """Scan k [N,3] in the LiDAR frame at its trigger time, deskewed with ``motion`` per frame."""
        dt = 1.0 / self.rig.frame_rate_hz
        track = constant_velocity_track(float(self.times[k]), motion, dt, self.rig.lidar.sweep_period_s)
        return compensate(self.scans[k].xyz, self.scans[k].t, float(self.times[k]), track, self.rig.T_vehicle_lidar)

    def lidar_frame(self, T_vehicle: np.ndarray) -> np.ndarray:
        """A vehicle-frame motion [...,4,4] as the LiDAR frame's (and back with :meth:`vehicle_frame`)."""
        return se3.compose(se3.inverse(self.rig.T_vehicle_lidar), T_vehicle, self.rig.T_vehicle_lidar)

    def vehicle_frame(self, T_lidar: np.ndarray) -> np.ndarray:
        return se3.compose(self.rig.T_vehicle_lidar, T_lidar, se3.inverse(self.rig.T_vehicle_lidar))


def own(case: Case) -> np.ndarray:
    lo = LidarOdometry(case.rig.T_vehicle_lidar, case.rig.lidar.sweep_period_s, case.wheel, PoseParams().icp)
    steps = [lo.step(s.xyz, s.t, float(t)) for s, t in zip(case.scans, case.times)][1:]
    return np.stack([s.T for s in steps])


def _kiss(case: Case, wheel: bool) -> np.ndarray:
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    config = load_config(None)  # the defaults: 100 m range, 1 m voxels, adaptive threshold
    config.registration.max_num_threads = 1
    odometry = KissICP(config)
    sweep = case.rig.lidar.sweep_period_s
    poses = []
    for k, scan in enumerate(case.scans):
        stamps = (scan.t - case.times[k]) / sweep + 0.5  # in [0, 1], the trigger (reference) at 0.5
        xyz = scan.xyz.astype(np.float64)
        if wheel and k > 0:
            # KissICP.register_frame with the wheel motion as prediction and deskew motion (the
            # first scan as KISS-ICP registers it: not deskewed, no prediction)
            delta = case.lidar_frame(case.predictions[k - 1])
            frame = odometry.preprocessor.preprocess(xyz, stamps, delta)
            source, frame_downsample = odometry.voxelize(frame)
            sigma = odometry.adaptive_threshold.get_threshold()
            guess = odometry.last_pose @ delta
            pose = odometry.registration.align_points_to_map(points=source, voxel_map=odometry.local_map,
                                                             initial_guess=guess, max_correspondance_distance=3 * sigma,
                                                             kernel=sigma)
            odometry.adaptive_threshold.update_model_deviation(np.linalg.inv(guess) @ pose)
            odometry.local_map.update(frame_downsample, pose)
            odometry.last_delta = np.linalg.inv(odometry.last_pose) @ pose
            odometry.last_pose = pose
        else:
            odometry.register_frame(xyz, stamps)
        poses.append(odometry.last_pose.copy())
    poses = np.stack(poses)
    return case.vehicle_frame(se3.compose(se3.inverse(poses[:-1]), poses[1:]))


def kiss_wheel(case: Case) -> np.ndarray:
    return _kiss(case, wheel=True)


def kiss_constant_velocity(case: Case) -> np.ndarray:
    return _kiss(case, wheel=False)


def small_gicp_vgicp(case: Case, voxel_m: float = 1.0, downsample_m: float = 0.25, keep_scans: int = 20) -> np.ndarray:
    import small_gicp

    voxelmap = small_gicp.GaussianVoxelMap(voxel_m)
    voxelmap.set_lru(horizon=keep_scans, clear_cycle=1)
    pose = np.eye(4)
    steps = []
    for k in range(len(case.scans)):
        motion = case.predictions[max(k - 1, 0)]  # the first scan deskewed with the first step's
        cloud, _ = small_gicp.preprocess_points(case.deskewed(k, motion), downsampling_resolution=downsample_m,
                                                num_threads=1)
        delta = case.lidar_frame(motion)
        if k:
            result = small_gicp.align(voxelmap, cloud, pose @ delta, max_correspondence_distance=1.0, num_threads=1)
            new = result.T_target_source
            steps.append(np.linalg.inv(pose) @ new)
            pose = new
        voxelmap.insert(cloud, pose)
    return case.vehicle_frame(np.stack(steps))


METHODS = {"own": (own, None), "kiss-icp (wheel prediction)": (kiss_wheel, "kiss_icp"),
           "kiss-icp (own constant velocity)": (kiss_constant_velocity, "kiss_icp"),
           "small_gicp VGICP": (small_gicp_vgicp, "small_gicp")}


def _importable(module: str | None) -> str | None:
    """None, or why the module does not import."""
    if module is None:
        return None
    try:
        __import__(module)
    except Exception as e:  # noqa: BLE001 - any import failure skips the library, with its reason
        return f"{type(e).__name__}: {e}"
    return None


def main(n_frames: int = 150) -> None:
    """In a process of its own where BLAS was started with more threads (they would spin on the
    CPU clock): the thread count is fixed when NumPy loads."""
    if any(os.environ.get(k) != v for k, v in ONE_THREAD.items()):
        subprocess.run([sys.executable, "-m", "benchmarks", "odometry"], env={**os.environ, **ONE_THREAD}, cwd=REPO,
                       check=True)
        return
    case = Case(n_frames)
    true_steps = se3.compose(se3.inverse(case.truth[:-1]), case.truth[1:])
    print(f"odometry side by side: {n_frames} default scans ({case.rig.lidar.rows}x{case.rig.lidar.columns}, "
          f"{np.mean([len(s.xyz) for s in case.scans]) / 1e3:.0f}k points) along seq1, wheel prediction, "
          f"one thread ({', '.join(f'{k}={os.environ[k]}' for k in ONE_THREAD)})")
    for name, (method, module) in METHODS.items():
        if (why := _importable(module)) is not None:
            print(f"  {name}: skipped ({why})")
            continue
        runs = []
        for _ in range(2):
            start = time.process_time()
            steps = method(case)
            runs.append((time.process_time() - start, steps))
        steps = runs[0][1]
        err_t, _ = se3.relative_error(steps, true_steps)
        q = pose_quality(_chain(case.truth[0], steps), case.truth)
        same = runs[0][1].tobytes() == runs[1][1].tobytes()
        print(f"  {name}: {1e3 * min(r[0] for r in runs) / n_frames:.0f} CPU ms/frame, RPE over 10 m "
              f"{100 * q['rpe_trans_rmse_m']:.2f} cm {q['rpe_rot_rmse_deg']:.4f} deg, median step error "
              f"{1e3 * np.median(err_t):.2f} mm, two runs {'byte-identical' if same else 'DIFFER'}")


def _chain(T0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    out = [T0]
    for s in steps:
        out.append(out[-1] @ s)
    return np.stack(out)
