"""The simulated sensors: a rolling-shutter 360 degree LiDAR, a global-shutter front camera,
GNSS with noise and a wandering bias, and odometry that drifts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.drive.format import Scan
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar
from xdmap.sim.scene import Scene
from xdmap.sim.trajectory import Trajectory

_SEMANTIC, _REFLECTIVITY, _ALBEDO = labels.kind_table()
_ALBEDO32 = _ALBEDO.astype(np.float32)
SUN = np.array([0.4, 0.3, 0.87]) / np.linalg.norm([0.4, 0.3, 0.87])
SKY = np.array([170.0, 200.0, 235.0])


@dataclass(frozen=True)
class LidarNoise:
    range_sigma_m: float
    dropout: float


@dataclass(frozen=True)
class PointTruth:
    """Per point: semantic [N] uint8, instance [N] uint32 (element id, 0 for background), object [N] uint32."""

    semantic: np.ndarray
    instance: np.ndarray
    object: np.ndarray


def _labels_of(scene: Scene, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kind = scene.kind_of[obj]
    semantic = _SEMANTIC[kind]
    instance = np.where(semantic != labels.BACKGROUND, scene.instance_of[obj], 0)
    return semantic.astype(np.uint8), instance.astype(np.uint32)


def lidar_scan(scene: Scene, lidar: SphericalLidar, T_vehicle_lidar: np.ndarray, trajectory: Trajectory,
               t_trigger: float, noise: LidarNoise, rng: np.random.Generator, nthreads: int = 0) -> tuple[Scan, PointTruth]:
    """One sweep. Column c fires at t_trigger + time_offset(c) from the LiDAR pose at that instant;
    points are returned in the LiDAR frame of their own firing time (as measured, distorted)."""
    times = t_trigger + lidar.time_offset()  # [W]
    T_world_lidar = trajectory.poses(times) @ T_vehicle_lidar  # [W,4,4]
    dirs_lidar = lidar.directions()  # [H,W,3]
    # per-column rotation as one batched matmul: [W,H,3] @ [W,3,3]^T (much faster than einsum)
    by_column = np.matmul(dirs_lidar.transpose(1, 0, 2), T_world_lidar[:, :3, :3].transpose(0, 2, 1))  # [W,H,3]
    dirs_world = by_column.transpose(1, 0, 2)
    hits = scene.cast_sweep(T_world_lidar[:, :3, 3], dirs_world, times, lidar.max_range_m, nthreads=nthreads)
    rng_noise = rng.normal(0.0, noise.range_sigma_m, hits.distance.shape)
    keep_draw = rng.random(hits.distance.shape) >= noise.dropout
    intensity_noise = rng.normal(0.0, 0.02, hits.distance.shape)
    measured = hits.distance + rng_noise
    valid = np.isfinite(hits.distance) & (measured >= lidar.min_range_m) & (measured <= lidar.max_range_m) & keep_draw
    # flat indices of the returns, in row-major order (what np.nonzero gives): np.take with them
    # is several times faster than boolean masks over the [H,W,3] arrays
    idx = np.flatnonzero(valid)
    ring, column = np.divmod(idx, lidar.columns)
    obj = np.take(hits.object, idx)
    beams = np.take(by_column.reshape(-1, 3), column * lidar.rows + ring, axis=0)
    cos_incidence = np.abs((np.take(hits.normal.reshape(-1, 3), idx, axis=0) * beams).sum(axis=1))
    intensity = np.clip(_REFLECTIVITY[scene.kind_of[obj]] * (0.3 + 0.7 * cos_incidence) + np.take(intensity_noise, idx),
                        0.0, 1.0)
    scan = Scan(
        xyz=(np.take(dirs_lidar.reshape(-1, 3), idx, axis=0) * np.take(measured, idx)[:, None]).astype(np.float32),
        intensity=intensity.astype(np.float32),
        t=times[column],
        ring=ring.astype(np.uint16),
        column=column.astype(np.uint16),
    )
    semantic, instance = _labels_of(scene, obj)
    return scan, PointTruth(semantic, instance, obj.astype(np.uint32))


def camera_image(scene: Scene, camera: PinholeCamera, rays_cam: np.ndarray, T_vehicle_camera: np.ndarray,
                 trajectory: Trajectory, t_trigger: float, noise_dn: float, rng: np.random.Generator,
                 nthreads: int = 0, max_range: float = 300.0) -> tuple[np.ndarray, np.ndarray]:
    """Global-shutter image at the trigger time: RGB [H,W,3] uint8 and object ids [H,W] uint16 (0 = sky).

    rays_cam: camera.pixel_rays(), passed in so that it is computed once per drive."""
    T_world_camera = trajectory.poses(np.array([t_trigger]))[0] @ T_vehicle_camera
    dirs = rays_cam @ T_world_camera[:3, :3].T
    hits = scene.cast_at(T_world_camera[:3, 3], dirs, t_trigger, max_range, nthreads=nthreads,
                         may_meet_cars=lambda meshes: pixels_of_boxes(camera, se3.inverse(T_world_camera),
                                                                      [v for _, v, _ in meshes]))
    hit = np.isfinite(hits.distance)
    # shading in float32: a paper-size image has 19 M channel values; the sky is computed for
    # the pixels that show it only
    shade = (0.35 + 0.65 * np.abs(hits.normal @ SUN)).astype(np.float32)
    rgb = _ALBEDO32[scene.kind_of[hits.object]]
    rgb *= shade[..., None]
    sky = ~hit
    rgb[sky] = SKY * (0.85 + 0.15 * (1.0 - np.clip(dirs[sky][:, 2:3], 0.0, 1.0)))
    rgb += np.float32(noise_dn) * rng.standard_normal(rgb.shape, dtype=np.float32)
    np.rint(rgb, out=rgb)
    np.clip(rgb, 0, 255, out=rgb)
    return rgb.astype(np.uint8), np.where(hit, hits.object, 0).astype(np.uint16)


BOX_PAD_PX = 2


def pixels_of_boxes(camera: PinholeCamera, T_camera_world: np.ndarray, corners: list[np.ndarray]) -> np.ndarray:
    """[H,W] bool: the pixels whose ray can meet one of the convex solids given by their corners
    ([K,3] each, world frame). A solid wholly in front of the camera projects inside the
    bounding box of its corners' pixels (grown by BOX_PAD_PX); one wholly behind it is seen by
    no ray; one that crosses the image plane, and any solid when the lens distorts (lines do not
    stay lines), may be seen by every ray."""
    mask = np.zeros((camera.height, camera.width), bool)
    for world in corners:
        cam = se3.apply(T_camera_world, world)
        if np.all(cam[:, 2] <= 0.0):
            continue
        if camera.has_distortion or np.any(cam[:, 2] <= 1e-6):
            mask[:] = True
            return mask
        uv, _ = camera.project(cam)
        u0, v0 = np.floor(uv.min(axis=0)).astype(int) - BOX_PAD_PX
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + BOX_PAD_PX
        mask[max(v0, 0):max(v1 + 1, 0), max(u0, 0):max(u1 + 1, 0)] = True
    return mask


@dataclass(frozen=True)
class GnssNoise:
    rate_hz: float
    sigma_xy_m: float
    sigma_z_m: float
    bias_sigma_m: float
    bias_tau_s: float


def gnss_fixes(trajectory: Trajectory, noise: GnssNoise, rng: np.random.Generator) -> pd.DataFrame:
    """Fixes of the vehicle origin: truth + first-order Gauss-Markov bias (stationary sigma
    bias_sigma_m per axis, correlation time bias_tau_s) + white noise. The stated sigma is the
    white noise only, as a receiver reports it; the bias is what it cannot see."""
    t = np.arange(0.0, trajectory.duration, 1.0 / noise.rate_hz)
    truth = trajectory.poses(t)[:, :3, 3]
    phi = np.exp(-1.0 / (noise.rate_hz * noise.bias_tau_s))
    drive = rng.normal(0.0, noise.bias_sigma_m * np.sqrt(1.0 - phi**2), (len(t), 3))
    bias = np.empty((len(t), 3))
    bias[0] = rng.normal(0.0, noise.bias_sigma_m, 3)
    for k in range(1, len(t)):
        bias[k] = phi * bias[k - 1] + drive[k]
    white = rng.normal(0.0, 1.0, (len(t), 3)) * [noise.sigma_xy_m, noise.sigma_xy_m, noise.sigma_z_m]
    fix = truth + bias + white
    return pd.DataFrame({"t": t, "x": fix[:, 0], "y": fix[:, 1], "z": fix[:, 2],
                         "sigma_xy": np.full(len(t), noise.sigma_xy_m), "sigma_z": np.full(len(t), noise.sigma_z_m)})


@dataclass(frozen=True)
class OdometryNoise:
    rate_hz: float
    sigma_trans_m: float
    sigma_rot_rad: float
    scale_error: float
    yaw_rate_bias_dps: float


def odometry(trajectory: Trajectory, noise: OdometryNoise, rng: np.random.Generator) -> pd.DataFrame:
    """Increments T_{v(t0) v(t1)} with a distance scale error, a gyro bias and white noise."""
    t = np.arange(0.0, trajectory.duration, 1.0 / noise.rate_hz)
    T = trajectory.poses(t)
    rel = se3.compose(se3.inverse(T[:-1]), T[1:])
    dt = np.diff(t)
    xyz = rel[:, :3, 3] * (1.0 + noise.scale_error) + rng.normal(0.0, noise.sigma_trans_m, (len(rel), 3)) * [1, 1, 0]
    dyaw = se3.yaw_of(rel) + np.radians(noise.yaw_rate_bias_dps) * dt + rng.normal(0.0, noise.sigma_rot_rad, len(rel))
    _, q = se3.to_xyz_quat(se3.from_xyz_yaw(xyz, dyaw))
    return pd.DataFrame({"t0": t[:-1], "t1": t[1:], "dx": xyz[:, 0], "dy": xyz[:, 1], "dz": xyz[:, 2],
                         "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
                         "sigma_trans": np.full(len(rel), noise.sigma_trans_m),
                         "sigma_rot": np.full(len(rel), noise.sigma_rot_rad)})
