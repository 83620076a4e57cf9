"""Simulate one sequence: drive the route and record every sensor into a raw-drive folder."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from xdmap import seeding
from xdmap.parallel import even_part
from xdmap.drive.format import DriveError, DriveMeta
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


@dataclass(frozen=True)
class Simulation:
    """One sequence's drive as the simulator plans it: the route, the scene and the trigger times.
    Every frame draws from its own random stream (seed, "frame", sequence, frame) and the tables
    from their own, so any part of the frames can be simulated alone (:func:`simulate_part`) and the
    parts assembled (:func:`assemble_drive`) into the bytes of one whole run."""

    sequence: str
    city: City
    trajectory: Trajectory
    scene: Scene
    rig: Rig
    seed: int
    times: np.ndarray

    @staticmethod
    def plan(sequence: str, city: City, route: list[tuple[int, int]], speed_mps: float, rig: Rig,
             seed: int) -> "Simulation":
        trajectory = drive(city, route, speed_mps)
        moving, left_out = MovingCars.from_city(city, exclude=set(trajectory.edges))
        log.info("%s: route %.0f m, %.1f s; %d moving cars (%d in the ego's own lanes left out)", sequence,
                 trajectory.length, trajectory.duration, len(moving.ids), left_out)
        times = trigger_times(trajectory, rig)
        if len(times) == 0:
            raise ValueError(f"sequence {sequence}: route too short for one frame ({trajectory.duration:.2f} s)")
        return Simulation(sequence, city, trajectory, Scene(city, moving), rig, seed, times)

    @staticmethod
    def from_config(sequence: str, city: City, spec: dict, sensors: dict, seed: int) -> "Simulation":
        """From a sequence's validated config section, the sensors section and the master seed."""
        return Simulation.plan(sequence, city, [tuple(j) for j in spec["route"]], spec["speed_mps"],
                               Rig.from_config(sensors), seed)

    @property
    def meta(self) -> DriveMeta:
        rig = self.rig
        return DriveMeta(sequence=self.sequence, world_frame=self.city.name, frame_rate_hz=rig.frame_rate_hz,
                         T_vehicle_lidar=rig.T_vehicle_lidar, T_vehicle_camera=rig.T_vehicle_camera,
                         camera=rig.camera, lidar=rig.lidar, synthetic=True)

    def write_frames(self, writer: DriveWriter, frames: np.ndarray, nthreads: int = 1) -> None:
        """Simulate ``frames`` (frame numbers, 0-based positions in :attr:`times`) into ``writer``."""
        rig, rays_cam = self.rig, self.rig.camera.pixel_rays()
        for frame in tqdm(frames, desc=f"simulate {self.sequence}", unit="frame", mininterval=5.0):
            t = self.times[frame]
            rng = seeding.rng(self.seed, "frame", self.sequence, int(frame))
            scan, truth = sensors.lidar_scan(self.scene, rig.lidar, rig.T_vehicle_lidar, self.trajectory, t,
                                             rig.lidar_noise, rng, nthreads)
            image, ids = sensors.camera_image(self.scene, rig.camera, rays_cam, rig.T_vehicle_camera,
                                              self.trajectory, t, rig.camera_noise_dn, rng, nthreads)
            writer.add_frame(int(frame), float(t), scan, image)
            writer.add_truth_frame(int(frame), truth.semantic, truth.instance, truth.object, ids)

    def write_tables(self, writer: DriveWriter) -> None:
        """GNSS, odometry and the truth's poses, trajectory and objects."""
        rig, seq, times, trajectory = self.rig, self.sequence, self.times, self.trajectory
        writer.write_table("gnss.parquet", sensors.gnss_fixes(trajectory, rig.gnss, seeding.rng(self.seed, "gnss", seq)))
        writer.write_table("odometry.parquet",
                           sensors.odometry(trajectory, rig.odometry, seeding.rng(self.seed, "odometry", seq)))
        truth_poses = poses_table(times, trajectory.poses(times))
        truth_poses.insert(0, "frame", np.arange(len(times), dtype=np.int64))
        writer.write_table("truth/poses.parquet", truth_poses)
        dense = np.arange(0.0, trajectory.duration, 1.0 / TRAJECTORY_RATE_HZ)
        writer.write_table("truth/trajectory.parquet", poses_table(dense, trajectory.poses(dense)))
        writer.write_table("truth/objects.parquet", self.city.objects)


def simulate_sequence(sequence: str, city: City, route: list[tuple[int, int]], speed_mps: float, rig: Rig,
                      seed: int, out_dir: str | Path, nthreads: int = 1) -> Path:
    """Write the raw drive of one sequence to out_dir (atomically, validated), in one piece."""
    sim = Simulation.plan(sequence, city, route, speed_mps, rig, seed)
    with DriveWriter.create(out_dir, sim.meta) as writer:
        sim.write_frames(writer, np.arange(len(sim.times)), nthreads)
        sim.write_tables(writer)
    log.info("%s: wrote %d frames to %s", sequence, len(sim.times), out_dir)
    return Path(out_dir)


def simulate_part(sim: Simulation, chunk: int, chunks: int, out_dir: str | Path, nthreads: int = 1) -> Path:
    """Write part ``chunk`` (0-based) of ``chunks`` of a sequence's frames to out_dir (atomically):
    the files of its frames in the drive's layout and their table (xdmap.drive.writer.PART_FRAMES)."""
    sequence = sim.sequence
    frames = even_part(np.arange(len(sim.times), dtype=np.int64), chunk, chunks)
    with DriveWriter.create(out_dir, sim.meta, part=True) as writer:
        sim.write_frames(writer, frames, nthreads)
    log.info("%s: part %d of %d, %d of %d frames (%s) written to %s", sequence, chunk + 1, chunks, len(frames),
             len(sim.times), f"{frames[0]}..{frames[-1]}" if len(frames) else "none", out_dir)
    return Path(out_dir)


def assemble_drive(sim: Simulation, parts: list[str | Path], out_dir: str | Path) -> Path:
    """Write the raw drive of a sequence (atomically, validated) from the parts :func:`simulate_part`
    wrote, and its tables: the bytes of :func:`simulate_sequence`. Parts that do not hold every
    frame once are a DriveError naming the part (or the frames missing)."""
    sequence = sim.sequence
    with DriveWriter.create(out_dir, sim.meta) as writer:
        held = [f for part in parts for f in writer.adopt_part(part)]
        missing = sorted(set(range(len(sim.times))) - set(held))
        if missing or len(held) != len(sim.times):
            raise DriveError(Path(out_dir), "frames", f"frames 0..{len(sim.times) - 1} from the {len(parts)} parts",
                             f"{len(missing)} missing, e.g. {missing[:5]}" if missing else
                             f"frames beyond them: {sorted(set(held) - set(range(len(sim.times))))[:5]}")
        sim.write_tables(writer)
    log.info("%s: assembled %d frames from %d parts into %s", sequence, len(sim.times), len(parts), out_dir)
    return Path(out_dir)
