"""Plane polygons ([P,2] vertices, closed implicitly): area, simplicity, point distance.

The test areas of the split are such polygons; the config refuses one that encloses no area or
crosses itself (a bow-tie), and the split measures frame positions against them.
"""

from __future__ import annotations

import numpy as np


def signed_area(polygon: np.ndarray) -> float:
    """Area (m^2) by the shoelace formula: > 0 counter-clockwise, < 0 clockwise."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _orientation(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _on_segment(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> bool:
    """p, collinear with a-b, lies within the segment's box."""
    return bool(min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1]))


def segments_touch(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    """Segments a-b and c-d share at least one point (crossing, touching or overlapping)."""
    o1, o2, o3, o4 = _orientation(a, b, c), _orientation(a, b, d), _orientation(c, d, a), _orientation(c, d, b)
    if ((o1 > 0 > o2) or (o1 < 0 < o2)) and ((o3 > 0 > o4) or (o3 < 0 < o4)):
        return True
    return ((o1 == 0 and _on_segment(a, b, c)) or (o2 == 0 and _on_segment(a, b, d))
            or (o3 == 0 and _on_segment(c, d, a)) or (o4 == 0 and _on_segment(c, d, b)))


def self_intersection(polygon: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j), i < j, of edges that share a point although they are not neighbours
    (edge k joins vertex k to vertex k+1, the last one back to vertex 0), or of neighbours that
    run back along each other; None for a simple polygon."""
    p = np.asarray(polygon, np.float64)
    n = len(p)
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        for j in range(i + 1, n):
            c, d = p[j], p[(j + 1) % n]
            if j == i + 1 or (i == 0 and j == n - 1):  # neighbours share one vertex by construction
                shared, here, there = (b, a, d) if j == i + 1 else (a, b, c)
                if _orientation(here, shared, there) == 0 and np.dot(here - shared, there - shared) > 0:
                    return i, j
                continue
            if segments_touch(a, b, c, d):
                return i, j
    return None


def defect(polygon: np.ndarray, min_area: float) -> str | None:
    """Why the polygon cannot bound an area, or None: a vertex that repeats the one before it,
    vertices on one line, two edges that cross or touch (a bow-tie), or an area below
    ``min_area`` (m^2)."""
    p = np.asarray(polygon, np.float64)
    repeats = np.flatnonzero(np.all(p == np.roll(p, 1, axis=0), axis=1))
    if len(repeats):
        k = int(repeats[0])
        return f"vertex {k} repeats vertex {(k - 1) % len(p)}"
    if np.linalg.matrix_rank(p - p.mean(axis=0), tol=1e-9 * max(float(np.ptp(p)), 1.0)) < 2:
        return "its vertices lie on one line, so it encloses no area"
    crossing = self_intersection(p)
    if crossing is not None:
        return f"edges {crossing[0]} and {crossing[1]} cross or touch (expected a simple polygon, not a bow-tie)"
    area = abs(signed_area(p))
    if area < min_area:
        return f"it encloses {area:g} m^2 (expected at least {min_area:g} m^2)"
    return None


def _edge_distance(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance (m) of points [N,2] to the polygon's nearest edge."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    w = np.clip(np.einsum("npk,pk->np", xy[:, None, :] - a[None], ab) / np.einsum("pk,pk->p", ab, ab), 0.0, 1.0)
    nearest = a[None] + w[..., None] * ab[None]
    return np.linalg.norm(xy[:, None, :] - nearest, axis=2).min(axis=1)


def inside(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """[N] bool: points [N,2] strictly inside the polygon, by the even-odd rule (a ray to +x crosses
    the boundary an odd number of times). Points on the boundary may fall either way; the distance
    to the boundary (:func:`distance`) is 0 there."""
    x, y = xy[:, 0:1], xy[:, 1:2]
    x0, y0 = polygon[None, :, 0], polygon[None, :, 1]
    x1, y1 = np.roll(polygon[:, 0], -1)[None], np.roll(polygon[:, 1], -1)[None]
    spans = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(spans & (x < cross_x), axis=1) % 2 == 1


def distance(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance (m) of points [N,2] to the polygon: 0 inside, else to the nearest edge."""
    return np.where(inside(polygon, xy), 0.0, _edge_distance(polygon, xy))



def signed_distance(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance (m) of points [N,2] to the polygon's boundary, negative inside (1-Lipschitz)."""
    d = _edge_distance(polygon, xy)
    return np.where(inside(polygon, xy), -d, d)
