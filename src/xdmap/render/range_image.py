"""Spherical projection of LiDAR points into a range image (architecture section 5, after RangeNet++).

- Column from azimuth (column 0 at the rear, clockwise, as the sensor fires), row from the
  nearest beam elevation; image size = (beams, columns per turn).
- An explicit z-buffer: the nearest point wins its pixel, ties go to the lower point index,
  so the result does not depend on NumPy's unspecified order of repeated fancy assignment.
- Projection indices are kept: index[row, col] is the winning point, -1 where no point; point
  0 is a point like any other (semantic-kitti-api's ``proj_idx > 0`` drops it).
- Points outside the vertical FOV get row -1 and hold no pixel; they are not clamped onto the
  border rows.
- Polygons are drawn in continuous image coordinates; one that crosses the +-180 deg seam at
  the rear is unwrapped and drawn on both sides of the image instead of across it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np

from xdmap.drive import RawDrive
from xdmap.geometry.spherical import SphericalLidar
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.inputs import NetworkInputs

SUBPIXEL_BITS = 8


@dataclass(frozen=True, eq=False)
class RangeProjection:
    index: np.ndarray  # [H,W] int64 point index per pixel, -1 where no return
    range: np.ndarray  # [H,W] float32 range (m), -1 where no return
    row: np.ndarray  # [N] int32, -1 outside the vertical FOV
    col: np.ndarray  # [N] int32
    winner: np.ndarray  # [N] bool: the point holds its pixel
    depth: np.ndarray  # [N] float64 range of every point (m), as np.linalg.norm gives it
    azimuth: np.ndarray  # [N] float64 atan2(y, x) of every point (rad)
    elevation_deg: np.ndarray  # [N] float64 elevation of every point (degrees)

    @property
    def valid(self) -> np.ndarray:
        """[H,W] bool: pixels that hold a return."""
        return self.index >= 0


def project_points(xyz: np.ndarray, lidar: SphericalLidar) -> RangeProjection:
    """Range image of [N,3] points (LiDAR frame) with the z-buffer described above: one
    ``np.minimum.at`` for each pixel's least range, and a second, over the points at that
    range only, for the lowest index among them."""
    row, col, rng, valid, az, el = lidar.project_angles(xyz)
    H, W = lidar.shape
    n = len(rng)
    idx = np.flatnonzero(valid)
    pix = row[idx].astype(np.int64) * W + col[idx]
    r = rng[idx]
    zbuf = np.full(H * W, np.inf)
    np.minimum.at(zbuf, pix, r)
    at_least = r == zbuf[pix]
    first = np.full(H * W, n, np.int64)
    np.minimum.at(first, pix[at_least], idx[at_least])
    held = first < n
    index = np.where(held, first, -1)
    winner = np.zeros(n, bool)
    winner[first[held]] = True
    image = np.full(H * W, -1.0, np.float32)
    image[held] = zbuf[held]
    return RangeProjection(index.reshape(H, W), image.reshape(H, W), row, col, winner, rng, az, el)


def project_points_argsort(xyz: np.ndarray, lidar: SphericalLidar) -> tuple[np.ndarray, np.ndarray]:
    """RangeNet++'s way, for comparison: order by decreasing range and assign, so the nearest is
    written last. With repeated indices NumPy does not promise which write wins."""
    row, col, rng, valid = lidar.project(xyz)
    H, W = lidar.shape
    order = np.argsort(rng)[::-1]
    order = order[valid[order]]
    index = np.full((H, W), -1, np.int64)
    image = np.full((H, W), -1.0, np.float32)
    index[row[order], col[order]] = order
    image[row[order], col[order]] = rng[order]
    return index, image


def image_coords(points: np.ndarray, lidar: SphericalLidar) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (x, y) image coordinates of [N,3] LiDAR-frame points, pixel centres at integers
    (OpenCV), and their range. x = column coordinate in [-0.5, W - 0.5); y interpolates between
    beam elevations and extrapolates beyond the first and last beam."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    az = np.arctan2(p[:, 1], p[:, 0])
    el = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    x, y = angle_coords(az, el, lidar)
    return x, y, np.linalg.norm(p, axis=1)


def angle_coords(az: np.ndarray, el: np.ndarray, lidar: SphericalLidar) -> tuple[np.ndarray, np.ndarray]:
    """The continuous image coordinates (x, y) of :func:`image_coords` from a point's azimuth
    (rad) and elevation (degrees), as SphericalLidar.project_angles gives them."""
    x = (np.pi - az) / (2 * np.pi) * lidar.columns - 0.5
    e = lidar.elevations_deg
    y = np.interp(-el, -e, np.arange(len(e)))
    lo, hi = -el < -e[0], -el > -e[-1]  # above the first beam, below the last: extrapolate
    y[lo] = (-el[lo] + e[0]) / (e[0] - e[1])
    y[hi] = len(e) - 1 + (-el[hi] + e[-1]) / (e[-2] - e[-1])
    return x, y


def unwrap(x: np.ndarray, width: int) -> np.ndarray:
    """Column coordinates of a closed polygon made continuous across the seam (steps > W/2)."""
    steps = np.diff(x)
    jumps = np.where(steps > width / 2, -width, np.where(steps < -width / 2, width, 0.0))
    return x + np.r_[0.0, np.cumsum(jumps)]


def fill_polygon(mask: np.ndarray, x: np.ndarray, y: np.ndarray, value: int = 1) -> None:
    """Fill a polygon (continuous coordinates, see image_coords) into ``mask`` in place, split at
    the seam: drawn where it is, and again one image width to the left or right."""
    W = mask.shape[1]
    xu = unwrap(np.asarray(x, np.float64), W)
    scale = 1 << SUBPIXEL_BITS
    for shift in (0.0, -W, W):
        xs = xu + shift
        if xs.max() < -0.5 or xs.min() > W - 0.5:
            continue
        pts = np.rint(np.stack([np.clip(xs, -4 * W, 5 * W), np.clip(y, -1e4, 1e4)], axis=1) * scale).astype(np.int32)
        cv2.fillPoly(mask, [pts.reshape(-1, 1, 2)], value, lineType=cv2.LINE_8, shift=SUBPIXEL_BITS)


INPUT_CHANNELS = ("range", "x", "y", "z", "intensity")


def network_inputs(xyz: np.ndarray, intensity: np.ndarray, lidar: SphericalLidar) -> tuple[np.ndarray, np.ndarray]:
    """Range-image input of a LiDAR network: [5,H,W] float32 channels (range m, x, y, z m in the
    LiDAR frame, intensity), 0 where no return, and the [H,W] bool validity mask."""
    proj = project_points(xyz, lidar)
    valid = proj.valid
    channels = np.zeros((len(INPUT_CHANNELS),) + lidar.shape, np.float32)
    winner = proj.index[valid]
    channels[0][valid] = proj.range[valid]
    channels[1:4, valid] = np.asarray(xyz, np.float32)[winner].T
    channels[4][valid] = np.asarray(intensity, np.float32)[winner]
    return channels, valid


def frame_inputs(drive: RawDrive, frames: list[int], track: PoseTrack,
                 mc: bool) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(frame, channels [5,H,W] float16 as :func:`network_inputs`, valid [H,W] bool) of the given
    frames, deskewed (mc) or as measured, one at a time (rule network_inputs streams them)."""
    for frame in frames:
        scan = drive.scan(frame)
        c, v = network_inputs(scan_at_reference(drive, frame, track, mc, scan), scan.intensity, drive.meta.lidar)
        yield frame, c.astype(np.float16), v


def sequence_inputs(drive: RawDrive, frames: list[int], track: PoseTrack, mc: bool) -> NetworkInputs:
    """:func:`frame_inputs` held in memory, for a few frames (the resolution study's)."""
    return NetworkInputs.from_frames(drive.meta.sequence, mc, input_shape(drive.meta.lidar),
                                     frame_inputs(drive, frames, track, mc))


def input_shape(lidar: SphericalLidar) -> tuple[int, int, int]:
    """(channels, rows, columns) of a frame's network input."""
    return (len(INPUT_CHANNELS), *lidar.shape)
