"""Fitting an upright shaped plate (a sign) from all of its detections, with the machinery of
:mod:`xdmap.mapping.fit` (robust least squares over point and outline-ray residuals).

Centre, facing yaw, width, height; rectangle, circle (height = width) or triangle (apex up).
Point residuals: distance to the plane, and how far outside the shape the point lies in the
plane. Ray residual: the signed distance, in the plane, from the ray's intersection to the
shape's boundary. Each shape is fitted; the one whose residuals cost least explains the
contours best. With fewer than 3 points the plate starts where the views' lines of sight
cross, and the rays alone place, size and shape it.
"""

from __future__ import annotations

import numpy as np

from xdmap.geometry.primitives import PLATE_SHAPES, plate_sdf
from xdmap.mapping.fit import Evidence, Fit, FitParams, rms, sigmas, solve, triangulate, view_rays


PLATE_NAMES = ["x", "y", "z", "yaw", "width", "height"]


def _plate_theta(shape: str, theta: np.ndarray) -> np.ndarray:
    return np.r_[theta, theta[4]] if shape == "circle" else theta


def plate_residuals(shape: str, theta: np.ndarray, ev: Evidence, params: FitParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(plane distances of points, in-plane outside distances of points, scaled ray residuals)."""
    cx, cy, cz, yaw, w, h = _plate_theta(shape, theta)
    c = np.array([cx, cy, cz])
    n = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    across = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    rel = ev.points - c
    plane = rel @ n
    outside = np.maximum(plate_sdf(shape, rel @ across, rel[:, 2], w, h), 0.0)
    cos_inc = ev.rays @ n
    ok = np.abs(cos_inc) > 0.15
    t = np.where(ok, ((c - ev.origins) @ n) / np.where(ok, cos_inc, 1.0), 0.0)
    hit = ev.origins + t[:, None] * ev.rays - c
    sdf = plate_sdf(shape, hit @ across, hit[:, 2], w, h)
    sigma = np.maximum(np.abs(t), 0.5) * ev.pixel_rad * params.pixel_sigma / np.maximum(np.abs(cos_inc), 0.15)
    rays = np.where(ok & (t > 0), sdf / sigma, 0.0)
    return plane, outside, rays


def point_plane_yaw(points: np.ndarray, params: FitParams) -> tuple[float, float] | None:
    """Facing yaw (mod pi) of the vertical plane through the points, and its 1-sigma (rad), by a
    robust PCA of their x, y (two rounds, outliers beyond 3 sigma dropped); None when the points
    do not span a plane (fewer than min_plane_points, or narrower than 0.2 m)."""
    xy = points[:, :2]
    if len(xy) < params.min_plane_points:
        return None
    keep = np.ones(len(xy), bool)
    for _ in range(2):
        c = np.median(xy[keep], axis=0)
        _, sv, vt = np.linalg.svd(xy[keep] - c, full_matrices=False)
        normal = vt[-1]
        dist = np.abs((xy - c) @ normal)
        keep = dist <= max(3 * 1.4826 * np.median(dist[keep]), params.point_sigma_m)
    spread = float(np.ptp((xy[keep] - c) @ vt[0]))
    if spread < 0.2 or keep.sum() < params.min_plane_points:
        return None
    sigma = np.arctan2(params.point_sigma_m, spread / 2) / np.sqrt(keep.sum())
    return float(np.arctan2(normal[1], normal[0])), float(max(sigma, np.radians(0.2)))


def _plate_inits(ev: Evidence) -> list[np.ndarray]:
    """Starting points: the plane of the points (PCA of their x, y), and a plate facing the
    cameras that saw it (the points of a plate seen by a few LiDAR rings, or contaminated by its
    post, can give a poor plane). Width and height from the points' extent. Fewer than 3 points:
    the plate facing the cameras where the views' lines of sight cross, sized by the outline."""
    pts = ev.points
    if len(pts) < 3:
        return [_ray_plate_init(ev)]
    c = np.median(pts, axis=0)
    xy = pts[:, :2] - c[:2]
    normals = [c[:2] - np.mean(ev.origins[:, :2], axis=0)]
    if np.linalg.matrix_rank(xy) == 2:
        normals.insert(0, np.linalg.svd(xy, full_matrices=False)[2][-1])
    inits = []
    for normal in normals:
        yaw = float(np.arctan2(normal[1], normal[0]))
        u = xy @ np.array([-np.sin(yaw), np.cos(yaw)])
        w = float(np.clip(np.ptp(u), 0.3, 1.5))
        h = float(np.clip(np.ptp(pts[:, 2]), 0.3, 1.5))
        inits.append(np.array([c[0], c[1], c[2], yaw, w, h]))
    return inits


def _ray_plate_init(ev: Evidence) -> np.ndarray:
    """A plate at the crossing of the views' lines of sight, facing their mean camera centre; its
    width and height the median over views of the extent of the outline rays in that plane."""
    origins, dirs = view_rays(ev)
    c = triangulate(origins, dirs)
    normal = c[:2] - origins[:, :2].mean(axis=0)
    yaw = float(np.arctan2(normal[1], normal[0]))
    n, across = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    t = ((c - ev.origins) @ n) / np.where(np.abs(ev.rays @ n) > 1e-3, ev.rays @ n, 1e-3)
    hit = ev.origins + t[:, None] * ev.rays - c
    _, view = np.unique(ev.origins, axis=0, return_inverse=True)
    view = view.ravel()
    extent = np.array([[np.ptp(hit[view == k] @ across), np.ptp(hit[view == k, 2])] for k in range(len(origins))])
    w, h = np.clip(np.median(extent, axis=0), 0.3, 1.5)
    return np.array([c[0], c[1], c[2], yaw, w, h])


def _fit_plate_once(ev: Evidence, params: FitParams, shape: str, theta0: np.ndarray,
                    yaw_prior: tuple[float, float] | None = None):
    """yaw_prior: (yaw, sigma) of the points' plane. When given, the facing is held at it: the
    outline rays, many and correlated, must not tilt a plate that its points show flat (and a
    prior inside a robust loss would not hold them)."""
    theta0 = theta0.copy()
    if yaw_prior is not None:
        theta0[3] = yaw_prior[0] + np.pi * np.round((theta0[3] - yaw_prior[0]) / np.pi)
    if shape == "circle" and len(theta0) == 6:
        theta0 = np.r_[theta0[:4], 0.5 * (theta0[4] + theta0[5])]
    n = len(theta0)
    lower = np.r_[-np.inf, -np.inf, -np.inf, theta0[3] - np.pi / 2, 0.1, 0.1][:n]
    upper = np.r_[np.inf, np.inf, np.inf, theta0[3] + np.pi / 2, 2.5, 2.5][:n]
    free = np.array([i != 3 or yaw_prior is None for i in range(n)])

    def full(x):
        theta = theta0.copy()
        theta[free] = x
        return theta

    def fun(x):
        plane, outside, rays = plate_residuals(shape, full(x), ev, params)
        return np.concatenate([plane / params.point_sigma_m, outside / params.point_sigma_m, rays])

    result = solve(fun, np.clip(theta0, lower + 1e-9, upper - 1e-9)[free], lower[free], upper[free], params)
    result.x = full(result.x)
    if not free.all():  # the held facing: no column in the Jacobian, its sigma is the prior's
        jac = np.zeros((result.jac.shape[0], n))
        jac[:, free] = result.jac
        jac[:, 3] = 0.0
        result.jac = jac
        result.yaw_sigma = yaw_prior[1]
    return result


def _plate_fit(ev: Evidence, params: FitParams, shape: str, result) -> Fit:
    plane, _, rays = plate_residuals(shape, result.x, ev, params)
    names = PLATE_NAMES[: len(result.x)]
    values = dict(zip(PLATE_NAMES, map(float, _plate_theta(shape, result.x))))
    held = getattr(result, "yaw_sigma", None)
    if held is not None:
        free = [i for i in range(len(names)) if i != 3]
        sig = sigmas(result.jac[:, free], result.cost, [names[i] for i in free])
        sig["yaw"] = held
    else:
        sig = sigmas(result.jac, result.cost, names)
    if shape == "circle":
        sig["height"] = sig["width"]
    return Fit(shape, values, sig, rms(plane), rms(rays * params.pixel_sigma), float(result.cost), bool(result.success))


def _trim_plate(ev: Evidence, params: FitParams, shape: str, theta: np.ndarray) -> Evidence:
    """The evidence without the points off the plane and the rays the fit calls outliers (a post
    below the plate, an occluding edge). Points inside the plane but outside the shape stay: they
    say the shape is larger."""
    plane, _, rays = plate_residuals(shape, theta, ev, params)
    keep_p = np.abs(plane) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(plane)), 2 * params.point_sigma_m) \
        if len(plane) else np.ones(0, bool)
    keep_r = np.abs(rays) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(rays)), 2.0) \
        if len(rays) else np.ones(0, bool)
    if keep_p.sum() < 3 <= len(ev.points):
        return ev
    return Evidence(ev.points[keep_p], ev.origins[keep_r], ev.rays[keep_r], ev.pixel_rad[keep_r])


def fit_plate(ev: Evidence, params: FitParams, shape: str, theta0: np.ndarray | None = None) -> Fit:
    """One shape: fit from each start (or theta0), keep the best, trim outliers and refit."""
    ev = ev.thinned(params)
    prior = point_plane_yaw(ev.points, params)
    starts = _plate_inits(ev) if theta0 is None else [theta0]
    result = min((_fit_plate_once(ev, params, shape, x0, prior) for x0 in starts), key=lambda r: r.cost)
    trimmed = _trim_plate(ev, params, shape, result.x)
    result = _fit_plate_once(trimmed, params, shape, result.x, prior)
    return _plate_fit(trimmed, params, shape, result)


def fit_sign(ev: Evidence, params: FitParams) -> tuple[Fit, dict[str, float]]:
    """The best of the three plate shapes, and the cost of each. The plane (start and outliers)
    is settled once with a rectangle; each shape is then fitted on the same trimmed evidence, so
    that their costs compare."""
    ev = ev.thinned(params)
    prior = point_plane_yaw(ev.points, params)
    plane = min((_fit_plate_once(ev, params, "rectangle", x0, prior) for x0 in _plate_inits(ev)), key=lambda r: r.cost)
    trimmed = _trim_plate(ev, params, "rectangle", plane.x)
    fits = {shape: _plate_fit(trimmed, params, shape, _fit_plate_once(trimmed, params, shape, plane.x, prior))
            for shape in PLATE_SHAPES}
    costs = {shape: f.cost for shape, f in fits.items()}
    return fits[min(costs, key=costs.get)], costs
