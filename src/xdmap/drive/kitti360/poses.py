"""poses.txt, KITTI-360's own localisation: read, checked and put on the frames' clock."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from xdmap.drive.kitti360.calibration import F_POSE_VEHICLE
from xdmap.drive.kitti360.layout import Kitti360Error, Layout, WHOLE_FILE
from xdmap.drive.kitti360.text import checked_rigid, numbers, short, text_lines

log = logging.getLogger(__name__)


POSE_FIELDS = ("frame", "r11", "r12", "r13", "t1", "r21", "r22", "r23", "t2", "r31", "r32", "r33", "t3")


def read_poses(root: Path, rel: str) -> tuple[np.ndarray, np.ndarray]:
    """(frames [P] int64 strictly increasing, T_world_vehicle [P,4,4]) of poses.txt: its T_world_pose
    @ F_POSE_VEHICLE. A pose frame whose z is not down (r33 >= 0) is refused."""
    frames, poses = [], []
    for n, line in enumerate(text_lines(root, rel), 1):
        tokens = line.split()
        if not tokens:
            continue
        values = numbers(tokens, 13, rel, f"line {n}", POSE_FIELDS)
        if values[0] != int(values[0]) or values[0] < 0:
            raise Kitti360Error(rel, f"line {n}: frame", "a frame index (integer >= 0)", short(tokens[0]))
        if frames and values[0] <= frames[-1]:
            raise Kitti360Error(rel, f"line {n}: frame", "frame indices strictly increasing",
                                f"{int(values[0])} after {frames[-1]}")
        if not values[11] < 0:
            raise Kitti360Error(rel, f"line {n}: r33", "a pose frame with z down (KITTI-360: x forward, y right, z "
                                "down; r33 < 0), so that the vehicle's z points up", short(tokens[11]))
        frames.append(int(values[0]))
        poses.append(checked_rigid(values[1:], rel, f"line {n}: r11..r33") @ F_POSE_VEHICLE)
    if len(frames) < 2:
        raise Kitti360Error(rel, WHOLE_FILE, "at least 2 poses", f"{len(frames)}")
    return np.array(frames, np.int64), np.stack(poses)


def pose_track(frames: np.ndarray, poses: np.ndarray, trigger: np.ndarray, layout: Layout
               ) -> tuple[np.ndarray, np.ndarray]:
    """(times [P'], poses [P',4,4]) of the posed frames that have a trigger time (the others left out, logged)."""
    t = np.array([trigger[f] if f < len(trigger) else np.nan for f in frames])
    ok = np.isfinite(t)
    if not ok.all():
        log.warning("%s: %d poses of frames without a velodyne timestamp left out (first frame %d)", layout.poses,
                    int((~ok).sum()), int(frames[~ok][0]))
    t, frames, poses = t[ok], frames[ok], poses[ok]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        f = int(frames[bad[0] + 1])
        raise Kitti360Error(layout.velodyne_times, f"line {f + 1}", "trigger times increasing over the posed frames",
                            f"frame {f} at {t[bad[0] + 1]:.6f} s after {t[bad[0]]:.6f} s")
    if len(t) < 2:
        raise Kitti360Error(layout.poses, WHOLE_FILE, "at least 2 poses of frames with a velodyne timestamp",
                            f"{len(t)}")
    return t, poses
