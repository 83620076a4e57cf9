"""Writes a raw drive folder atomically: it appears under its final name only once complete
and valid, so a failed or interrupted writer leaves nothing half-written behind."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator

import numpy as np
import pandas as pd

from xdmap import io
from xdmap.drive import format as fmt
from xdmap.drive.validate import read_parquet, validate_drive
from xdmap.formats import semantickitti
from xdmap.geometry import se3


def frame_files(frame: int) -> tuple[str, ...]:
    """The files of one frame of a synthetic drive: scan, image, and the truth's points, label and
    camera ids."""
    return (fmt.lidar_file(frame), fmt.camera_file(frame), fmt.truth_points_file(frame),
            fmt.truth_label_file(frame), fmt.truth_camera_ids_file(frame))


def poses_table(times: np.ndarray, T: np.ndarray) -> pd.DataFrame:
    """Pose table (t, x, y, z, qx, qy, qz, qw) from [N] times and [N,4,4] transforms."""
    xyz, q = se3.to_xyz_quat(T)
    return pd.DataFrame({"t": np.asarray(times, np.float64), "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                         "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})


PART_FRAMES = "part_frames.parquet"
"""The frames table of a part: a folder of some frames' files in the drive's layout."""


class DriveWriter:
    """Usage::

        with DriveWriter.create(path, meta) as w:
            w.add_frame(frame, t, scan, image)
            ...
            w.write_table("gnss.parquet", gnss)

    ``create(path, meta, part=True)`` writes a part instead: some frames' files in the drive's
    layout and their table (PART_FRAMES), no drive.yaml and no tables, not validated as a drive;
    a whole drive's writer takes parts in with :meth:`adopt_part` (the same bytes as writing
    their frames itself).
    """

    def __init__(self, root: Path, meta: fmt.DriveMeta, part: bool = False):
        self.root, self.meta, self.part = root, meta, part
        self._frames: list[dict] = []
        for sub in ("lidar", "camera"):
            (root / sub).mkdir(parents=True, exist_ok=True)

    @classmethod
    @contextlib.contextmanager
    def create(cls, path: str | Path, meta: fmt.DriveMeta, part: bool = False) -> Iterator["DriveWriter"]:
        with io.atomic_dir(path) as tmp:
            writer = cls(tmp, meta, part)
            yield writer
            writer._finish()

    def adopt_part(self, part: str | Path) -> list[int]:
        """Take in a part's frames: its files are hard-linked (copied across file systems) into the
        drive under the same names; returns its frames. A frame the drive already holds, a file of
        the part that its table does not list, or a missing one is a DriveError naming the part
        (hidden files are not looked at)."""
        part = Path(part)
        table = read_parquet(part, PART_FRAMES, fmt.FRAMES_COLUMNS)
        frames = table["frame"].astype(int).tolist()
        held = sorted({row["frame"] for row in self._frames} & set(frames))
        if held:
            raise fmt.DriveError(part / PART_FRAMES, "frame", "frames in no other part", f"{held[:5]} in an earlier one")
        expected = {name for f in frames for name in frame_files(f)}
        # hidden files are not frames' (Snakemake marks a folder output with .snakemake_timestamp)
        found = {str(p.relative_to(part)) for p in part.rglob("*")
                 if p.is_file() and p.name != PART_FRAMES and not p.name.startswith(".")}
        if found != expected:
            extra, missing = sorted(found - expected)[:3], sorted(expected - found)[:3]
            raise fmt.DriveError(part, "files", f"the files of its {len(frames)} frames and no other",
                                 f"{'unlisted ' + str(extra) if extra else ''}{' missing ' + str(missing) if missing else ''}")
        for name in sorted(expected):
            io.link_or_copy(part / name, self.root / name)
        self._frames += table.to_dict("records")
        return frames

    def add_frame(self, frame: int, t: float, scan: fmt.Scan, image: np.ndarray) -> None:
        io.save_npz(self.root / fmt.lidar_file(frame), **scan.arrays())
        io.save_png(self.root / fmt.camera_file(frame), image)
        self._frames.append({"frame": frame, "t": t, "lidar": fmt.lidar_file(frame), "camera": fmt.camera_file(frame)})

    def add_truth_frame(self, frame: int, semantic: np.ndarray, instance: np.ndarray, obj: np.ndarray,
                        camera_ids: np.ndarray) -> None:
        io.save_npz(self.root / fmt.truth_points_file(frame), semantic=semantic, instance=instance, object=obj)
        try:
            label = semantickitti.pack_label(semantic, instance)
        except ValueError as err:
            raise ValueError(f"{fmt.truth_label_file(frame)}: {err}") from err
        with io.atomic_path(self.root / fmt.truth_label_file(frame)) as tmp:
            label.astype("<u4").tofile(tmp)
        io.save_png(self.root / fmt.truth_camera_ids_file(frame), camera_ids.astype(np.uint16))

    def write_table(self, name: str, table: pd.DataFrame) -> None:
        io.save_parquet(self.root / name, table)

    def _finish(self) -> None:
        frames = pd.DataFrame(self._frames, columns=list(fmt.FRAMES_COLUMNS))
        frames = frames.astype({"frame": "int64", "t": "float64"}).sort_values("frame", kind="stable")
        if self.part:
            io.save_parquet(self.root / PART_FRAMES, frames)
            return
        io.save_parquet(self.root / "frames.parquet", frames)
        io.save_yaml(self.root / "drive.yaml", self.meta.to_yaml())
        validate_drive(self.root, deep=True)
