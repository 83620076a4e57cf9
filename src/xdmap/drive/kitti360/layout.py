"""Where a KITTI-360 drive's files lie (pure paths: the DAG, the resources and the config import
this module alone), the dataset's frame rate and world frame, the import's error, and the scans a
frame range holds."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from xdmap.drive.format import WHOLE_FILE, DriveError


WORLD_FRAME = "kitti360"
FRAME_RATE_HZ = 10.0


class Kitti360Error(DriveError):
    """The KITTI-360 source breaks its published format; names the file (relative to ROOT) and field."""


@dataclass(frozen=True)
class Layout:
    """Paths (relative to root) of one drive's files."""

    root: Path
    drive: str

    def velodyne(self, frame: int) -> str:
        return f"data_3d_raw/{self.drive}/velodyne_points/data/{frame:010d}.bin"

    @property
    def velodyne_times(self) -> str:
        return f"data_3d_raw/{self.drive}/velodyne_points/timestamps.txt"

    def image(self, frame: int) -> str:
        return f"data_2d_raw/{self.drive}/image_00/data_rect/{frame:010d}.png"

    @property
    def image_times(self) -> str:
        return f"data_2d_raw/{self.drive}/image_00/timestamps.txt"

    @property
    def poses(self) -> str:
        return f"data_poses/{self.drive}/poses.txt"

    @cached_property  # looked up on disk once
    def oxts(self) -> str:
        """The OXTS folder: data_poses/{drive}/oxts (the documented layout) or data_poses_oxts/{drive}/oxts."""
        for rel in (f"data_poses/{self.drive}/oxts", f"data_poses_oxts/{self.drive}/oxts"):
            if (self.root / rel / "timestamps.txt").is_file():
                return rel
        raise Kitti360Error(f"data_poses_oxts/{self.drive}/oxts/timestamps.txt", WHOLE_FILE,
                            f"an existing file (or data_poses/{self.drive}/oxts/timestamps.txt)", "no such file")

    @cached_property  # looked up on disk once
    def boxes(self) -> str | None:
        for split in ("train_full", "train"):
            rel = f"data_3d_bboxes/{split}/{self.drive}.xml"
            if (self.root / rel).is_file():
                return rel
        return None


def candidate_frames(layout: Layout, frames: tuple[int, int] | None) -> np.ndarray:
    folder = layout.root / f"data_3d_raw/{layout.drive}/velodyne_points/data"
    if not folder.is_dir():
        raise Kitti360Error(f"data_3d_raw/{layout.drive}/velodyne_points/data", WHOLE_FILE, "an existing folder",
                            "no such folder")
    found = sorted(int(p.stem) for p in folder.glob("*.bin") if p.stem.isdigit() and len(p.stem) == 10)
    out = np.array([f for f in found if frames is None or frames[0] <= f <= frames[1]], np.int64)
    if out.size == 0:
        raise Kitti360Error(f"data_3d_raw/{layout.drive}/velodyne_points/data", WHOLE_FILE,
                            "{frame:010d}.bin scans" + (f" of frames {frames[0]}..{frames[1]}" if frames else ""),
                            f"none of {len(found)}")
    return out


def frame_range(first: int | None, last: int | None) -> tuple[int, int] | None:
    """(first, last) KITTI-360 frame indices, inclusive, where either bound is given (the other
    open); None: every frame."""
    if first is None and last is None:
        return None
    return (0 if first is None else int(first), np.iinfo(np.int64).max if last is None else int(last))
