"""Pinhole camera (OpenCV convention: x right, y down, z forward) with OpenCV distortion.

Pixel coordinates are continuous (col, row); as in OpenCV, integers sit at pixel centres,
so pixel (col, row) covers [col - 0.5, col + 0.5) x [row - 0.5, row + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """Intrinsics. K: [3,3] float64; distortion: [5] (k1, k2, p1, p2, k3), zeros = none."""

    K: np.ndarray
    width: int
    height: int
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))

    @staticmethod
    def from_hfov(width: int, height: int, hfov_deg: float) -> "PinholeCamera":
        """Square pixels, principal point at the image centre, given horizontal FOV."""
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return PinholeCamera(K=K, width=int(width), height=int(height))

    @property
    def hfov_deg(self) -> float:
        return float(np.degrees(2.0 * np.arctan2(self.width / 2.0, self.K[0, 0])))

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(np.asarray(self.distortion) != 0.0))

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project [N,3] camera-frame points to [N,2] float64 pixels (col, row).

        Returns (uv, in_front): points with z <= 0 get uv = NaN and in_front = False.
        """
        p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        in_front = p[:, 2] > 1e-9
        uv = np.full((len(p), 2), np.nan)
        if not np.any(in_front):
            return uv, in_front
        q = p[in_front]
        if self.has_distortion:
            proj, _ = cv2.projectPoints(q, np.zeros(3), np.zeros(3), self.K, np.asarray(self.distortion, np.float64))
            uv[in_front] = proj.reshape(-1, 2)
        else:
            xy = q[:, :2] / q[:, 2:3]
            uv[in_front] = xy @ self.K[:2, :2].T + self.K[:2, 2]
        return uv, in_front

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """[N] bool: pixel coordinates that fall on the sensor (NaN -> False)."""
        uv = np.asarray(uv)
        with np.errstate(invalid="ignore"):
            return (
                (uv[:, 0] >= -0.5) & (uv[:, 0] < self.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < self.height - 0.5)
            )

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Unit viewing rays [N,3] (camera frame) through pixel coordinates [N,2] (col, row)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.has_distortion:
            xy = cv2.undistortPoints(uv[:, None, :], self.K, np.asarray(self.distortion, np.float64)).reshape(-1, 2)
        else:
            xy = (uv - self.K[:2, 2]) / np.diag(self.K)[:2]
        d = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_rays(self) -> np.ndarray:
        """[H, W, 3] float64 unit rays through every pixel centre."""
        cols, rows = np.meshgrid(np.arange(self.width), np.arange(self.height))
        uv = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(np.float64)
        return self.rays(uv).reshape(self.height, self.width, 3)
