"""A sequence's estimated poses as a table (poses.parquet, schema ``artifacts.POSES``) and its
track for queries between frames: what every stage after the fusion reads. Light by design: no
GTSAM, so that rendering and mapping load it without the estimator."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap.artifacts import POSES, ArtifactError
from xdmap.drive import RawDrive
from xdmap.motion import PoseTrack


def load_poses(path: str | Path, **expect: str) -> "Poses":
    """poses.parquet with its values checked (finite, strictly increasing times) and its track."""
    keys, table = POSES.load_keyed(path, **expect)
    if len(table) == 0:
        raise ArtifactError(path, "frame", "one row per frame", "no rows")
    values = table[["t", "x", "y", "z", "qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    if not np.isfinite(values).all():
        raise ArtifactError(path, "t, x, y, z, qx, qy, qz, qw", "finite values", "NaN or infinity")
    if np.any(np.diff(table["t"].to_numpy()) <= 0):
        raise ArtifactError(path, "t", "strictly increasing times")
    return Poses(keys["sequence"], table)


@dataclass(frozen=True, eq=False)
class Poses:
    """A sequence's estimated poses (POSES rows) and their track for queries between frames."""

    sequence: str
    table: pd.DataFrame

    @property
    def track(self) -> PoseTrack:
        """Interpolates between frames; extrapolates up to one frame interval beyond the ends
        (the half sweeps of the first and last scans)."""
        t, T = RawDrive.poses_matrix(self.table)
        return PoseTrack(t, T, margin_s=float(np.median(np.diff(t))) if len(t) > 1 else 1.0)
