"""The single-shot baselines (architecture section 1), limited to the camera's field of view.

XD-B1 (shape preserving): each mask is lifted to one depth, the 30th percentile of the camera
depths of the LiDAR points inside it, and its outline reprojected into the range image; a point
takes the label when its pixel lies in that segment and its range is within b1_depth_margin_m
of the lifted outline's range along its ray.
XD-B2 (depth preserving): the LiDAR points inside a mask take its label; in the range image
the convex hull of their pixels is filled.
Both draw far to near. Outside the camera's field of view every pixel and point is ignore
(255); inside it, what no mask labels is background (0). Instance ids are the detection ids + 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.detect.masks import mask_of
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.range_image import fill_polygon, image_coords
from xdmap.render.xdmap_labels import Labels

FOV_PROBE_M = 30.0  # pixels without a return are tested for the camera's view at this range


@dataclass(frozen=True)
class BaselineParams:
    depth_percentile: float = 30.0
    b1_depth_margin_m: float = 0.5
    min_points: int = 1


def camera_view(xyz: np.ndarray, projection_index: np.ndarray, lidar: SphericalLidar, camera: PinholeCamera,
                T_camera_lidar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """([H,W] bool range-image pixels, [N] bool points) that the camera sees: a pixel through its
    return (or a probe at FOV_PROBE_M along its beam), a point through itself."""
    uv, front = camera.project(se3.apply(T_camera_lidar, xyz))
    point_in = front & camera.in_image(uv)
    dirs = lidar.directions().reshape(-1, 3)
    flat = projection_index.reshape(-1)
    probe = dirs * FOV_PROBE_M
    probe[flat >= 0] = xyz[flat[flat >= 0]]
    uv, front = camera.project(se3.apply(T_camera_lidar, probe))
    return (front & camera.in_image(uv)).reshape(lidar.shape), point_in


def _empty(lidar: SphericalLidar, n: int, pixel_view: np.ndarray, point_view: np.ndarray) -> Labels:
    sem = np.where(pixel_view, labels.BACKGROUND, labels.IGNORE).astype(np.uint8)
    psem = np.where(point_view, labels.BACKGROUND, labels.IGNORE).astype(np.uint8)
    return Labels(sem, np.zeros(lidar.shape, np.uint32), psem, np.zeros(n, np.uint32))


def render_baseline(method: str, xyz: np.ndarray, projection_index: np.ndarray, detections: pd.DataFrame,
                    lidar: SphericalLidar, camera: PinholeCamera, T_camera_lidar: np.ndarray,
                    params: BaselineParams = BaselineParams()) -> Labels:
    """B1 or B2 labels of one scan (xyz [N,3] LiDAR frame at the camera's time) from its frame's
    detections (rows of detections.parquet)."""
    if method not in ("b1", "b2"):
        raise ValueError(f"unknown baseline '{method}' (expected b1 or b2)")
    xyz = np.asarray(xyz, np.float64)
    pixel_view, point_view = camera_view(xyz, projection_index, lidar, camera, T_camera_lidar)
    out = _empty(lidar, len(xyz), pixel_view, point_view)
    p_cam = se3.apply(T_camera_lidar, xyz)
    uv, front = camera.project(p_cam)
    seen = front & camera.in_image(uv)
    col = np.where(seen, np.rint(np.nan_to_num(uv[:, 0])), 0).astype(np.int64)
    row = np.where(seen, np.rint(np.nan_to_num(uv[:, 1])), 0).astype(np.int64)
    prow, pcol, rng, valid = lidar.project(xyz)
    T_lidar_camera = se3.inverse(T_camera_lidar)
    drawn = []
    for _, det in detections.iterrows():
        mask = mask_of(det)
        inside = np.flatnonzero(seen & mask[row, col])
        if len(inside) < params.min_points:
            continue
        depth = float(np.percentile(p_cam[inside, 2], params.depth_percentile))
        drawn.append((depth, det, mask, inside))
    for depth, det, mask, inside in sorted(drawn, key=lambda d: -d[0]):  # far to near
        label, ident = int(det["class"]), int(det["detection"]) + 1
        segment = np.zeros(lidar.shape, np.uint8)
        if method == "b1":
            for contour in cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]:
                pix = contour.reshape(-1, 2).astype(np.float64)
                rays = camera.rays(pix)
                lifted = se3.apply(T_lidar_camera, rays / rays[:, 2:3] * depth)
                x, y, _ = image_coords(lifted, lidar)
                fill_polygon(segment, x, y)
            # the point's range against the lifted plane's range along its own beam
            beam = xyz / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-9)
            ray_cam = beam @ T_camera_lidar[:3, :3].T
            with np.errstate(divide="ignore", invalid="ignore"):
                t_plane = (depth - T_camera_lidar[2, 3]) / ray_cam[:, 2]
            near_plane = np.abs(rng - t_plane) <= params.b1_depth_margin_m
            hit = valid & segment[np.maximum(prow, 0), pcol].astype(bool) & near_plane & point_view
        else:
            pts = np.stack([pcol[inside], prow[inside]], axis=1)
            pts = pts[prow[inside] >= 0]
            if len(pts):
                cv2.fillConvexPoly(segment, cv2.convexHull(pts.astype(np.int32)), 1)
            hit = np.zeros(len(xyz), bool)
            hit[inside] = True
        region = segment.astype(bool) & pixel_view
        out.semantic[region] = label
        out.instance[region] = ident
        out.point_semantic[hit] = label
        out.point_instance[hit] = ident
    return out
