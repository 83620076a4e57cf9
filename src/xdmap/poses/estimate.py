"""Estimate T_world_vehicle for every frame of a drive; never reads the truth.

    wheel    = chain the wheel/IMU increments                  (prediction, fallback)
    steps    = LiDAR odometry between consecutive deskewed scans (Open3D ICP)
    fused    = GTSAM batch fusion of the steps with GNSS        (Levenberg-Marquardt)
    table    = poses + marginal standard deviations + how each step was measured
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields

import numpy as np
import pandas as pd
from tqdm import tqdm

from xdmap import artifacts
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.poses import graph
from xdmap.poses.lidar_odometry import LIDAR, WHEEL, IcpParams, LidarOdometry, Step
from xdmap.poses.wheel import WheelOdometry

log = logging.getLogger(__name__)

START = "start"


@dataclass(frozen=True)
class PoseParams:
    icp: IcpParams = IcpParams()
    fusion: graph.FusionParams = graph.FusionParams()

    @staticmethod
    def from_config(section: dict) -> "PoseParams":
        """From the validated ``poses`` config section (keys as the dataclass fields)."""
        icp = {f.name: section["icp"][f.name] for f in fields(IcpParams)}
        fusion = {f.name: section["fusion"][f.name] for f in fields(graph.FusionParams)}
        return PoseParams(IcpParams(**icp), graph.FusionParams(**fusion))


def motions_of(steps: list[Step], t: np.ndarray, wheel: WheelOdometry, params: graph.FusionParams) -> list[graph.Motion]:
    """Each step with the noise of the sensor that measured it."""
    out = []
    for k, step in enumerate(steps):
        if step.source == LIDAR:
            out.append(graph.Motion(step.T, params.lidar_sigma_trans_m, np.radians(params.lidar_sigma_rot_deg)))
        elif step.source == WHEEL:
            rel = wheel.relative(t[k], t[k + 1])
            out.append(graph.Motion(step.T, max(rel.sigma_trans, 1e-4), max(rel.sigma_rot, 1e-6)))
        else:
            out.append(graph.Motion(step.T, params.fallback_sigma_trans_m, np.radians(params.fallback_sigma_rot_deg)))
    return out


def estimate_poses(drive: RawDrive, params: PoseParams = PoseParams()) -> pd.DataFrame:
    """poses.parquet rows (artifacts.POSES) for every frame of the drive."""
    frames = drive.frames["frame"].to_numpy(np.int64)
    t = drive.frames["t"].to_numpy(np.float64)
    wheel = WheelOdometry(drive.odometry, file=str(drive.path / "odometry.parquet"))
    odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s, wheel, params.icp)
    start = time.perf_counter()
    steps = []
    for frame, t_ref in zip(tqdm(frames, desc=f"odometry {drive.meta.sequence}", unit="frame", mininterval=5.0), t):
        scan = drive.scan(int(frame))
        step = odometry.step(scan.xyz, scan.t, float(t_ref))
        if step is not None:
            steps.append(step)
    elapsed = time.perf_counter() - start
    log.info("%s: odometry of %d frames in %.1f s (%.1f frames/s); steps by source: %s", drive.meta.sequence,
             len(frames), elapsed, len(frames) / max(elapsed, 1e-9), odometry.counts)
    start = time.perf_counter()
    fused = graph.fuse(t, motions_of(steps, t, wheel, params.fusion), drive.gnss, params.fusion,
                       file=str(drive.path / "gnss.parquet"))
    log.info("%s: graph of %d poses and %d GNSS factors optimised in %.2f s (%d iterations, error %.4g -> %.4g); "
             "%d frames without a GNSS fix", drive.meta.sequence, len(t), fused.n_gnss_factors,
             time.perf_counter() - start, fused.iterations, fused.error_initial, fused.error_final,
             fused.frames_without_gnss)
    return poses_table(frames, t, fused, steps)


def poses_table(frames: np.ndarray, t: np.ndarray, fused: graph.Fused, steps: list[Step]) -> pd.DataFrame:
    xyz, quat = se3.to_xyz_quat(fused.T)
    sig_t, sig_r = graph.world_sigmas(fused.T, fused.covariance)
    table = pd.DataFrame({"frame": frames, "t": t})
    for i, name in enumerate("xyz"):
        table[name] = xyz[:, i]
    for i, name in enumerate(("qx", "qy", "qz", "qw")):
        table[name] = quat[:, i]
    for i, name in enumerate(("sigma_x", "sigma_y", "sigma_z")):
        table[name] = sig_t[:, i]
    for i, name in enumerate(("sigma_roll", "sigma_pitch", "sigma_yaw")):
        table[name] = sig_r[:, i]
    table["motion"] = pd.array([START] + [s.source for s in steps], dtype="string")
    table["icp_fitness"] = np.r_[np.nan, [s.fitness for s in steps]]
    return artifacts.POSES.conform(table)
