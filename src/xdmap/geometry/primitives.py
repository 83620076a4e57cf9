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
    xyz = table[["x", "y", "z"]].to_numpy(np.float64).copy()
    cyl = (table["shape"] == CYLINDER).to_numpy()
    half = table.loc[cyl, "height"].to_numpy(np.float64) / 2
    xyz[cyl, 0] += table.loc[cyl, "tilt_x"].to_numpy(np.float64) * half
    xyz[cyl, 1] += table.loc[cyl, "tilt_y"].to_numpy(np.float64) * half
    xyz[cyl, 2] += half
    return xyz
