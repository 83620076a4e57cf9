"""Synthetic evidence with known answers for the mapping tests: analytic renderings of a
cylinder or a plate into pinhole cameras (masks, outline rays) and noisy surface points; a
drive stand-in with a wall that hides a pole from some of its frames."""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap.detect import masks
from xdmap.drive.format import DriveMeta, Scan
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.primitives import plate_sdf
from xdmap.mapping.fit import Evidence
from xdmap.motion import PoseTrack
from xdmap.sim.drive import camera_rotation

CAMERA = PinholeCamera.from_hfov(960, 360, 100.0)
R_VC = camera_rotation(0.0)  # camera looking along the vehicle x axis


def camera_pose(x: float, y: float, yaw: float, z: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """(centre [3], R_world_camera [3,3]) of a camera on a car at (x, y) heading yaw."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_VC
    return np.array([x, y, z]), R


def _cylinder_hit(origin, dirs, centre_xy, r, z0, z1):
    """[N] bool: rays hitting a vertical cylinder (side or caps)."""
    o = origin[:2] - centre_xy
    a = (dirs[:, :2] ** 2).sum(1)
    b = 2 * dirs[:, :2] @ o
    c = o @ o - r * r
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * np.maximum(a, 1e-12))
    z = origin[2] + t * dirs[:, 2]
    side = (disc > 0) & (t > 0) & (z >= z0) & (z <= z1)
    caps = np.zeros(len(dirs), bool)
    for zc in (z0, z1):
        tc = (zc - origin[2]) / np.where(np.abs(dirs[:, 2]) > 1e-12, dirs[:, 2], 1e-12)
        p = origin[:2] + tc[:, None] * dirs[:, :2]
        caps |= (tc > 0) & (np.linalg.norm(p - centre_xy, axis=1) <= r)
    return side | caps


def _plate_hit(origin, dirs, centre, yaw, w, h, shape):
    n = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    across = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    denom = dirs @ n
    t = ((centre - origin) @ n) / np.where(np.abs(denom) > 1e-12, denom, 1e-12)
    p = origin + t[:, None] * dirs - centre
    return (t > 0) & (plate_sdf(shape, p @ across, p[:, 2], w, h) <= 0)


def render(hit_fn, origin, R) -> np.ndarray:
    """[H,W] bool mask of the pixels whose centre ray hits the object."""
    rays = CAMERA.pixel_rays().reshape(-1, 3) @ R.T
    return hit_fn(origin, rays).reshape(CAMERA.height, CAMERA.width)


def evidence_from_views(hit_fn, views, points: np.ndarray) -> tuple[Evidence, list[np.ndarray]]:
    origins, rays, pixel, mask_list = [], [], [], []
    for origin, R in views:
        mask = render(hit_fn, origin, R)
        if not mask.any():
            continue
        mask_list.append(mask)
        edges = masks.edge_points(mask)
        d = CAMERA.rays(edges) @ R.T
        origins.append(np.repeat(origin[None], len(d), axis=0))
        rays.append(d)
        pixel.append(np.full(len(d), 1.0 / CAMERA.K[0, 0]))
    return Evidence(points, np.concatenate(origins), np.concatenate(rays), np.concatenate(pixel)), mask_list


def cylinder_evidence(centre_xy=(12.0, 4.0), r=0.1, z0=0.12, z1=5.0, n_views=12, noise=0.02, seed=0,
                      visible_fraction=1.0):
    """Views from a car driving along y = 0 towards and past the pole; LiDAR points on the half
    of the surface facing the road (bottom visible_fraction of the height), with range noise."""
    rng = np.random.default_rng(seed)
    centre_xy = np.asarray(centre_xy, float)
    views = [camera_pose(x, 0.0, 0.0) for x in np.linspace(centre_xy[0] - 30, centre_xy[0] - 6, n_views)]
    a = rng.uniform(-np.pi / 2, np.pi / 2, 400) + np.arctan2(-centre_xy[1], 0.0)  # the side facing y = 0
    z = rng.uniform(z0, z0 + visible_fraction * (z1 - z0), 400)
    pts = np.c_[centre_xy[0] + r * np.cos(a), centre_xy[1] + r * np.sin(a), z]
    pts += rng.normal(0, noise, pts.shape) * [1, 1, 0]
    hit = lambda o, d: _cylinder_hit(o, d, centre_xy, r, z0, z1)  # noqa: E731
    return evidence_from_views(hit, views, pts)


def plate_evidence(shape="triangle", centre=(15.0, 4.0, 2.6), yaw=np.pi, w=0.8, h=0.7, n_views=10, noise=0.02,
                   seed=0):
    """A sign facing the oncoming car (yaw pi: facing -x), seen from the road; points on its face."""
    rng = np.random.default_rng(seed)
    centre = np.asarray(centre, float)
    if shape == "circle":
        h = w
    views = [camera_pose(x, 0.0, 0.0) for x in np.linspace(centre[0] - 30, centre[0] - 8, n_views)]
    uv = rng.uniform(-0.5, 0.5, (2000, 2)) * [w, h]
    uv = uv[plate_sdf(shape, uv[:, 0], uv[:, 1], w, h) <= 0][:300]
    across = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    normal = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    pts = centre + uv[:, :1] * across + uv[:, 1:] * [0, 0, 1] + rng.normal(0, noise, (len(uv), 1)) * normal
    hit = lambda o, d: _plate_hit(o, d, centre, yaw, w, h, shape)  # noqa: E731
    return evidence_from_views(hit, views, pts)


class WallDrive:
    """A drive stand-in (the frames, rig, scans and trigger times that Visibility reads): a car
    driving along y = 0 towards a pole whose centre is at POLE_CENTRE, and a wall (y = 3,
    x 23-29 m, 0-4 m high, a parked truck) that hides the pole from the camera in the frames
    from camera x ~ 13.2 m on (frames 7-11) and not before (frames 0-6). Each scan holds the
    wall's face and a building at y = 12 behind the pole where the wall does not hide it from
    the LiDAR."""

    POLE_CENTRE = np.array([30.0, 5.0, 2.5])

    def __init__(self, n_frames: int = 12):
        T_vehicle_camera = np.eye(4)
        T_vehicle_camera[:3, :3], T_vehicle_camera[:3, 3] = R_VC, [1.7, 0.0, 1.5]
        T_vehicle_lidar = np.eye(4)
        T_vehicle_lidar[:3, 3] = [1.0, 0.0, 1.9]
        self.meta = DriveMeta("wall", "test", 10.0, T_vehicle_lidar, T_vehicle_camera, CAMERA, None, True)
        self.frames = pd.DataFrame({"frame": np.arange(n_frames), "t": 0.1 * np.arange(n_frames)})
        T = np.repeat(np.eye(4)[None], n_frames, axis=0)
        T[:, 0, 3] = 2.0 * np.arange(n_frames) - 0.9  # camera x = 2 k + 0.8
        self.track = PoseTrack(self.frames["t"].to_numpy(), T, margin_s=0.1)

    def trigger_time(self, frame: int) -> float:
        return float(self.frames["t"].iat[frame])

    def camera_centre(self, frame: int) -> np.ndarray:
        return (self.track.at(np.array([self.trigger_time(frame)]))[0] @ self.meta.T_vehicle_camera)[:3, 3]

    def scan(self, frame: int) -> Scan:
        T_world_lidar = self.track.at(np.array([self.trigger_time(frame)]))[0] @ self.meta.T_vehicle_lidar
        x, z = np.meshgrid(np.arange(23.0, 29.0, 0.05), np.arange(0.0, 4.0, 0.05))
        wall = np.c_[x.ravel(), np.full(x.size, 3.0), z.ravel()]
        x, z = np.meshgrid(np.arange(0.0, 60.0, 0.1), np.arange(0.0, 10.0, 0.1))
        building = np.c_[x.ravel(), np.full(x.size, 12.0), z.ravel()]
        lidar = T_world_lidar[:3, 3]
        s = (3.0 - lidar[1]) / (building[:, 1] - lidar[1])  # where the line of sight crosses the wall's plane
        at = lidar + s[:, None] * (building - lidar)
        hidden = (at[:, 0] >= 23.0) & (at[:, 0] <= 29.0) & (at[:, 2] <= 4.0)
        xyz = se3.apply(se3.inverse(T_world_lidar), np.vstack([wall, building[~hidden]]))
        n = len(xyz)
        return Scan(xyz.astype(np.float32), np.zeros(n, np.float32), np.full(n, self.trigger_time(frame)),
                    np.zeros(n, np.uint16), np.zeros(n, np.uint16))


def observations_of(ev: Evidence, label: int, n_views: int, shift: np.ndarray, first_id: int = 0) -> list:
    """The evidence of one element split into n_views detections (its points and rays in equal
    parts, moved by shift [3]), as association and fitting take them."""
    from xdmap.mapping.observations import Observation

    p = np.array_split(np.arange(len(ev.points)), n_views)
    r = np.array_split(np.arange(len(ev.rays)), n_views)
    out = []
    for j, (a, b) in enumerate(zip(p, r)):
        origin = ev.origins[b][0] if len(b) else ev.origins[0]
        rays = ev.rays[b]
        out.append(Observation(first_id + j, j, label, ev.points[a] + shift, origin + shift, rays,
                               rays[0] if len(rays) else np.array([1.0, 0.0, 0.0]), float(ev.pixel_rad[0]), len(a)))
    return out
