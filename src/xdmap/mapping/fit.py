"""Fitting one primitive per object from all of its detections (the role Ceres plays in the paper).

Non-linear least squares (scipy.optimize.least_squares, trust region with bounds and a robust
soft-L1 loss) over two residual families at once, each in units of its own noise:
  - point-to-surface distances of the element's LiDAR points (point_sigma_m);
  - the viewing rays through the mask outline, against the primitive's silhouette or boundary
    (pixel_sigma, converted to metres at the ray's range).

Cylinder (poles, traffic lights): axis foot (x, y, z), radius, top z, and an optional small
tilt (tx, ty) in m per m of height, with a weak prior towards upright. Point residual: radial
distance to the axis minus the radius (and how far a point lies beyond either end). Ray
residual: distance from the ray to the axis segment minus the radius (an outline ray grazes
the cylinder); at the caps this treats the rim as the axis end point, good to about r / 2 for
the height, which the tests bound.

Upright shaped plate (signs): centre, facing yaw, width, height; rectangle, circle (height =
width) or triangle (apex up). Point residuals: distance to the plane, and how far outside the
shape the point lies in the plane. Ray residual: the signed distance, in the plane, from the
ray's intersection to the shape's boundary. Each shape is fitted; the one whose residuals
cost least explains the contours best.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from xdmap.geometry.primitives import PLATE_SHAPES, plate_outline


@dataclass(frozen=True)
class FitParams:
    point_sigma_m: float = 0.03
    pixel_sigma: float = 0.7
    loss_scale: float = 2.0  # soft-L1 knee, in sigmas
    tilt_sigma: float = 0.01  # prior on the cylinder tilt (m per m)
    end_sigma_m: float = 2.0  # weak prior of the cylinder ends at the points' extent
    trim_sigmas: float = 3.0  # the refit drops residuals beyond this many robust sigmas
    min_plane_points: int = 15  # a plate with this many points takes its facing from their plane
    max_radius_m: float = 0.5  # largest cylinder radius; points and rays farther from the axis are not its own
    fit_tilt: bool = True
    max_points: int = 3000
    max_rays: int = 3000


@dataclass(frozen=True, eq=False)
class Evidence:
    """What one element was seen as, in the world frame."""

    points: np.ndarray  # [N,3]
    origins: np.ndarray  # [M,3] camera centre of each outline ray
    rays: np.ndarray  # [M,3] unit directions
    pixel_rad: np.ndarray  # [M] angle of one pixel of that ray's camera (rad)

    def thinned(self, params: FitParams) -> "Evidence":
        p = _stride(len(self.points), params.max_points)
        r = _stride(len(self.rays), params.max_rays)
        return Evidence(self.points[p], self.origins[r], self.rays[r], self.pixel_rad[r])


def _stride(n: int, limit: int) -> np.ndarray:
    return np.arange(n) if n <= limit else np.linspace(0, n - 1, limit).round().astype(int)


@dataclass(frozen=True)
class Fit:
    """A fitted primitive. params by shape (see fit_cylinder / fit_plate); sigma: 1-sigma of each."""

    shape: str
    params: dict[str, float]
    sigma: dict[str, float]
    rms_points_m: float
    rms_rays_px: float
    cost: float
    success: bool


def _solve(fun, x0, lower, upper, params: FitParams):
    return least_squares(fun, x0, bounds=(lower, upper), loss="soft_l1", f_scale=params.loss_scale,
                         x_scale="jac", max_nfev=200)


def _sigmas(J: np.ndarray, cost: float, names: list[str]) -> dict[str, float]:
    """1-sigma of each parameter from the Jacobian [m, n] at the solution, scaled by the residual
    variance (2 cost / (m - n))."""
    dof = max(J.shape[0] - J.shape[1], 1)
    try:
        cov = np.linalg.inv(J.T @ J) * (2.0 * cost / dof)
        sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sig = np.full(len(names), np.inf)
    return dict(zip(names, map(float, sig)))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


# --------------------------------------------------------------------------- cylinder


def ray_segment_distance(origins: np.ndarray, rays: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [M] from each ray (origin, unit direction) to the segment p0-p1, and the range [M]
    along the ray of the closest approach."""
    v = p1 - p0
    w0 = origins - p0
    b = rays @ v
    c = v @ v
    d = np.einsum("ij,ij->i", rays, w0)
    e = w0 @ v
    denom = c - b * b
    s = np.where(denom > 1e-12, (e - b * d) / np.where(denom > 1e-12, denom, 1.0), 0.0)  # on the segment (0..1)
    s = np.clip(s, 0.0, 1.0)
    q = p0 + s[:, None] * v
    t = np.maximum(np.einsum("ij,ij->i", q - origins, rays), 0.0)
    closest = origins + t[:, None] * rays
    return np.linalg.norm(closest - q, axis=1), t


CYLINDER_NAMES = ["x", "y", "z", "radius", "z_top", "tilt_x", "tilt_y"]


def _cylinder_axis(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, z0, _, z1, tx, ty = theta
    return np.array([x, y, z0]), np.array([x + tx * (z1 - z0), y + ty * (z1 - z0), z1])


def cylinder_residuals(theta: np.ndarray, ev: Evidence, params: FitParams) -> tuple[np.ndarray, np.ndarray]:
    """(point residuals in m, ray residuals in m-per-sigma-scaled units) of a cylinder."""
    p0, p1 = _cylinder_axis(theta)
    r = theta[3]
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    rel = ev.points - p0
    along = rel @ axis
    radial = np.linalg.norm(rel - along[:, None] * axis, axis=1) - r
    length = np.linalg.norm(p1 - p0)
    beyond = np.maximum(-along, 0.0) + np.maximum(along - length, 0.0)
    dist, rng = ray_segment_distance(ev.origins, ev.rays, p0, p1)
    ray_sigma = np.maximum(rng, 0.5) * ev.pixel_rad * params.pixel_sigma
    return np.concatenate([radial, beyond]), (dist - r) / ray_sigma


def fit_cylinder(ev: Evidence, params: FitParams) -> Fit:
    """Fit, then drop the points and rays that the fit calls outliers (beyond trim_sigmas robust
    sigmas: a mast's arm, a background point the gate let through) and fit again from there."""
    ev = ev.thinned(params)
    theta0 = _cylinder_init(ev)
    ev = _near_axis(ev, theta0[:2], params.max_radius_m + 0.2)
    first = _fit_cylinder_once(ev, params, theta0)
    pr, rr = cylinder_residuals(first.x, ev, params)
    n = len(ev.points)
    radial = np.abs(pr[:n])  # off the surface; a point beyond an end says the cylinder is longer: kept
    keep_p = radial <= max(params.trim_sigmas * 1.4826 * np.median(radial), 2 * params.point_sigma_m)
    keep_r = np.abs(rr) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(rr)), 2.0)
    if keep_p.sum() >= 3:
        ev = Evidence(ev.points[keep_p], ev.origins[keep_r], ev.rays[keep_r], ev.pixel_rad[keep_r])
    result = _fit_cylinder_once(ev, params, first.x)
    pr, _ = cylinder_residuals(result.x, ev, params)
    dist, rng = ray_segment_distance(ev.origins, ev.rays, *_cylinder_axis(result.x))
    ray_px = (dist - result.x[3]) / (np.maximum(rng, 0.5) * ev.pixel_rad)
    values = dict(zip(CYLINDER_NAMES, map(float, result.x)))
    return Fit("cylinder", values, _sigmas(result.jac, result.cost, CYLINDER_NAMES), _rms(pr[: len(ev.points)]), _rms(ray_px),
               float(result.cost), bool(result.success))


def _near_axis(ev: Evidence, xy: np.ndarray, reach: float) -> Evidence:
    """The points within ``reach`` (horizontally) of a vertical axis at xy, and the rays that pass
    within reach of it: what lies farther (a mast's arm, a wall the gate let through) cannot be
    this cylinder's surface or silhouette."""
    keep_p = np.hypot(*(ev.points[:, :2] - xy).T) <= reach
    o, d = ev.origins[:, :2] - xy, ev.rays[:, :2]
    dn = np.linalg.norm(d, axis=1)
    along = np.einsum("ij,ij->i", -o, d) / np.maximum(dn, 1e-9) ** 2
    closest = o + np.clip(along, 0, None)[:, None] * d
    keep_r = np.linalg.norm(closest, axis=1) <= reach
    if keep_p.sum() < 3:
        return ev
    return Evidence(ev.points[keep_p], ev.origins[keep_r], ev.rays[keep_r], ev.pixel_rad[keep_r])


def _cylinder_init(ev: Evidence) -> np.ndarray:
    """Axis at the median x, y of the lower half of the points (a mast arm is at the top), moved a
    typical radius away from the cameras (only the near side is seen); ends at the points' extent."""
    pts = ev.points
    low = pts[pts[:, 2] <= np.median(pts[:, 2])]
    centre = np.median(low[:, :2], axis=0)
    away = centre - np.mean(ev.origins[:, :2], axis=0) if len(ev.origins) else np.zeros(2)
    away = away / max(np.linalg.norm(away), 1e-9)
    z0, z1 = np.percentile(pts[:, 2], 1), np.percentile(pts[:, 2], 99) + 0.05
    return np.array([*(centre + 0.08 * away), z0, 0.08, max(z1, z0 + 0.2), 0.0, 0.0])


def _fit_cylinder_once(ev: Evidence, params: FitParams, theta0: np.ndarray):
    tilt = 0.1 if params.fit_tilt else 1e-9
    lower = np.array([-np.inf, -np.inf, -np.inf, 0.01, -np.inf, -tilt, -tilt])
    upper = np.array([np.inf, np.inf, np.inf, params.max_radius_m, np.inf, tilt, tilt])
    ends0 = theta0[[2, 4]].copy()

    def fun(theta):
        pr, rr = cylinder_residuals(theta, ev, params)
        prior = theta[5:] / params.tilt_sigma if params.fit_tilt else np.zeros(2)
        # weak priors keep the ends near the points' extent where no outline ray sees them
        # (a top above every image, a foot behind a parked car)
        ends = (theta[[2, 4]] - ends0) / params.end_sigma_m
        return np.concatenate([pr / params.point_sigma_m, rr, prior, ends, [min(theta[4] - theta[2] - 0.1, 0.0) * 100]])

    return _solve(fun, np.clip(theta0, lower + 1e-9, upper - 1e-9), lower, upper, params)


# --------------------------------------------------------------------------- plates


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
    post, can give a poor plane). Width and height from the points' extent."""
    pts = ev.points
    c = np.median(pts, axis=0)
    xy = pts[:, :2] - c[:2]
    normals = [c[:2] - np.mean(ev.origins[:, :2], axis=0)]
    if len(pts) >= 3 and np.linalg.matrix_rank(xy) == 2:
        normals.insert(0, np.linalg.svd(xy, full_matrices=False)[2][-1])
    inits = []
    for normal in normals:
        yaw = float(np.arctan2(normal[1], normal[0]))
        u = xy @ np.array([-np.sin(yaw), np.cos(yaw)])
        w = float(np.clip(np.ptp(u) if len(u) > 1 else 0.6, 0.3, 1.5))
        h = float(np.clip(np.ptp(pts[:, 2]) if len(pts) > 1 else 0.6, 0.3, 1.5))
        inits.append(np.array([c[0], c[1], c[2], yaw, w, h]))
    return inits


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

    result = _solve(fun, np.clip(theta0, lower + 1e-9, upper - 1e-9)[free], lower[free], upper[free], params)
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
        sig = _sigmas(result.jac[:, free], result.cost, [names[i] for i in free])
        sig["yaw"] = held
    else:
        sig = _sigmas(result.jac, result.cost, names)
    if shape == "circle":
        sig["height"] = sig["width"]
    return Fit(shape, values, sig, _rms(plane), _rms(rays * params.pixel_sigma), float(result.cost), bool(result.success))


def _trim_plate(ev: Evidence, params: FitParams, shape: str, theta: np.ndarray) -> Evidence:
    """The evidence without the points off the plane and the rays the fit calls outliers (a post
    below the plate, an occluding edge). Points inside the plane but outside the shape stay: they
    say the shape is larger."""
    plane, _, rays = plate_residuals(shape, theta, ev, params)
    keep_p = np.abs(plane) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(plane)), 2 * params.point_sigma_m)
    keep_r = np.abs(rays) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(rays)), 2.0)
    if keep_p.sum() < 3:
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
