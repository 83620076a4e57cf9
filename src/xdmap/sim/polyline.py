"""2D polylines parametrised by arc length."""

from __future__ import annotations

import numpy as np


def arc_length(points: np.ndarray) -> np.ndarray:
    """[N] cumulative arc length (m) of [N,2] points, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def resample(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` m along the polyline, both end points kept."""
    s = arc_length(points)
    n = max(int(np.ceil(s[-1] / step)), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(q, s, points[:, 0]), np.interp(q, s, points[:, 1])], axis=1)


def tangents(points: np.ndarray) -> np.ndarray:
    """[N,2] unit tangents (central differences)."""
    d = np.gradient(points, axis=0)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def left_normals(points: np.ndarray) -> np.ndarray:
    """[N,2] unit normals pointing left of the direction of travel."""
    t = tangents(points)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def at(points: np.ndarray, s_query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [M,2] and unit tangent [M,2] at arc lengths s_query (clamped to the ends)."""
    s = arc_length(points)
    s_query = np.clip(np.asarray(s_query, dtype=np.float64), 0.0, s[-1])
    xy = np.stack([np.interp(s_query, s, points[:, 0]), np.interp(s_query, s, points[:, 1])], axis=-1)
    t = tangents(points)
    tq = np.stack([np.interp(s_query, s, t[:, 0]), np.interp(s_query, s, t[:, 1])], axis=-1)
    return xy, tq / np.linalg.norm(tq, axis=-1, keepdims=True)
