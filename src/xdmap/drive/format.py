"""The raw-drive format: one folder per sequence, the input contract of the pipeline.

Layout (every path relative to the drive folder)::

    drive.yaml                  metadata and sensor rig (see DriveMeta.to_yaml)
    frames.parquet              one row per frame: frame int64, t float64 (trigger time, s),
                                lidar str, camera str (relative file names)
    lidar/{frame:06d}.npz       raw scan in the LiDAR frame *as measured*, not motion compensated:
                                  xyz        [N,3] float32  m, LiDAR frame at the point's own time
                                  intensity  [N]   float32  reflectance in [0, 1]
                                  t          [N]   float64  measurement time, s (same clock as frames.t)
                                  ring       [N]   uint16   beam index, 0 = highest beam
                                  column     [N]   uint16   firing column, 0 = rear, clockwise
    camera/{frame:06d}.png      RGB uint8 image, global shutter at the trigger time
    gnss.parquet                t, x, y, z (world frame, m), sigma_xy, sigma_z (stated 1-sigma, m)
    odometry.parquet            t0, t1, dx, dy, dz, qx, qy, qz, qw: the motion T_{v(t0) v(t1)}
                                (wheel/IMU), sigma_trans (m), sigma_rot (rad), stated 1-sigma
    attitude.parquet            optional: t, roll, pitch (rad), sigma (rad, stated 1-sigma): the
                                vehicle's tilt against gravity from an IMU, the world frame's z being
                                up (T_world_vehicle rotation = Rz(yaw) Ry(pitch) Rx(roll)). Where it
                                is given, the pose stage holds roll and pitch to it instead of to level.
    truth/                      read by evaluation rules, never by the pipeline's estimation steps.
                                A synthetic drive holds all of it; a real drive may hold
                                truth/objects.parquet alone (its annotated objects, e.g. from
                                KITTI-360's 3D boxes) and nothing else: no true poses, no per-point
                                or per-pixel truth (drive.yaml synthetic: false).
      poses.parquet             frame, t, x, y, z, qx, qy, qz, qw   T_world_vehicle at trigger times
      trajectory.parquet        t, x, y, z, qx, qy, qz, qw          T_world_vehicle, densely sampled
      objects.parquet           synthetic: every object of the city: id, kind, label, shape and
                                parameters (xdmap.sim.city). Real (annotated): exactly the columns of
                                ANNOTATED_OBJECT_COLUMNS, one row per object, world frame, m, rad:
                                  id        int64  unique, > 0
                                  kind      str    a key of labels.KINDS
                                  label     int    the kind's semantic class (labels.KINDS)
                                  instance  int64  the object's id in its source (KITTI-360: its global id)
                                  shape     str    one of ANNOTATED_SHAPES; 'plate': a sign whose outline
                                                   (rectangle, circle, triangle) the annotation does not give
                                  x, y, z   float64 finite; cylinder/box: bottom centre, sphere/plates: centre
                                  radius, height, width, length, yaw  float64, NaN where the shape has none
                                                   (yaw of plates: azimuth of the front normal)
      points/{frame:06d}.npz    semantic [N] uint8, instance [N] uint32, object [N] uint32
      semantickitti/{frame:06d}.label  the same labels as SemanticKITTI uint32 (instance << 16 | semantic)
      camera_ids/{frame:06d}.png       [H,W] uint16 object id per pixel, 0 = nothing (sky)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar

FORMAT_VERSION = 1

FRAMES_COLUMNS = {"frame": "int64", "t": "float64", "lidar": "string", "camera": "string"}
GNSS_COLUMNS = {"t": "float64", "x": "float64", "y": "float64", "z": "float64", "sigma_xy": "float64", "sigma_z": "float64"}
ODOMETRY_COLUMNS = {
    "t0": "float64", "t1": "float64",
    "dx": "float64", "dy": "float64", "dz": "float64",
    "qx": "float64", "qy": "float64", "qz": "float64", "qw": "float64",
    "sigma_trans": "float64", "sigma_rot": "float64",
}
ATTITUDE_FILE = "attitude.parquet"
ATTITUDE_COLUMNS = {"t": "float64", "roll": "float64", "pitch": "float64", "sigma": "float64"}
POSE_COLUMNS = {"t": "float64", "x": "float64", "y": "float64", "z": "float64",
                "qx": "float64", "qy": "float64", "qz": "float64", "qw": "float64"}
# name -> (dtype, trailing shape); the leading dimension N is shared by all arrays of a scan
SCAN_ARRAYS = {
    "xyz": ("float32", (3,)),
    "intensity": ("float32", ()),
    "t": ("float64", ()),
    "ring": ("uint16", ()),
    "column": ("uint16", ()),
}
TRUTH_POINT_ARRAYS = {"semantic": ("uint8", ()), "instance": ("uint32", ()), "object": ("uint32", ())}
TRUTH_OBJECTS_FILE = "truth/objects.parquet"
# truth/objects.parquet of a real (annotated) drive; "int64" accepts any integer dtype (labels are uint8)
ANNOTATED_OBJECT_COLUMNS = {
    "id": "int64", "kind": "string", "label": "int64", "instance": "int64", "shape": "string",
    "x": "float64", "y": "float64", "z": "float64",
    "radius": "float64", "height": "float64", "width": "float64", "length": "float64", "yaw": "float64",
}
ANNOTATED_SHAPES = ("cylinder", "box", "sphere", "rectangle", "circle", "triangle", "plate")


WHOLE_FILE = "<file>"  # the field of errors about a file as a whole (missing, unreadable)


class DriveError(ValueError):
    """A drive violates the contract. The message names the file, the field and the expectation."""

    def __init__(self, file: str | Path, field: str, expected: str, found: str | None = None):
        self.file, self.field, self.expected, self.found = str(file), field, expected, found
        msg = f"{file}: field '{field}': expected {expected}"
        if found is not None:
            msg += f", found {found}"
        super().__init__(msg)


def lidar_file(frame: int) -> str:
    return f"lidar/{frame:06d}.npz"


def camera_file(frame: int) -> str:
    return f"camera/{frame:06d}.png"


def truth_points_file(frame: int) -> str:
    return f"truth/points/{frame:06d}.npz"


def truth_label_file(frame: int) -> str:
    return f"truth/semantickitti/{frame:06d}.label"


def truth_camera_ids_file(frame: int) -> str:
    return f"truth/camera_ids/{frame:06d}.png"


@dataclass(frozen=True, eq=False)
class Scan:
    """One raw LiDAR sweep; arrays as documented in the module docstring."""

    xyz: np.ndarray
    intensity: np.ndarray
    t: np.ndarray
    ring: np.ndarray
    column: np.ndarray

    def __len__(self) -> int:
        return len(self.xyz)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in SCAN_ARRAYS}


@dataclass(frozen=True, eq=False)
class DriveMeta:
    """Contents of drive.yaml."""

    sequence: str
    world_frame: str
    frame_rate_hz: float
    T_vehicle_lidar: np.ndarray
    T_vehicle_camera: np.ndarray
    camera: PinholeCamera
    lidar: SphericalLidar
    synthetic: bool

    @property
    def T_camera_lidar(self) -> np.ndarray:
        """[4,4] LiDAR frame -> camera frame, from the rig."""
        return se3.compose(se3.inverse(self.T_vehicle_camera), self.T_vehicle_lidar)

    def to_yaml(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "sequence": self.sequence,
            "world_frame": self.world_frame,
            "frame_rate_hz": float(self.frame_rate_hz),
            "synthetic": bool(self.synthetic),
            "rig": {
                "T_vehicle_lidar": np.asarray(self.T_vehicle_lidar, dtype=float).tolist(),
                "T_vehicle_camera": np.asarray(self.T_vehicle_camera, dtype=float).tolist(),
            },
            "camera": {
                "width": int(self.camera.width),
                "height": int(self.camera.height),
                "K": np.asarray(self.camera.K, dtype=float).tolist(),
                "distortion": np.asarray(self.camera.distortion, dtype=float).tolist(),
            },
            "lidar": {
                "elevations_deg": np.asarray(self.lidar.elevations_deg, dtype=float).tolist(),
                "columns": int(self.lidar.columns),
                "sweep_period_s": float(self.lidar.sweep_period_s),
                "max_range_m": float(self.lidar.max_range_m),
                "min_range_m": float(self.lidar.min_range_m),
            },
        }
