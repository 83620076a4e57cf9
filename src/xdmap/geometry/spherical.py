"""Spherical model of a rotating LiDAR, with independent horizontal and vertical resolution.

Frame: LiDAR (x forward, y left, z up). Azimuth ``az = atan2(y, x)`` in (-pi, pi];
elevation ``el = atan2(z, hypot(x, y))``.

Columns: the head turns clockwise seen from above (azimuth decreasing with time), as in
RangeNet++'s image layout: column 0 starts at the rear (az = +180 deg) and column c covers
azimuths (pi - 2 pi (c+1)/W, pi - 2 pi c/W]. Column centres sit at az_c = pi - 2 pi (c+0.5)/W.

Rows: one per beam, row 0 the highest. Beam elevations may be irregular (real sensors);
a point belongs to the beam whose elevation is nearest, and points beyond half a beam
spacing above the top beam or below the bottom beam are *outside the vertical FOV*: they
are flagged, never clamped onto the border rows.

Timing: the sweep lasts ``sweep_period_s`` and column c is measured at
``t_trigger + time_offset(c)``; the trigger is when the head looks forward (az = 0), which
is also when the camera exposes, so the middle of the sweep is the scan's reference time.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True, eq=False)
class SphericalLidar:
    """elevations_deg: [H] float64, strictly decreasing (row 0 highest); columns: W."""

    elevations_deg: np.ndarray
    columns: int
    sweep_period_s: float
    max_range_m: float
    min_range_m: float

    def __post_init__(self) -> None:
        el = np.asarray(self.elevations_deg, dtype=np.float64)
        if el.ndim != 1 or len(el) < 2 or np.any(np.diff(el) >= 0):
            raise ValueError("SphericalLidar: elevations_deg must be >= 2 strictly decreasing values (row 0 highest)")
        if self.columns < 2:
            raise ValueError("SphericalLidar: columns must be >= 2")
        object.__setattr__(self, "elevations_deg", el)

    @staticmethod
    def uniform(rows: int, fov_up_deg: float, fov_down_deg: float, columns: int, sweep_period_s: float,
                max_range_m: float, min_range_m: float) -> "SphericalLidar":
        """Beams evenly spread over [fov_down, fov_up]: row centres of equal-height rows."""
        step = (fov_up_deg - fov_down_deg) / rows
        elevations = fov_up_deg - step * (np.arange(rows) + 0.5)
        return SphericalLidar(elevations, columns, sweep_period_s, max_range_m, min_range_m)

    @property
    def rows(self) -> int:
        return len(self.elevations_deg)

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.columns

    @property
    def vertical_fov_deg(self) -> tuple[float, float]:
        """(top, bottom) edges of the vertical FOV: half a beam spacing beyond the end beams."""
        el = self.elevations_deg
        return float(el[0] + (el[0] - el[1]) / 2.0), float(el[-1] - (el[-2] - el[-1]) / 2.0)

    def column_azimuth(self, columns: np.ndarray | None = None) -> np.ndarray:
        """Azimuth (rad) of column centres; [W] for all columns when None."""
        c = np.arange(self.columns) if columns is None else np.asarray(columns)
        return np.pi - 2.0 * np.pi * (c + 0.5) / self.columns

    def time_offset(self, columns: np.ndarray | None = None) -> np.ndarray:
        """Measurement time of columns (s) relative to the trigger; in [-T/2, T/2]."""
        c = np.arange(self.columns) if columns is None else np.asarray(columns)
        return self.sweep_period_s * ((c + 0.5) / self.columns - 0.5)

    def directions(self) -> np.ndarray:
        """[H, W, 3] float64 unit ray directions of every (row, column) beam centre (read-only,
        computed once per sensor)."""
        return self._directions

    @cached_property
    def _directions(self) -> np.ndarray:
        el = np.radians(self.elevations_deg)[:, None]
        az = self.column_azimuth()[None, :]
        dirs = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1)
        dirs.setflags(write=False)
        return dirs

    @cached_property
    def _row_lookup(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(top bound, bin width, [B] first-guess row per elevation bin, [H+1] padded bounds) for
        :meth:`project`: bins half the least beam spacing wide, so a guess is off by at most one."""
        el = self.elevations_deg
        bounds = (el[:-1] + el[1:]) / 2.0
        top, bottom = self.vertical_fov_deg
        width = float(np.min(-np.diff(el))) / 2.0
        edges = top - width * np.arange(int(np.ceil((top - bottom) / width)) + 2)
        guess = np.searchsorted(-bounds, -edges, side="right")
        return top, width, guess, np.r_[np.inf, bounds, -np.inf]

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, range, valid) of :meth:`project_angles`."""
        return self.project_angles(points)[:4]

    def project_angles(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray, np.ndarray]:
        """Map [N,3] LiDAR-frame points to pixels, keeping the angles it computes on the way.

        Returns (row [N] int32, col [N] int32, range [N] float64 in m, valid [N] bool, azimuth
        [N] float64 atan2(y, x) in rad, elevation [N] float64 in degrees).
        valid is False for points outside the vertical FOV or at the origin; their row is
        -1 (col and range are still computed). The row is the nearest beam, exactly as a
        binary search over the midpoints between beam elevations would find it: an elevation
        bin's first guess, corrected by one comparison on each side.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        x, y, z = np.ascontiguousarray(p.T)
        r2 = x * x
        r2 += y * y
        rng = np.sqrt(r2 + z * z)  # the same sum as np.linalg.norm(p, axis=1), bit for bit
        az = np.arctan2(y, x)
        el = np.degrees(np.arctan2(z, np.hypot(x, y)))
        col = np.floor((np.pi - az) / (2.0 * np.pi) * self.columns).astype(np.int64) % self.columns
        top, width, guess, padded = self._row_lookup
        _, bottom = self.vertical_fov_deg
        valid = (el <= top) & (el >= bottom) & (rng > 0.0)
        k = ((top - np.where(valid, el, top)) / width).astype(np.int64)  # outside the FOV: any bin, row -1 below
        row = guess[np.minimum(k, len(guess) - 1)]
        # padded[r] is the boundary above row r, padded[r + 1] the one below it
        row += el <= padded[row + 1]
        row -= el > padded[row]
        row[~valid] = -1
        return row.astype(np.int32), col.astype(np.int32), rng, valid, az, el
