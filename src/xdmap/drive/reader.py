"""Read access to a raw drive folder, validated on opening and file by file on access."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from xdmap.drive import checks
from xdmap.drive import format as fmt
from xdmap.drive import validate as v
from xdmap.drive.format import DriveMeta, Scan
from xdmap.geometry import se3


class RawDrive:
    """A validated drive. Tables are held in memory; scans, images and per-frame truth are
    loaded (and checked, with the same checks as deep validation) on each call.

    Usage::

        drive = RawDrive.open(path)          # shallow validation; deep=True checks every file
        scan = drive.scan(drive.frames.frame[0])
    """

    def __init__(self, path: Path, contents: v.DriveContents):
        self.path = path
        self.meta: DriveMeta = contents.meta
        self.frames: pd.DataFrame = contents.frames
        self.gnss: pd.DataFrame = contents.gnss
        self.odometry: pd.DataFrame = contents.odometry
        self.attitude: pd.DataFrame | None = contents.attitude  # attitude.parquet, or None
        self.summary: v.DriveSummary = contents.summary
        self._truth = contents.truth
        self._objects = contents.objects
        self._rows = {int(frame): row for row, frame in enumerate(self.frames["frame"])}

    @classmethod
    def open(cls, path: str | Path, deep: bool = False) -> "RawDrive":
        """Validate the drive (shallow by default) and open it; raises DriveError."""
        path = Path(path)
        return cls(path, v.inspect_drive(path, deep=deep))

    def __repr__(self) -> str:
        return f"RawDrive({str(self.path)!r}, sequence={self.meta.sequence!r}, frames={len(self.frames)})"

    def _row(self, frame: int) -> int:
        try:
            return self._rows[int(frame)]
        except KeyError:
            raise KeyError(f"{self.path}: frame {frame} is not in frames.parquet") from None

    def trigger_time(self, frame: int) -> float:
        """Trigger time (s) of a frame: its scan's reference time and its image's exposure."""
        return float(self.frames["t"].iat[self._row(frame)])

    # ------------------------------------------------------------------ sensor data

    def scan(self, frame: int) -> Scan:
        """The raw scan of a frame, checked against the contract."""
        row = self._row(frame)
        name = self.frames["lidar"].iat[row]
        return checks.check_scan(checks.load_npz(self.path, name), self.meta, float(self.frames["t"].iat[row]), name)

    def image(self, frame: int) -> np.ndarray:
        """[H, W, 3] uint8 RGB camera image of a frame."""
        name = self.frames["camera"].iat[self._row(frame)]
        shape = (self.meta.camera.height, self.meta.camera.width, 3)
        return checks.check_image(checks.load_image(self.path, name), shape, "uint8", name, "an RGB image")

    @staticmethod
    def poses_matrix(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """(t [N], T [N, 4, 4]) from a pose table with columns t, x, y, z, qx, qy, qz, qw."""
        xyz = table[["x", "y", "z"]].to_numpy(np.float64)
        quat = table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
        return table["t"].to_numpy(np.float64), se3.from_xyz_quat(xyz, quat)

    # ------------------------------------------------------------------ ground truth

    @property
    def has_truth(self) -> bool:
        """The whole synthetic truth: true poses, objects, per-point labels and camera ids."""
        return self._truth is not None

    @property
    def has_truth_objects(self) -> bool:
        """True objects to score a map against: a synthetic drive's, or a real drive's annotations
        (truth/objects.parquet alone, see xdmap.drive.format)."""
        return self._objects is not None

    def _truth_table(self, name: str) -> pd.DataFrame:
        self._require_truth()
        return self._truth[name]

    def _require_truth(self) -> None:
        if self._truth is None:
            raise FileNotFoundError(f"{self.path}: no truth/ folder (not a synthetic drive)")

    def truth_poses(self) -> pd.DataFrame:
        """T_world_vehicle at the frames' trigger times: frame, t, x, y, z, qx, qy, qz, qw."""
        return self._truth_table("poses")

    def truth_trajectory(self) -> pd.DataFrame:
        """T_world_vehicle, densely sampled: t, x, y, z, qx, qy, qz, qw."""
        return self._truth_table("trajectory")

    def truth_objects(self) -> pd.DataFrame:
        """The true objects (synthetic city or real annotations); FileNotFoundError without."""
        if self._objects is None:
            raise FileNotFoundError(f"{self.path}: no {fmt.TRUTH_OBJECTS_FILE} (neither a synthetic drive nor an "
                                    "annotated real one)")
        return self._objects

    def truth_points(self, frame: int) -> dict[str, np.ndarray]:
        """Per-point labels of a frame's scan: semantic [N] uint8, instance [N] uint32, object [N] uint32."""
        self._require_truth()
        n = len(self.scan(frame))
        name = v.truth_points_file(int(frame))
        arrays = checks.load_npz(self.path, name)
        checks.check_arrays(arrays, fmt.TRUTH_POINT_ARRAYS, name, n=n)
        return arrays

    def camera_ids(self, frame: int) -> np.ndarray:
        """[H, W] uint16 object id per pixel of a frame's image, 0 = nothing."""
        self._require_truth()
        self._row(frame)
        name = v.truth_camera_ids_file(int(frame))
        shape = (self.meta.camera.height, self.meta.camera.width)
        return checks.check_image(checks.load_image(self.path, name), shape, "uint16", name, "an object-id image")
