"""Simulate one sequence: drive the route and record every sensor into a raw-drive folder."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from xdmap import seeding
from xdmap.drive.format import DriveMeta
from xdmap.drive.writer import DriveWriter, poses_table
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar
from xdmap.sim import sensors
from xdmap.sim.city import City, CityParams, build_city
from xdmap.sim.scene import MovingCars, Scene
from xdmap.sim.trajectory import Trajectory, drive

log = logging.getLogger(__name__)

TRAJECTORY_RATE_HZ = 100.0


@dataclass(frozen=True)
class Rig:
    lidar: SphericalLidar
    camera: PinholeCamera
    T_vehicle_lidar: np.ndarray
    T_vehicle_camera: np.ndarray
    frame_rate_hz: float
    lidar_noise: sensors.LidarNoise
    camera_noise_dn: float
    gnss: sensors.GnssNoise
    odometry: sensors.OdometryNoise

    @staticmethod
    def from_config(sensor_cfg: dict) -> "Rig":
        lc, cc, rc = sensor_cfg["lidar"], sensor_cfg["camera"], sensor_cfg["rig"]
        if lc["elevations_deg"] is not None:
            lidar = SphericalLidar(np.array(lc["elevations_deg"], float), lc["columns"], lc["sweep_period_s"],
                                   lc["max_range_m"], lc["min_range_m"])
        else:
            lidar = SphericalLidar.uniform(lc["rows"], lc["fov_up_deg"], lc["fov_down_deg"], lc["columns"],
                                           lc["sweep_period_s"], lc["max_range_m"], lc["min_range_m"])
        return Rig(
            lidar=lidar,
            camera=PinholeCamera.from_hfov(cc["width"], cc["height"], cc["hfov_deg"]),
            T_vehicle_lidar=se3.make(np.eye(3), rc["lidar_xyz_m"]),
            T_vehicle_camera=se3.make(camera_rotation(rc["camera_pitch_deg"]), rc["camera_xyz_m"]),
            frame_rate_hz=sensor_cfg["frame_rate_hz"],
            lidar_noise=sensors.LidarNoise(lc["range_noise_m"], lc["dropout"]),
            camera_noise_dn=cc["noise_dn"],
            gnss=sensors.GnssNoise(**sensor_cfg["gnss"]),
            odometry=sensors.OdometryNoise(**sensor_cfg["odometry"]),
        )


def camera_rotation(pitch_down_deg: float) -> np.ndarray:
    """R_vehicle_camera: OpenCV camera (x right, y down, z forward) looking along vehicle x, pitched down."""
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    p = np.radians(pitch_down_deg)
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(p), -np.sin(p)], [0.0, np.sin(p), np.cos(p)]])
    return base @ pitch


def city_from_config(name: str, config: dict) -> City:
    return city_from_spec(name, config["cities"][name], config["seed"])


def city_from_spec(name: str, spec: dict, seed: int) -> City:
    """The city ``name`` from its validated config section and the master seed."""
    return build_city(name, CityParams.from_config(spec), seeding.rng(seed, "city", name))


def trigger_times(trajectory: Trajectory, rig: Rig) -> np.ndarray:
    """Frame trigger times: every sweep lies wholly inside the drive."""
    half = rig.lidar.sweep_period_s / 2.0
    return np.arange(half, trajectory.duration - half, 1.0 / rig.frame_rate_hz)


def simulate_sequence(sequence: str, city: City, route: list[tuple[int, int]], speed_mps: float, rig: Rig,
                      seed: int, out_dir: str | Path, nthreads: int = 1) -> Path:
    """Write the raw drive of one sequence to out_dir (atomically, validated)."""
    trajectory = drive(city, route, speed_mps)
    moving, left_out = MovingCars.from_city(city, exclude=set(trajectory.edges))
    log.info("%s: route %.0f m, %.1f s; %d moving cars (%d in the ego's own lanes left out)", sequence,
             trajectory.length, trajectory.duration, len(moving.ids), left_out)
    scene = Scene(city, moving)
    times = trigger_times(trajectory, rig)
    if len(times) == 0:
        raise ValueError(f"sequence {sequence}: route too short for one frame ({trajectory.duration:.2f} s)")
    meta = DriveMeta(sequence=sequence, world_frame=city.name, frame_rate_hz=rig.frame_rate_hz,
                     T_vehicle_lidar=rig.T_vehicle_lidar, T_vehicle_camera=rig.T_vehicle_camera,
                     camera=rig.camera, lidar=rig.lidar, synthetic=True)
    rays_cam = rig.camera.pixel_rays()
    with DriveWriter.create(out_dir, meta) as writer:
        for frame, t in enumerate(tqdm(times, desc=f"simulate {sequence}", unit="frame", mininterval=5.0)):
            rng = seeding.rng(seed, "frame", sequence, frame)
            scan, truth = sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, t, rig.lidar_noise,
                                             rng, nthreads)
            image, ids = sensors.camera_image(scene, rig.camera, rays_cam, rig.T_vehicle_camera, trajectory, t,
                                              rig.camera_noise_dn, rng, nthreads)
            writer.add_frame(frame, float(t), scan, image)
            writer.add_truth_frame(frame, truth.semantic, truth.instance, truth.object, ids)
        writer.write_table("gnss.parquet", sensors.gnss_fixes(trajectory, rig.gnss, seeding.rng(seed, "gnss", sequence)))
        writer.write_table("odometry.parquet",
                           sensors.odometry(trajectory, rig.odometry, seeding.rng(seed, "odometry", sequence)))
        truth_poses = poses_table(times, trajectory.poses(times))
        truth_poses.insert(0, "frame", np.arange(len(times), dtype=np.int64))
        writer.write_table("truth/poses.parquet", truth_poses)
        dense = np.arange(0.0, trajectory.duration, 1.0 / TRAJECTORY_RATE_HZ)
        writer.write_table("truth/trajectory.parquet", poses_table(dense, trajectory.poses(dense)))
        writer.write_table("truth/objects.parquet", city.objects)
    log.info("%s: wrote %d frames to %s", sequence, len(times), out_dir)
    return Path(out_dir)
