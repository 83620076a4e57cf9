"""Motion compensation (deskewing) of rolling-shutter LiDAR scans (architecture section 5).

A raw point is measured in the LiDAR frame of its own firing time. Compensation moves it
into the LiDAR frame of the scan's reference time (the trigger time):

    p_ref = (T_world_vehicle(t_ref) T_vehicle_lidar)^-1  T_world_vehicle(t_i) T_vehicle_lidar  p_i

with T_world_vehicle(t) interpolated between estimated poses (translation linear, rotation
slerp). Mapping, labels and the LiDAR odometry all use this one function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from xdmap.geometry import se3

if TYPE_CHECKING:
    from xdmap.drive import RawDrive, Scan


def scale_motion(rel: np.ndarray, s: float | np.ndarray) -> np.ndarray:
    """The motion ``rel`` ([4,4]) scaled by s in its tangent: rotation vector and translation times s.

    Scaling by 1 gives rel, by 0 the identity; a constant-velocity model for a fraction of a step.
    Returns [4,4] for scalar s, [M,4,4] for an array."""
    s_arr = np.atleast_1d(np.asarray(s, dtype=np.float64))
    rotvec = Rotation.from_matrix(rel[:3, :3]).as_rotvec()
    out = se3.make(Rotation.from_rotvec(s_arr[:, None] * rotvec).as_matrix(), s_arr[:, None] * rel[:3, 3])
    return out[0] if np.ndim(s) == 0 else out


def move_scaled(rel: np.ndarray, s: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point moved by its own fraction of a motion: row i of points [N,3] (m) mapped by
    ``scale_motion(rel, s[i])`` (s [N] float), in one vectorised Rodrigues rotation about the
    motion's axis, not N matrices. Returns [N,3] float64."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(s, dtype=np.float64).reshape(len(points))
    rotvec = Rotation.from_matrix(rel[:3, :3]).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    out = points.copy()
    if angle > 0.0:
        k = rotvec / angle
        theta = s * angle
        cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
        out = points * cos + np.cross(k, points) * sin + np.outer(points @ k, k) * (1.0 - cos)
    return out + s[:, None] * rel[:3, 3]


@dataclass(frozen=True, eq=False)
class PoseTrack:
    """T_world_vehicle known at times t; queried anywhere in [t[0] - margin_s, t[-1] + margin_s].

    t: [N] float64 s, strictly increasing; T: [N,4,4]. Between samples the poses are
    interpolated; within margin_s beyond either end they are extrapolated at the constant
    velocity of the end segment (the first half sweep of the first frame and the last half
    of the last frame need this). Further out it raises: a silently extrapolated pose smears
    a scan. With one sample (N = 1) the track is that constant pose, queried within margin_s.
    """

    t: np.ndarray
    T: np.ndarray
    margin_s: float = 0.0

    def __post_init__(self):
        t = np.asarray(self.t, dtype=np.float64)
        T = np.asarray(self.T, dtype=np.float64)
        if t.ndim != 1 or len(t) < 1 or T.shape != (len(t), 4, 4):
            raise ValueError(f"PoseTrack needs [N>=1] times and [N,4,4] poses, got {t.shape} and {T.shape}")
        if np.any(np.diff(t) <= 0):
            raise ValueError("PoseTrack: times must be strictly increasing")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "T", T)

    def at(self, times: np.ndarray) -> np.ndarray:
        """[M,4,4] poses at the query times [M]."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        lo, hi = self.t[0] - self.margin_s, self.t[-1] + self.margin_s
        if times.size and (times.min() < lo - 1e-9 or times.max() > hi + 1e-9):
            raise ValueError(f"PoseTrack: query time(s) in [{times.min():.6f}, {times.max():.6f}] s lie outside "
                             f"the poses' span [{self.t[0]:.6f}, {self.t[-1]:.6f}] s +- margin {self.margin_s} s")
        if len(self.t) == 1:
            return np.broadcast_to(self.T[0], (len(times), 4, 4)).copy()
        out = np.empty((len(times), 4, 4))
        inside = (times >= self.t[0]) & (times <= self.t[-1])
        if inside.any():
            out[inside] = se3.interpolate(self.t, self.T, times[inside])
        for end, mask in ((0, times < self.t[0]), (-1, times > self.t[-1])):
            if mask.any():
                a, b = (0, 1) if end == 0 else (-2, -1)
                step = se3.compose(se3.inverse(self.T[a]), self.T[b])  # motion over one segment
                frac = (times[mask] - self.t[end]) / (self.t[b] - self.t[a])
                out[mask] = self.T[end] @ scale_motion(step, frac)
        return out


def compensate(xyz: np.ndarray, t: np.ndarray, t_ref: float, track: PoseTrack,
               T_vehicle_lidar: np.ndarray, time_step_s: float = 1e-4) -> np.ndarray:
    """Move raw points [N,3] (LiDAR frame at their own times t [N], s) into the LiDAR frame at t_ref.

    Points are grouped by time (rounded to time_step_s, one group per firing column in practice),
    so the pose is interpolated once per group, not per point. Returns [N,3] float64."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if len(xyz) == 0:
        return xyz.reshape(0, 3)
    keys = np.rint((np.asarray(t, dtype=np.float64) - t_ref) / time_step_s).astype(np.int64)
    groups, inverse = np.unique(keys, return_inverse=True)
    times = t_ref + groups * time_step_s
    T_world_lidar = track.at(np.concatenate([[t_ref], times])) @ T_vehicle_lidar  # [G+1,4,4]
    T_ref_point = se3.compose(se3.inverse(T_world_lidar[0]), T_world_lidar[1:])  # [G,4,4]
    R, p = T_ref_point[inverse, :3, :3], T_ref_point[inverse, :3, 3]
    return np.einsum("nij,nj->ni", R, xyz) + p


def scan_at_reference(drive: "RawDrive", frame: int, track: PoseTrack, mc: bool = True,
                      scan: "Scan | None" = None) -> np.ndarray:
    """[N,3] float64 points of a frame's raw scan (loaded unless given) in the LiDAR frame of its
    trigger time: deskewed with the track (mc, motion compensation on) or as measured (off)."""
    scan = drive.scan(frame) if scan is None else scan
    if mc:
        return compensate(scan.xyz, scan.t, drive.trigger_time(frame), track, drive.meta.T_vehicle_lidar)
    return scan.xyz.astype(np.float64)


def constant_velocity_track(t_ref: float, rel: np.ndarray, dt: float, margin_s: float) -> PoseTrack:
    """A track that is the identity at t_ref and moves by ``rel`` ([4,4]) every ``dt`` seconds:
    the motion model that deskews one scan in its own frame before its pose is known."""
    return PoseTrack(np.array([t_ref, t_ref + dt]), np.stack([np.eye(4), rel]), margin_s=margin_s)
