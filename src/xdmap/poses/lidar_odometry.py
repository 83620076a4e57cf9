"""LiDAR odometry: robust point-to-plane ICP of each deskewed scan against a local map.

For each new frame k+1:
  1. predict the motion T_{v_k v_k+1} (wheel odometry, else the last LiDAR velocity scaled to
     the frame interval);
  2. downsample the raw scan once, as measured: voxel means of the points and of their firing
     times, in 1/32-sweep time bins so that the two ends of a sweep never share a mean
     (:func:`downsample`, :mod:`xdmap.geometry.clouds`);
  3. deskew those means with the current motion estimate (constant velocity over the sweep,
     each mean at its mean time);
  4. register them into the local map with a robust point-to-plane ICP (:mod:`xdmap.poses.icp`),
     starting from the current pose in the odometry frame times the motion, deskewing them again
     with each iteration's motion (``deskew: joint``), or registering ``deskew_iterations``
     times, each deskewed with the last registration's motion (``deskew: rounds``);
  5. add the scan, deskewed with the final motion, to the map.
The joint loop needs 3.8 ICP iterations a frame against the rounds' 5.8: on the default drives
22 % less CPU at the same fused RPE(10 m) (every sequence within -5 / +2 %). Rounds are the
more robust: in a 0.42 m pivot turn at 135 deg/s of yaw (a simulator defect since fixed) the
joint loop settled on motions up to 29 cm wrong, the fused RPE 1.36 -> 1.66 cm.
The local map (:class:`LocalMap`) lives in the odometry frame (the frame of the first scan) as
the voxel sums of the last ``local_map_scans`` scans; the target is the union's voxel means,
each with a normal from its 20 nearest means, fitted when the voxel appears and refitted every
``normal_refit_scans`` scans while scans keep touching it (a voxel left behind keeps its normal:
on the bench drive that fits 0.56 as many normals a frame, 4.8k, and on the default drives it
takes 11 % less CPU at a fused RPE(10 m) 0.01 cm higher). The pose in the odometry frame is
re-orthonormalised every step: a chained product drifts off SO(3) in the last bits, and the
ICP would slide on that drift.
A pair whose scans are too sparse, or whose ICP fit is poor, falls back to the wheel motion
and is logged and counted; the fusion then gives it the wheel odometry's weight.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from xdmap.geometry import clouds, se3
from xdmap.motion import move_scaled, scale_motion
from xdmap.poses import icp
from xdmap.poses.wheel import WheelOdometry

log = logging.getLogger(__name__)

LIDAR, WHEEL, CONSTANT_VELOCITY = "lidar", "wheel", "constant_velocity"
TIME_BINS = 32  # per sweep, in the downsampling of a raw scan
NORMAL_NEIGHBOURS = 20
DESKEW = ("joint", "rounds")  # poses.icp.deskew
MIN_SPREAD = 0.05  # a normal whose neighbours spread less (middle / largest eigenvalue) is refitted next scan


@dataclass(frozen=True)
class IcpParams:
    voxel_m: float = 0.25
    max_correspondence_m: float = 1.0
    normal_radius_m: float = 1.2
    normal_refit_scans: int = 10
    max_iterations: int = 30
    converged_m: float = 5e-4
    converged_deg: float = 5e-3
    robust_kernel_m: float = 0.2
    deskew: str = "joint"
    deskew_iterations: int = 2
    local_map_scans: int = 10
    min_points: int = 200
    min_fitness: float = 0.5

    def __post_init__(self):
        if self.deskew not in DESKEW:
            raise ValueError(f"poses.icp.deskew: expected one of {', '.join(DESKEW)}, got {self.deskew!r}")


@dataclass(frozen=True)
class Step:
    """The motion between consecutive frames: T [4,4] = T_{v_k v_k+1}; source names how it was found."""

    T: np.ndarray
    source: str
    fitness: float  # ICP inlier fraction, NaN unless source == lidar
    rmse_m: float  # ICP inlier RMSE, NaN unless source == lidar


def downsample(xyz: np.ndarray, t: np.ndarray, voxel_m: float, sweep_period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A raw scan's voxel means: points [G,3] float64 (LiDAR frame as measured, m) and their mean
    firing times [G] float64 (s). xyz: [N,3] LiDAR frame at each point's time t [N] (s)."""
    t = np.asarray(t, dtype=np.float64)
    bins = np.clip(np.floor((t - t.min()) * (TIME_BINS / sweep_period_s)), 0, TIME_BINS - 1).astype(np.int64)
    means, _ = clouds.voxel_means(np.asarray(xyz, dtype=np.float64), voxel_m, extra=t, bins=bins, n_bins=TIME_BINS)
    return means[:, :3], means[:, 3]


def _lookup(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each key [N] would sit in ``sorted_keys`` [M] (sorted, unique) and whether it is
    there: (positions [N] int64, found [N] bool)."""
    pos = np.searchsorted(sorted_keys, keys)
    found = pos < len(sorted_keys)
    found[found] = sorted_keys[pos[found]] == keys[found]
    return pos, found


class LocalMap:
    """The last ``scans`` scans as voxel sums in the odometry frame; :meth:`target` is the
    union's voxel means [M,3] (m) with their normals, each normal fitted to its 20 nearest
    means within ``normal_radius_m`` when its voxel appears and refitted every ``refit_scans``
    scans while the newest scan touches it (a frame fits the new voxels and a share of those it
    sees again, not the whole map); a normal
    whose neighbours were fewer than 3 or lay along a line (a voxel seen by one ring so far)
    is refitted at the next scan."""

    def __init__(self, voxel_m: float, scans: int, normal_radius_m: float, refit_scans: int):
        self.voxel_m, self.normal_radius_m, self.refit_scans = voxel_m, normal_radius_m, refit_scans
        self.parts: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=scans)  # (keys [G], sums [G,4])
        self.added = 0
        self.normal_keys = np.zeros(0, np.int64)  # sorted voxel keys of the last target
        self.normal_values = np.zeros((0, 3))
        self.normal_due = np.zeros(0, np.int64)  # the scan count at which each normal is refitted

    def __len__(self) -> int:
        return len(self.parts)

    def add(self, points: np.ndarray) -> None:
        """Add a scan's points [N,3] (odometry frame, m); the oldest scan leaves a full map."""
        self.parts.append(clouds.group_sums(clouds.voxel_keys(points, self.voxel_m), points))
        self.added += 1

    def target(self) -> icp.Target:
        keys, sums = clouds.group_sums(np.concatenate([k for k, _ in self.parts]),
                                       np.concatenate([s for _, s in self.parts]))
        means = clouds.means_of(sums[:, :4])  # point-weighted over the scans
        # the normals of the last target, by voxel key; a new voxel has none yet
        pos, known = _lookup(self.normal_keys, keys)
        normals, due = np.zeros((len(keys), 3)), np.zeros(len(keys), np.int64)
        normals[known], due[known] = self.normal_values[pos[known]], self.normal_due[pos[known]]
        # a voxel the newest scan did not touch keeps its normal until a scan touches it again
        _, touched = _lookup(self.parts[-1][0], keys)
        fit = np.flatnonzero(~known | ((due <= self.added) & touched))
        tree = cKDTree(means, balanced_tree=False, compact_nodes=False)  # twice as fast to build, as fast to query
        normals[fit], spread = clouds.normals(means, NORMAL_NEIGHBOURS, self.normal_radius_m, at=fit, tree=tree,
                                              return_spread=True)
        # a voxel whose neighbours are few or lie on one line (a new voxel seen by one ring) tries again next scan
        due[fit] = self.added + np.where(spread >= MIN_SPREAD, self.refit_scans, 1)
        self.normal_keys, self.normal_values, self.normal_due = keys, normals, due
        return icp.Target.of(means, normals, tree)


class LidarOdometry:
    """Feed scans in frame order with :meth:`step`; each call returns the motion from the
    previous frame (None for the first). ``pose`` is T_odometry_vehicle of the last frame."""

    def __init__(self, T_vehicle_lidar: np.ndarray, sweep_period_s: float, wheel: WheelOdometry | None,
                 params: IcpParams = IcpParams()):
        self.T_vehicle_lidar = T_vehicle_lidar
        self.margin = sweep_period_s
        self.wheel = wheel
        self.params = params
        self.prev_t: float | None = None
        self.prev_step: np.ndarray | None = None  # the last motion, over prev_dt seconds
        self.prev_dt = 1.0
        self.pose = np.eye(4)
        self.map = LocalMap(params.voxel_m, params.local_map_scans, params.normal_radius_m, params.normal_refit_scans)
        self.counts = {LIDAR: 0, WHEEL: 0, CONSTANT_VELOCITY: 0}
        self.icp_iterations = 0  # all registrations together

    def deskew(self, xyz: np.ndarray, t: np.ndarray, t_ref: float, motion: np.ndarray, dt: float) -> np.ndarray:
        """Points of a raw scan (or its voxel means, at their mean times) in the vehicle frame at
        t_ref, deskewed with motion per dt: a point measured at t moved by the share (t - t_ref) / dt
        of the motion (constant velocity, as :func:`xdmap.motion.constant_velocity_track`)."""
        return move_scaled(motion, (np.asarray(t, dtype=np.float64) - t_ref) / dt, se3.apply(self.T_vehicle_lidar, xyz))

    def _predict(self, t: float, dt: float) -> tuple[np.ndarray, str]:
        rel = self.wheel.relative(self.prev_t, t) if self.wheel is not None else None
        if rel is not None:
            return rel.T, WHEEL
        if self.prev_step is not None:  # the last velocity over this interval
            return scale_motion(self.prev_step, dt / self.prev_dt), CONSTANT_VELOCITY
        return np.eye(4), CONSTANT_VELOCITY

    def step(self, xyz: np.ndarray, t: np.ndarray, t_ref: float) -> Step | None:
        p = self.params
        dense = len(xyz) >= p.min_points
        scan = downsample(xyz, t, p.voxel_m, self.margin) if dense else None
        if self.prev_t is None:
            first = self.wheel.relative(t_ref, t_ref + self.margin) if self.wheel is not None else None
            motion, dt = (first.T, self.margin) if first is not None else (None, 1.0)
            self._push(scan, motion, dt, t_ref, np.eye(4))
            return None
        dt = t_ref - self.prev_t
        motion, source = self._predict(t_ref, dt)
        result = None
        if dense and len(self.map):
            result, motion = self._register(scan, t_ref, motion, dt)
            if result.fitness >= p.min_fitness:
                source = LIDAR
            else:
                log.warning("frame at t=%.3f s: ICP fitness %.2f < %.2f; falling back to %s motion",
                            t_ref, result.fitness, p.min_fitness, source)
                motion, _ = self._predict(t_ref, dt)
        else:
            log.warning("frame at t=%.3f s: %d points (< %d) or no previous scan; using %s motion",
                        t_ref, len(xyz), p.min_points, source)
        self.counts[source] += 1
        step = Step(motion, source, float(result.fitness) if source == LIDAR else np.nan,
                    float(result.inlier_rmse) if source == LIDAR else np.nan)
        self._push(scan, motion, dt, t_ref, se3.orthonormalised(self.pose @ motion))
        return step

    def _register(self, scan: tuple[np.ndarray, np.ndarray], t_ref: float, motion: np.ndarray,
                  dt: float) -> tuple[icp.Result, np.ndarray]:
        """The scan's (voxel means, times) ICP result in the map and its refined motion, deskewed
        as ``params.deskew`` says."""
        p, target, pose_inverse = self.params, self.map.target(), se3.inverse(self.pose)

        def register(points: np.ndarray, init_motion: np.ndarray,
                     resample: Callable[[np.ndarray], np.ndarray] | None = None) -> icp.Result:
            result = icp.point_to_plane(points, target, self.pose @ init_motion, p.max_correspondence_m,
                                        p.robust_kernel_m, p.max_iterations, p.converged_m, p.converged_deg,
                                        resample=resample)
            self.icp_iterations += result.iterations
            return result

        if p.deskew == "joint":
            result = register(self.deskew(*scan, t_ref, motion, dt), motion,
                              lambda T: self.deskew(*scan, t_ref, se3.orthonormalised(pose_inverse @ T), dt))
            return result, se3.orthonormalised(pose_inverse @ result.T)
        for _ in range(p.deskew_iterations):
            result = register(self.deskew(*scan, t_ref, motion, dt), motion)
            motion = se3.orthonormalised(pose_inverse @ result.T)
        return result, motion

    def _push(self, scan: tuple[np.ndarray, np.ndarray] | None, motion: np.ndarray | None, dt: float, t_ref: float,
              pose: np.ndarray) -> None:
        """Take the new frame's pose and add its deskewed scan (when dense enough) to the map."""
        self.pose = pose
        if scan is not None:
            points = self.deskew(*scan, t_ref, np.eye(4) if motion is None else motion, dt)
            try:
                self.map.add(se3.apply(pose, points))
            except ValueError as e:
                raise ValueError(f"LiDAR odometry at t={t_ref:.3f} s: {e}; the odometry frame starts at a chunk's "
                                 f"first frame, so a chunk must stay within that range: raise poses.chunks") from e
        self.prev_t, self.prev_step, self.prev_dt = t_ref, motion, dt
