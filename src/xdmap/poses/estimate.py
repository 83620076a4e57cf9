"""Estimate T_world_vehicle for every frame of a drive; never reads the truth.

    wheel    = chain the wheel/IMU increments                  (prediction, fallback)
    steps    = LiDAR odometry of each deskewed scan against a local map (xdmap.poses.
               lidar_odometry), in chunks of the drive that run as parallel jobs (odometry_chunk)
    fused    = GTSAM batch fusion of the joined steps with GNSS (Levenberg-Marquardt)
    table    = poses + marginal standard deviations + how each step was measured
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields

import numpy as np
import pandas as pd

from xdmap import artifacts
from xdmap.drive import RawDrive
from xdmap.geometry import clouds, se3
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


def chunk_steps(n_frames: int, chunk: int, chunks: int) -> range:
    """The odometry steps (step k: frame row k to k + 1) that chunk ``chunk`` (0-based) of
    ``chunks`` measures: an even share of the n - 1 steps, every step in exactly one chunk."""
    if not 0 <= chunk < chunks:
        raise ValueError(f"chunk {chunk} of {chunks}: expected 0 <= chunk < chunks")
    n = max(n_frames - 1, 0)
    return range(chunk * n // chunks, (chunk + 1) * n // chunks)


def check_chunk_extent(drive: RawDrive, t0: float, t1: float, params: IcpParams) -> None:
    """Refuse a chunk (frames from t0 to t1, s) that may leave its local map's voxel packing
    range: the odometry frame starts at the chunk's first frame, and the wheel odometry's path
    length (with 10 % for its scale error) plus the LiDAR's range bounds how far from it a map
    point can lie."""
    inc = drive.odometry
    within = (inc["t0"].to_numpy() >= t0 - 1e-9) & (inc["t1"].to_numpy() <= t1 + 1e-9)
    path = float(np.linalg.norm(inc.loc[within, ["dx", "dy", "dz"]].to_numpy(np.float64), axis=1).sum())
    reach = 1.1 * path + drive.meta.lidar.max_range_m
    limit = clouds.key_range_m(params.voxel_m)  # the LocalMap's keys
    if reach > limit:
        raise ValueError(f"{drive.meta.sequence}: an odometry chunk of {path:.0f} m (t = {t0:.1f}-{t1:.1f} s) plus "
                         f"10 % and the LiDAR's {drive.meta.lidar.max_range_m:.0f} m range exceeds its local map's voxel "
                         f"packing range of +-{limit:.0f} m (poses.icp.voxel_m = {params.voxel_m}); raise poses.chunks")


def odometry_chunk(drive: RawDrive, params: PoseParams = PoseParams(), chunk: int = 0, chunks: int = 1,
                   overlap_frames: int = 20) -> pd.DataFrame:
    """The LiDAR odometry steps of one chunk of a drive (artifacts.ODOMETRY_STEPS rows). The
    chunk starts ``overlap_frames`` frames before its first step, so that its local map holds
    the scans an unchunked run would hold; those warm-up steps are not kept. One chunk of one
    is the whole drive. A chunk longer than its local map's voxel packing range is refused
    (ValueError naming poses.chunks)."""
    frames = drive.frames["frame"].to_numpy(np.int64)
    t = drive.frames["t"].to_numpy(np.float64)
    steps = chunk_steps(len(frames), chunk, chunks)
    first = max(0, steps.start - overlap_frames)
    if len(steps):
        check_chunk_extent(drive, float(t[first]), float(t[steps.stop]), params.icp)
    wheel = WheelOdometry(drive.odometry, file=str(drive.path / "odometry.parquet"))
    odometry = LidarOdometry(drive.meta.T_vehicle_lidar, drive.meta.lidar.sweep_period_s, wheel, params.icp)
    rows = []
    start = time.perf_counter()
    for row in range(first, steps.stop + 1) if len(steps) else ():
        scan = drive.scan(int(frames[row]))
        step = odometry.step(scan.xyz, scan.t, float(t[row]))
        if step is not None and row - 1 >= steps.start:
            rows.append(_step_row(frames[row - 1], frames[row], step))
    elapsed = time.perf_counter() - start
    log.info("%s: odometry chunk %d of %d, steps %d-%d after %d warm-up frames, in %.1f s (%.1f frames/s, "
             "%d ICP iterations); steps by source: %s", drive.meta.sequence, chunk + 1, chunks, steps.start, steps.stop,
             steps.start - first, elapsed, (steps.stop + 1 - first) / max(elapsed, 1e-9), odometry.icp_iterations,
             odometry.counts)
    return artifacts.ODOMETRY_STEPS.conform(pd.DataFrame(rows, columns=artifacts.ODOMETRY_STEPS.names))


def _step_row(frame0: int, frame1: int, step: Step) -> dict:
    xyz, q = se3.to_xyz_quat(step.T[None])
    return {"frame0": int(frame0), "frame1": int(frame1), **dict(zip("xyz", xyz[0])),
            **dict(zip(("qx", "qy", "qz", "qw"), q[0])), "source": step.source, "fitness": step.fitness,
            "rmse_m": step.rmse_m}


def join_chunks(drive: RawDrive, chunks: dict[str, pd.DataFrame]) -> list[Step]:
    """The steps of every chunk ({name: ODOMETRY_STEPS table}) in frame order; they must cover
    every consecutive pair of the drive's frames exactly once."""
    frames = drive.frames["frame"].to_numpy(np.int64)
    table = pd.concat(list(chunks.values()), ignore_index=True) if chunks else artifacts.ODOMETRY_STEPS.empty()
    table = table.sort_values("frame0", kind="stable")
    expected = np.c_[frames[:-1], frames[1:]]
    found = table[["frame0", "frame1"]].to_numpy(np.int64)
    if found.shape != expected.shape or not np.array_equal(found, expected):
        missing = sorted(set(map(tuple, expected.tolist())) ^ set(map(tuple, found.tolist())))[:3]
        raise ValueError(f"{drive.meta.sequence}: odometry chunks {sorted(chunks)}: expected one step per pair of "
                         f"consecutive frames ({len(expected)}), found {len(found)} (first differences: {missing})")
    T = se3.from_xyz_quat(table[["x", "y", "z"]].to_numpy(np.float64), table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64))
    return [Step(T[k], str(s), float(f), float(r)) for k, (s, f, r) in
            enumerate(table[["source", "fitness", "rmse_m"]].itertuples(index=False))]


def fuse_poses(drive: RawDrive, steps: list[Step], params: PoseParams = PoseParams()) -> pd.DataFrame:
    """poses.parquet rows (artifacts.POSES): the odometry steps fused with the drive's GNSS."""
    frames = drive.frames["frame"].to_numpy(np.int64)
    t = drive.frames["t"].to_numpy(np.float64)
    wheel = WheelOdometry(drive.odometry, file=str(drive.path / "odometry.parquet"))
    start = time.perf_counter()
    fused = graph.fuse(t, motions_of(steps, t, wheel, params.fusion), drive.gnss, params.fusion,
                       file=str(drive.path / "gnss.parquet"), attitude=drive.attitude)
    log.info("%s: graph of %d poses and %d GNSS factors optimised in %.2f s (%d iterations, error %.4g -> %.4g); "
             "%d frames without a GNSS fix", drive.meta.sequence, len(t), fused.n_gnss_factors,
             time.perf_counter() - start, fused.iterations, fused.error_initial, fused.error_final,
             fused.frames_without_gnss)
    return poses_table(frames, t, fused, steps)


def estimate_poses(drive: RawDrive, params: PoseParams = PoseParams()) -> pd.DataFrame:
    """poses.parquet rows (artifacts.POSES) for every frame of the drive: its odometry in one
    chunk, fused with GNSS."""
    return fuse_poses(drive, join_chunks(drive, {"1-of-1": odometry_chunk(drive, params)}), params)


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
