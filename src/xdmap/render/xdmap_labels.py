"""XD-MAP pseudo labels: the parametric map rendered into one LiDAR scan (DESIGN section 5,
the paper's section 4.1), all around the car.

    elements  = map elements within tau (m) of the sensor: their centre's horizontal distance
                from the LiDAR origin at the reference pose (:func:`within_range`, the one
                definition of distance that rendering and scoring share)
    polygons  = per element its projected silhouette (cylinder: convex hull of its surface
                rings; plate: its outline), kept if any vertex lies inside the image
    segments  = drawn far to near (nearer overwrite), each dropped below min_pixels, then
                dilated by one pixel (wrapping across the seam)
    images    = semantic [H,W] uint8 and instance [H,W] uint32 (element id) range images
    points    = a point takes an element's label when its pixel lies in that element's 2D
                segment and it lies in the element's depth interval: within radius + margin
                of a cylinder's axis (+5 cm traffic lights, +7 cm poles), within half the box
                depth (10 cm) of a sign's plane; nearer elements first

Points are given in the LiDAR frame of the scan's reference time (deskewed, motion
compensation on) or as measured (off); the map is moved into that frame with the reference
pose. Both images and point labels are 0 (background) where no element applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.geometry import se3
from xdmap.geometry.primitives import CYLINDER, centres, cylinder_axis, cylinder_surface, plate_corners, plate_normal
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.range_image import fill_polygon, image_coords


def within_range(points_lidar: np.ndarray, range_m: float) -> np.ndarray:
    """[N] bool: points [N,3] (LiDAR frame) whose horizontal distance from the sensor is at most
    range_m. The element range tau means this for map elements (their centres) when labels are
    rendered, and for points and pixels when labels are scored within tau."""
    p = np.asarray(points_lidar, np.float64).reshape(-1, 3)
    return np.hypot(p[:, 0], p[:, 1]) <= range_m


@dataclass(frozen=True)
class LabelParams:
    min_pixels: int = 2
    dilate_px: int = 1
    margin_traffic_light_m: float = 0.05
    margin_pole_m: float = 0.07
    sign_depth_m: float = 0.10


@dataclass(frozen=True, eq=False)
class Labels:
    semantic: np.ndarray  # [H,W] uint8 range-image labels
    instance: np.ndarray  # [H,W] uint32 element id, 0 = none
    point_semantic: np.ndarray  # [N] uint8
    point_instance: np.ndarray  # [N] uint32


def silhouette(row: pd.Series, T_lidar_world: np.ndarray, lidar: SphericalLidar) -> tuple[np.ndarray, np.ndarray] | None:
    """The element's polygon (x, y) in continuous image coordinates, None if no vertex is inside."""
    world = cylinder_surface(row) if row["shape"] == CYLINDER else plate_corners(row)
    x, y, _ = image_coords(se3.apply(T_lidar_world, world), lidar)
    if not ((y >= -0.5) & (y <= lidar.rows - 0.5)).any():
        return None
    if row["shape"] == CYLINDER:
        # a convex hull needs seam-continuous columns: each vertex within half a turn of the first
        xu = x + np.round((x[0] - x) / lidar.columns) * lidar.columns
        hull = cv2.convexHull(np.stack([xu, y], axis=1).astype(np.float32)).reshape(-1, 2)
        return hull[:, 0].astype(np.float64), hull[:, 1].astype(np.float64)
    return x, y


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    if px <= 0:
        return mask
    padded = np.pad(mask, ((0, 0), (px, px)), mode="wrap")  # columns wrap around the seam
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * px + 1, 2 * px + 1))
    return cv2.dilate(padded, kernel)[:, px:-px]


def in_depth_interval(row: pd.Series, points_world: np.ndarray, params: LabelParams) -> np.ndarray:
    """[N] bool: points inside the element's labelling volume (its shape plus its margin)."""
    if row["shape"] == CYLINDER:
        margin = params.margin_traffic_light_m if row["class"] == labels.TRAFFIC_LIGHT else params.margin_pole_m
        foot, top = cylinder_axis(row)
        axis = (top - foot) / np.linalg.norm(top - foot)
        rel = points_world - foot
        along = rel @ axis
        radial = np.linalg.norm(rel - along[:, None] * axis, axis=1)
        return (radial <= row["radius"] + margin) & (along >= -margin) & (along <= np.linalg.norm(top - foot) + margin)
    normal = plate_normal(row["yaw"])
    return np.abs((points_world - np.array([row["x"], row["y"], row["z"]])) @ normal) <= params.sign_depth_m / 2


def render_xdmap(xyz: np.ndarray, T_world_lidar: np.ndarray, table: pd.DataFrame, lidar: SphericalLidar,
                 range_m: float, params: LabelParams = LabelParams()) -> Labels:
    """Labels of one scan: xyz [N,3] in the LiDAR frame of the reference pose T_world_lidar, from
    the map elements within range_m (the variant's tau, see :func:`within_range`)."""
    H, W = lidar.shape
    semantic = np.zeros((H, W), np.uint8)
    instance = np.zeros((H, W), np.uint32)
    n = len(xyz)
    point_sem = np.zeros(n, np.uint8)
    point_inst = np.zeros(n, np.uint32)
    if len(table) == 0:
        return Labels(semantic, instance, point_sem, point_inst)
    T_lw = se3.inverse(T_world_lidar)
    centre = se3.apply(T_lw, centres(table))
    distance = np.hypot(centre[:, 0], centre[:, 1])
    near = np.flatnonzero(within_range(centre, range_m))
    xyz = np.asarray(xyz, np.float64)
    row_px, col_px, _, valid = lidar.project(xyz)
    segments = []
    for k in near[np.argsort(-distance[near], kind="stable")]:  # far to near
        row = table.iloc[k]
        poly = silhouette(row, T_lw, lidar)
        if poly is None:
            continue
        mask = np.zeros((H, W), np.uint8)
        fill_polygon(mask, *poly)
        if mask.sum() < params.min_pixels:
            continue
        mask = _dilate(mask, params.dilate_px).astype(bool)
        semantic[mask] = int(row["class"])
        instance[mask] = int(row["element"])
        segments.append((row, mask))
    # points grouped by pixel once, so that each segment visits only the points in its pixels
    pix = np.where(valid, np.maximum(row_px, 0).astype(np.int64) * W + col_px, -1)
    order = np.argsort(pix, kind="stable")
    sorted_pix = pix[order]
    for row, mask in segments:  # nearer later: they overwrite
        seg = np.flatnonzero(mask.ravel())
        lo, hi = np.searchsorted(sorted_pix, seg, "left"), np.searchsorted(sorted_pix, seg, "right")
        counts = hi - lo
        starts = np.repeat(lo - np.r_[0, np.cumsum(counts)[:-1]], counts)
        candidates = order[starts + np.arange(counts.sum())]  # in the 2D shape; then the depth test
        hit = candidates[in_depth_interval(row, se3.apply(T_world_lidar, xyz[candidates]), params)]
        point_sem[hit] = int(row["class"])
        point_inst[hit] = int(row["element"])
    return Labels(semantic, instance, point_sem, point_inst)
