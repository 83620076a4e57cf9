"""Wheel/IMU odometry increments (odometry.parquet) chained into tracks for relative queries."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd

from xdmap.geometry import se3
from xdmap.motion import PoseTrack

log = logging.getLogger(__name__)

GAP_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class Relative:
    """Motion T_{v(ta) v(tb)} with its stated 1-sigma (from the increments it spans)."""

    T: np.ndarray
    sigma_trans: float
    sigma_rot: float


class WheelOdometry:
    """Increments chained into contiguous segments; a gap in the table (missing rows) splits them.

    relative(ta, tb) answers only when both times lie in one segment: across a gap the
    wheel odometry knows nothing, and it says so (None) rather than inventing motion."""

    def __init__(self, table: pd.DataFrame, file: str = "odometry.parquet"):
        values = table[["t0", "t1", "dx", "dy", "dz", "qx", "qy", "qz", "qw", "sigma_trans", "sigma_rot"]]
        bad = ~np.isfinite(values.to_numpy(np.float64)).all(axis=1)
        if bad.any():
            raise ValueError(f"{file}: {int(bad.sum())} increment(s) with NaN or inf, first at row "
                             f"{int(np.flatnonzero(bad)[0])} (expected finite values; validate the drive)")
        t0, t1 = table["t0"].to_numpy(np.float64), table["t1"].to_numpy(np.float64)
        rel = se3.from_xyz_quat(table[["dx", "dy", "dz"]].to_numpy(np.float64),
                                table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64))
        breaks = np.flatnonzero(np.abs(t0[1:] - t1[:-1]) > GAP_TOLERANCE_S) + 1
        self.segments: list[tuple[PoseTrack, np.ndarray, np.ndarray]] = []
        var_t, var_r = table["sigma_trans"].to_numpy() ** 2, table["sigma_rot"].to_numpy() ** 2
        for rows in np.split(np.arange(len(table)), breaks):
            if len(rows) == 0:
                continue
            poses = np.empty((len(rows) + 1, 4, 4))
            poses[0] = np.eye(4)
            for k, r in enumerate(rows):
                poses[k + 1] = poses[k] @ rel[r]
            times = np.concatenate([[t0[rows[0]]], t1[rows]])
            self.segments.append((PoseTrack(times, poses),
                                  np.concatenate([[0.0], np.cumsum(var_t[rows])]),
                                  np.concatenate([[0.0], np.cumsum(var_r[rows])])))
        if len(breaks):
            log.warning("%s: %d gap(s) in the increments; no wheel motion across them", file, len(breaks))

    def _segment(self, t: float):
        for seg in self.segments:
            if seg[0].t[0] <= t <= seg[0].t[-1]:
                return seg
        return None

    def relative(self, ta: float, tb: float) -> Relative | None:
        seg = self._segment(ta)
        if seg is None or not (seg[0].t[0] <= tb <= seg[0].t[-1]):
            return None
        track, cum_t, cum_r = seg
        Ta, Tb = track.at(np.array([ta, tb]))
        var_t, var_r = np.interp([ta, tb], track.t, cum_t), np.interp([ta, tb], track.t, cum_r)
        return Relative(se3.compose(se3.inverse(Ta), Tb), float(np.sqrt(abs(var_t[1] - var_t[0]))),
                        float(np.sqrt(abs(var_r[1] - var_r[0]))))
