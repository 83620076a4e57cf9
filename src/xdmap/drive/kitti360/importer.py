"""The import of one drive, one step per line (:func:`import_kitti360`): read the clock, select
the frames, the poses, the LiDAR model, align the GNSS, write the drive."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import io
from xdmap.drive.format import DriveMeta
from xdmap.drive.kitti360.boxes import read_boxes, truth_objects
from xdmap.drive.kitti360.calibration import Calibration, read_calibration
from xdmap.drive.kitti360.layout import (FRAME_RATE_HZ, Kitti360Error, Layout, WHOLE_FILE, WORLD_FRAME,
                                         candidate_frames, frame_range)
from xdmap.drive.kitti360.oxts import (GnssAlignment, OdometryCheck, align_gnss, attitude_table, check_odometry,
                                       gnss_table, mercator_world, odometry_table, read_oxts)
from xdmap.drive.kitti360.poses import pose_track, read_poses
from xdmap.drive.kitti360.text import read_timestamps, seconds
from xdmap.drive.kitti360.velodyne import (DEFAULT_COLUMNS, HDL64E_ELEVATIONS_DEG, MAX_RANGE_M, NOMINAL_SWEEP_S,
                                           ScanStats, log_scans, read_velodyne, sweep_period, velodyne_scan)
from xdmap.drive.writer import DriveWriter
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar

log = logging.getLogger(__name__)


IMAGE_TOLERANCE_S = 0.05
GNSS_MARGIN_S = 1.0


@dataclass(frozen=True)
class Kitti360Import:
    """What an import wrote and left out.

    frames: [F] int64 KITTI-360 frame indices written (also the drive's frame numbers);
    t: [F] float64 trigger times (s); T_world_vehicle: [F,4,4] poses.txt at the triggers;
    interpolated: [F] bool, where poses.txt skips the frame; left_out: reason -> frames;
    gnss: the alignment of the fixes; n_objects: rows of truth/objects.parquet (-1: no box XML);
    odometry: the OXTS increments against poses.txt; reflectance_clipped: points clipped into [0, 1];
    image_offset_ms: median image_00 - velodyne timestamp over the kept frames (NaN: no image times)."""

    path: Path
    frames: np.ndarray
    t: np.ndarray
    T_world_vehicle: np.ndarray
    interpolated: np.ndarray
    left_out: dict[str, list[int]]
    sweep_period_s: float
    gnss: GnssAlignment
    n_objects: int
    odometry: OdometryCheck
    reflectance_clipped: int
    image_offset_ms: float

    def record(self, drive: str) -> dict:
        """The import's report (results/{seq}/import.json): frames written, what was left out and
        why (counts and frames), interpolated poses, the sweep, the GNSS fit and the objects."""
        return {"drive": drive, "frames": int(len(self.frames)), "first_frame": int(self.frames[0]),
                "last_frame": int(self.frames[-1]), "interpolated_poses": int(self.interpolated.sum()),
                "left_out": {reason: {"count": len(frames), "frames": list(map(int, frames))}
                             for reason, frames in self.left_out.items()},
                "sweep_period_s": float(self.sweep_period_s), "gnss_pairs": int(self.gnss.pairs),
                "gnss_rms_m": float(self.gnss.rms_m), "objects": int(self.n_objects),
                "odometry_median_deg": float(self.odometry.median_deg), "odometry_median_m": float(self.odometry.median_m),
                "reflectance_clipped": int(self.reflectance_clipped), "image_offset_ms": float(self.image_offset_ms)}


def select_frames(layout: Layout, candidates: np.ndarray, trigger: np.ndarray, image_t: np.ndarray | None,
                  posed: tuple[int, int]) -> tuple[np.ndarray, dict[str, list[int]]]:
    """The frames to write and, per reason, those left out (see the package doc, xdmap.drive.kitti360)."""
    left = {"no timestamp": [], "no image": [], "image not at the trigger": [], "outside the posed range": [],
            "trigger glitch": []}
    kept: list[int] = []
    for f in candidates:
        t = trigger[f] if f < len(trigger) else np.nan
        ti = image_t[f] if image_t is not None and f < len(image_t) else np.nan
        if not np.isfinite(t):
            left["no timestamp"].append(int(f))
        elif not (layout.root / layout.image(f)).is_file():
            left["no image"].append(int(f))
        elif image_t is not None and not abs(ti - t) <= IMAGE_TOLERANCE_S:
            left["image not at the trigger"].append(int(f))
        elif f < posed[0] or f > posed[1]:
            left["outside the posed range"].append(int(f))
        elif kept and t < trigger[kept[-1]] + NOMINAL_SWEEP_S / 2.0:
            left["trigger glitch"].append(int(f))
        else:
            kept.append(int(f))
    for reason, frames in left.items():
        if frames:
            log.warning("%d frames left out: %s (frames %s)", len(frames), reason,
                        frames if len(frames) <= 10 else f"{frames[:5]} ... {frames[-5:]}")
    return np.array(kept, np.int64), left


def read_image(root: Path, rel: str, size: tuple[int, int]) -> np.ndarray:
    """[H,W,3] uint8 RGB of a rectified image (grey is replicated to RGB, alpha dropped)."""
    try:
        image = io.load_png(root / rel)
    except OSError as e:
        raise Kitti360Error(rel, WHOLE_FILE, "a readable PNG image", str(e)) from e
    width, height = size
    if image.dtype != np.uint8 or image.shape[:2] != (height, width) or image.ndim not in (2, 3):
        raise Kitti360Error(rel, "image", f"8-bit of {width} x {height} (perspective.txt S_rect_00)",
                            f"{image.dtype} of shape {image.shape}")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    return np.ascontiguousarray(image[:, :, :3])


@dataclass(frozen=True)
class Clock:
    """The frames' clock: seconds since the midnight before the first velodyne timestamp (origin);
    trigger [N] per velodyne timestamp line (NaN where none); image_t likewise, None without
    image timestamps."""

    origin: np.datetime64
    trigger: np.ndarray
    image_t: np.ndarray | None


def read_clock(layout: Layout) -> Clock:
    stamps = read_timestamps(layout.root, layout.velodyne_times)
    if not np.any(~np.isnat(stamps)):
        raise Kitti360Error(layout.velodyne_times, WHOLE_FILE, "at least one timestamp", "none")
    origin = stamps[~np.isnat(stamps)][0].astype("datetime64[D]").astype("datetime64[ns]")
    image_t = None
    if (layout.root / layout.image_times).is_file():
        image_t = seconds(read_timestamps(layout.root, layout.image_times), origin)
    else:
        log.info("%s: no image timestamps; images taken at the trigger", layout.drive)
    return Clock(origin, seconds(stamps, origin), image_t)


@dataclass(frozen=True)
class Chosen:
    """The frames to write (kept, with their trigger times t), those left out per reason, and
    the median image - trigger offset (ms; NaN without image timestamps)."""

    kept: np.ndarray
    t: np.ndarray
    left_out: dict[str, list[int]]
    image_offset_ms: float


def choose_frames(layout: Layout, clock: Clock, frames: tuple[int, int] | None, pose_frames: np.ndarray,
                  poses: np.ndarray) -> Chosen:
    kept, left_out = select_frames(layout, candidate_frames(layout, frames), clock.trigger, clock.image_t,
                                   (int(pose_frames[0]), int(pose_frames[-1])))
    if kept.size == 0:
        raise Kitti360Error(layout.velodyne_times, WHOLE_FILE, "at least one frame with a scan, an image, a "
                            "timestamp and a pose", f"none; left out: { {k: len(v) for k, v in left_out.items()} }")
    t = clock.trigger[kept]
    image_offset_ms = float(np.median(clock.image_t[kept] - t) * 1e3) if clock.image_t is not None else float("nan")
    log.info("%s: image_00 - velodyne timestamp offset: median %.3f ms over the kept frames (~0 when the Velodyne "
             "stamp is the moment it faces forward); poses.txt r33 median %.4f (~ -1: the pose frame is z down)",
             layout.drive, image_offset_ms, float(np.median(-poses[:, 2, 2])))
    return Chosen(kept, t, left_out, image_offset_ms)


def frame_poses(chosen: Chosen, pose_frames: np.ndarray, pose_t: np.ndarray, poses: np.ndarray, drive: str
                ) -> tuple[np.ndarray, np.ndarray]:
    """(T_world_vehicle [F,4,4] at the triggers, [F] bool where poses.txt skips the frame)."""
    T_world_vehicle = se3.interpolate(pose_t, poses, chosen.t)
    interpolated = ~np.isin(chosen.kept, pose_frames)
    log.info("%s: %d frames %d..%d, %d with an interpolated pose", drive, len(chosen.kept), chosen.kept[0],
             chosen.kept[-1], int(interpolated.sum()))
    return T_world_vehicle, interpolated


def read_gnss(layout: Layout, clock: Clock, t: np.ndarray, pose_t: np.ndarray, poses: np.ndarray
              ) -> tuple[pd.DataFrame, GnssAlignment]:
    """The OXTS samples within the frames' span +- GNSS_MARGIN_S and the fixes' alignment."""
    oxts = read_oxts(layout.root, layout.oxts, clock.origin, (t[0] - GNSS_MARGIN_S, t[-1] + GNSS_MARGIN_S))
    if len(oxts) == 0:
        raise Kitti360Error(f"{layout.oxts}/timestamps.txt", WHOLE_FILE, f"OXTS samples within the frames' span "
                            f"+- {GNSS_MARGIN_S:g} s [{t[0] - GNSS_MARGIN_S:.3f}, {t[-1] + GNSS_MARGIN_S:.3f}] s",
                            "none with a data file")
    merc = mercator_world(oxts["lat"], oxts["lon"], oxts["alt"])
    return oxts, align_gnss(merc, oxts["t"].to_numpy(np.float64), pose_t, poses)


def read_objects(layout: Layout, chosen: Chosen, poses: np.ndarray) -> pd.DataFrame | None:
    """truth/objects.parquet's rows from the box XML; None where the download has none."""
    if layout.boxes is None:
        log.info("%s: no 3D box XML: no truth/objects.parquet", layout.drive)
        return None
    return truth_objects(read_boxes(layout.root, layout.boxes), (int(chosen.kept[0]), int(chosen.kept[-1])),
                         poses[:, :2, 3])


def drive_meta(sequence: str, calib: Calibration, lidar: SphericalLidar) -> DriveMeta:
    return DriveMeta(sequence=sequence, world_frame=WORLD_FRAME, frame_rate_hz=FRAME_RATE_HZ,
                     T_vehicle_lidar=calib.T_vehicle_lidar, T_vehicle_camera=calib.T_vehicle_camera,
                     camera=PinholeCamera(K=calib.K, width=calib.size[0], height=calib.size[1]), lidar=lidar,
                     synthetic=False)


def write_drive(out: str | Path, meta: DriveMeta, layout: Layout, chosen: Chosen, image_size: tuple[int, int],
                oxts: pd.DataFrame, alignment: GnssAlignment, objects: pd.DataFrame | None, pose_t: np.ndarray,
                poses: np.ndarray) -> tuple[ScanStats, OdometryCheck]:
    """The raw drive (atomic, validated deep): every chosen frame's scan and image, then the GNSS,
    attitude, odometry (checked against poses.txt) and true objects."""
    stats = ScanStats()
    with DriveWriter.create(out, meta) as writer:
        for frame, t_frame in zip(chosen.kept, chosen.t):
            scan = velodyne_scan(read_velodyne(layout.root, layout.velodyne(frame)), float(t_frame), meta.lidar, stats)
            writer.add_frame(int(frame), float(t_frame), scan, read_image(layout.root, layout.image(frame), image_size))
        writer.write_table("gnss.parquet", gnss_table(oxts, alignment.T))
        if len(oxts) >= 2:
            writer.write_table("attitude.parquet", attitude_table(oxts))
        else:
            log.warning("%s: one OXTS sample in the frames' span: no attitude.parquet (the poses are held level)",
                        layout.drive)
        odometry = odometry_table(oxts)
        odometry_check = check_odometry(odometry, pose_t, poses, layout.oxts, layout.poses)
        writer.write_table("odometry.parquet", odometry)
        if objects is not None:
            writer.write_table("truth/objects.parquet", objects)
    return stats, odometry_check


def import_kitti360(root: str | Path, drive: str, out: str | Path, sequence: str,
                    frames: tuple[int, int] | None = None, columns: int = DEFAULT_COLUMNS,
                    elevations_deg: np.ndarray = HDL64E_ELEVATIONS_DEG, max_range_m: float = MAX_RANGE_M
                    ) -> Kitti360Import:
    """Write KITTI-360 drive ``drive`` under ``root`` as the raw drive ``out`` named ``sequence``;
    ``frames``: (first, last) KITTI-360 frame indices, inclusive (None: all). Raises Kitti360Error
    on bad source data, DriveError if the result breaks the contract (nothing is left behind)."""
    layout = Layout(Path(root), drive)
    calib = read_calibration(layout.root)
    clock = read_clock(layout)
    pose_frames, poses = read_poses(layout.root, layout.poses)
    pose_t, poses = pose_track(pose_frames, poses, clock.trigger, layout)
    chosen = choose_frames(layout, clock, frames, pose_frames, poses)
    T_world_vehicle, interpolated = frame_poses(chosen, pose_frames, pose_t, poses, drive)
    lidar = SphericalLidar(np.asarray(elevations_deg, np.float64), int(columns), sweep_period(chosen.t),
                           float(max_range_m), 0.0)
    oxts, alignment = read_gnss(layout, clock, chosen.t, pose_t, poses)
    objects = read_objects(layout, chosen, poses)
    stats, odometry = write_drive(out, drive_meta(sequence, calib, lidar), layout, chosen, calib.size, oxts, alignment,
                                  objects, pose_t, poses)
    log_scans(drive, stats)
    return Kitti360Import(Path(out), chosen.kept, chosen.t, T_world_vehicle, interpolated, chosen.left_out,
                          lidar.sweep_period_s, alignment, -1 if objects is None else len(objects), odometry,
                          stats.reflectance_clipped, chosen.image_offset_ms)


def import_sequence(section: dict, sequence: str, out: str | Path) -> Kitti360Import:
    """Import the drive of a config's validated ``sequences.<id>.kitti360`` section (root, drive,
    first, last, columns) as sequence ``sequence`` at ``out``."""
    return import_kitti360(section["root"], section["drive"], out, sequence,
                           frame_range(section["first"], section["last"]), int(section["columns"]))
