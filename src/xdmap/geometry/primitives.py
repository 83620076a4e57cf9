"""Geometry of the map's primitives, from their map.parquet rows (world frame, m, rad).

A cylinder row (poles, traffic lights): x, y, z = axis foot, radius, height (foot to top),
tilt_x, tilt_y (m per m). A plate row (signs): x, y, z = centre, yaw = azimuth of the front
normal, width, height, shape one of PLATE_SHAPES. Pure NumPy: label rendering, the camera
reprojection, the fit and the PLY export all take their shapes from here.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

PLATE_SHAPES = ("rectangle", "circle", "triangle")
CYLINDER = "cylinder"


def plate_outline(shape: str, width: float, height: float, n: int = 32) -> np.ndarray:
    """[K,2] outline (u across, v up) of a plate shape, counter-clockwise, centred."""
    if shape == "rectangle":
        return np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [width / 2, height / 2]
    if shape == "triangle":
        return np.array([[-width / 2, -height / 2], [width / 2, -height / 2], [0.0, height / 2]])
    if shape == "circle":
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return np.stack([np.cos(a), np.sin(a)], axis=1) * width / 2
    raise ValueError(f"unknown plate shape '{shape}' (expected one of {PLATE_SHAPES})")


def plate_sdf(shape: str, u: np.ndarray, v: np.ndarray, w: float, h: float) -> np.ndarray:
    """Signed distance (m, < 0 inside) of in-plane points (u across, v up, from the centre) to the
    boundary of a rectangle w x h, a circle of diameter w, or a triangle w x h with its apex up."""
    if shape == "rectangle":
        qx, qy = np.abs(u) - w / 2, np.abs(v) - h / 2
        return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
    if shape == "circle":
        return np.hypot(u, v) - w / 2
    if shape == "triangle":
        corners = plate_outline("triangle", w, h)
        p = np.stack([u, v], axis=-1)
        dist = np.full(len(u), np.inf)
        inside = np.ones(len(u), bool)
        for a, b in zip(corners, np.roll(corners, -1, axis=0)):
            e = b - a
            s = np.clip(((p - a) @ e) / (e @ e), 0.0, 1.0)
            dist = np.minimum(dist, np.linalg.norm(p - (a + s[:, None] * e), axis=1))
            inside &= (e[0] * (p[:, 1] - a[1]) - e[1] * (p[:, 0] - a[0])) >= 0  # counter-clockwise
        return np.where(inside, -dist, dist)
    raise ValueError(f"unknown plate shape '{shape}' (expected one of {PLATE_SHAPES})")


def plate_normal(yaw: float) -> np.ndarray:
    """[3] unit front normal of an upright plate facing the azimuth ``yaw``."""
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])


def plate_across(yaw: float) -> np.ndarray:
    """[3] unit vector along the plate's width (the normal turned 90 degrees left)."""
    return np.array([-np.sin(yaw), np.cos(yaw), 0.0])


def plate_corners(row: pd.Series) -> np.ndarray:
    """[K,3] world outline of a plate row."""
    uv = plate_outline(row["shape"], row["width"], row["height"])
    return np.array([row["x"], row["y"], row["z"]]) + uv[:, :1] * plate_across(row["yaw"]) + uv[:, 1:] * [0.0, 0.0, 1.0]


def cylinder_axis(row: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """([3] foot, [3] top) of a cylinder row's axis."""
    foot = np.array([row["x"], row["y"], row["z"]])
    top = foot + np.array([row["tilt_x"] * row["height"], row["tilt_y"] * row["height"], row["height"]])
    return foot, top


def cylinder_surface(row: pd.Series, n: int = 24, rings: int = 6) -> np.ndarray:
    """[rings * n, 3] points on a cylinder row's surface: ``rings`` circles from foot to top."""
    foot, top = cylinder_axis(row)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1) * row["radius"]
    return np.vstack([foot + s * (top - foot) + circle for s in np.linspace(0, 1, rings)])


def centres(table: pd.DataFrame) -> np.ndarray:
    """[N,3] centres of every row of a map table: the middle of a cylinder's axis, a plate's centre."""
    if len(table) == 0:
        return np.zeros((0, 3))
    column = {c: table[c].to_numpy(np.float64) for c in ("x", "y", "z", "height", "tilt_x", "tilt_y")}
    xyz = np.stack([column["x"], column["y"], column["z"]], axis=1)
    cyl = table["shape"].to_numpy() == CYLINDER
    half = column["height"][cyl] / 2
    xyz[cyl, 0] += column["tilt_x"][cyl] * half
    xyz[cyl, 1] += column["tilt_y"][cyl] * half
    xyz[cyl, 2] += half
    return xyz
