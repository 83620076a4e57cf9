"""Fitting one primitive per object from all of its detections (the role Ceres plays in the paper).

Non-linear least squares (scipy.optimize.least_squares, trust region with bounds and a robust
soft-L1 loss) over two residual families at once, each in units of its own noise:
  - point-to-surface distances of the element's LiDAR points (point_sigma_m);
  - the viewing rays through the mask outline, against the primitive's silhouette or boundary
    (pixel_sigma, converted to metres at the ray's range).

Cylinder (poles, traffic lights): axis foot (x, y, z), radius, top z, and an optional small
tilt (tx, ty) in m per m of height, with a weak prior towards upright. Point residual: radial
distance to the axis minus the radius (and how far a point lies beyond either end). Ray
residual: the least signed distance of the solid cylinder along the ray (an outline ray grazes
the silhouette, the side or a cap's rim: 0), so the ends come from the rim where an image shows
them. Outline points on the image border are not rays (xdmap.detect.masks.edge_points), and a ray
through the side only asks the cylinder to reach its height: a top above the image pulls no end
down. Neither end may pass its evidence (the points, and the height the rays of three views
reach at the axis) by more than a margin (end_bounds). With fewer than 3 points the
rays alone fit the cylinder, and the Jacobian's sigmas say how well their views determine it.

Upright shaped plates (signs) are fitted by xdmap.mapping.plate_fit with the same machinery.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares


@dataclass(frozen=True)
class FitParams:
    point_sigma_m: float = 0.03
    pixel_sigma: float = 0.7
    loss_scale: float = 2.0  # soft-L1 knee, in sigmas
    tilt_sigma: float = 0.01  # prior on the cylinder tilt (m per m)
    end_sigma_m: float = 2.0  # weak prior of the cylinder ends at the points' extent
    top_margin_m: float = 0.25  # how far a cylinder's top may rise above its highest evidence
    top_views: int = 3  # views whose rays must reach a height for it to bound the top
    foot_margin_m: float = 0.25  # how far a cylinder's foot may sink below its lowest evidence
    foot_views: int = 3  # views whose rays must reach down to a height for it to bound the foot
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
    """A fitted primitive. params by shape (see fit_cylinder, and plate_fit.fit_plate); sigma: 1-sigma of each."""

    shape: str
    params: dict[str, float]
    sigma: dict[str, float]
    rms_points_m: float
    rms_rays_px: float
    cost: float
    success: bool


def solve(fun, x0, lower, upper, params: FitParams, jac="2-point"):
    return least_squares(fun, x0, jac=jac, bounds=(lower, upper), loss="soft_l1", f_scale=params.loss_scale,
                         x_scale="jac", max_nfev=200)


def sigmas(J: np.ndarray, cost: float, names: list[str]) -> dict[str, float]:
    """1-sigma of each parameter from the Jacobian [m, n] at the solution, scaled by the residual
    variance (2 cost / (m - n))."""
    dof = max(J.shape[0] - J.shape[1], 1)
    try:
        cov = np.linalg.inv(J.T @ J) * (2.0 * cost / dof)
        sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sig = np.full(len(names), np.inf)
    return dict(zip(names, map(float, sig)))


def rms(x: np.ndarray) -> float:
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
MIN_CYLINDER_HEIGHT_M = 0.1
"""The shortest cylinder the fit accepts; shorter, the fit has not found an object (build rejects it)."""
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
SEARCH_ITERATIONS = 40  # golden-section steps: the bracket shrinks to 0.618^40 = 4e-9 of its width
JACOBIAN_STEP = 1e-5  # forward-difference step of the cylinder's parameters (m, or m per m), far above the search's tolerance


def _cylinder_axis(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, z0, _, z1, tx, ty = theta
    return np.array([x, y, z0]), np.array([x + tx * (z1 - z0), y + ty * (z1 - z0), z1])


def solid_cylinder_sdf(along: np.ndarray, radial: np.ndarray, r: float, length: float) -> np.ndarray:
    """Signed distance (m, < 0 inside) of points ``along`` m up the axis from the foot and
    ``radial`` m from the axis line to the solid cylinder of radius r and that length."""
    side, cap = radial - r, np.abs(along - length / 2) - length / 2
    return np.minimum(np.maximum(side, cap), 0.0) + np.hypot(np.maximum(side, 0.0), np.maximum(cap, 0.0))


def _golden_min(f, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, argmin) [K] of a function f(t [K]) -> [K] that is convex on each [lo, hi]."""
    c, d = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    fc, fd = f(c), f(d)
    for _ in range(SEARCH_ITERATIONS):
        left = fc <= fd  # the minimum lies in [lo, d], where c becomes the upper probe; else in [c, hi]
        lo, hi = np.where(left, lo, c), np.where(left, d, hi)
        step = GOLDEN * (hi - lo)
        x = np.where(left, hi - step, lo + step)
        fx = f(x)
        c, d, fc, fd = np.where(left, x, d), np.where(left, c, x), np.where(left, fx, fd), np.where(left, fc, fx)
    best = fc <= fd
    return np.where(best, fc, fd), np.where(best, c, d)


def _along_ray_sdf(a0, a1, c0, c1, c2, r, length):
    """The solid cylinder's signed distance at range s along rays (:func:`solid_cylinder_sdf` of
    along = a0 + a1 s, radial = sqrt(c0 + s (2 c1 + c2 s))), as one function of s [K] with the
    constant terms computed once: the same values, bit for bit, in fewer operations."""
    twice_c1, half = 2 * c1, length / 2

    def f(s):
        radial = c2 * s
        radial += twice_c1
        radial *= s
        radial += c0
        np.maximum(radial, 0.0, out=radial)
        np.sqrt(radial, out=radial)
        side = np.subtract(radial, r, out=radial)
        cap = a1 * s
        cap += a0
        cap -= half
        np.abs(cap, out=cap)
        cap -= half
        inner = np.maximum(side, cap)
        np.minimum(inner, 0.0, out=inner)
        np.maximum(side, 0.0, out=side)
        np.maximum(cap, 0.0, out=cap)
        inner += np.hypot(side, cap, out=side)
        return inner

    return f


def ray_cylinder_sdf(origins: np.ndarray, rays: np.ndarray, p0: np.ndarray, p1: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(min over t >= 0 of the solid cylinder's signed distance along each ray (origin, unit
    direction) [M] in m: 0 where the ray grazes the cylinder, side or cap rim, > 0 where it misses,
    < 0 where it passes through; the range t [M] of that minimum, m).

    The signed distance is at least the radial one (radial - r), so where the ray's closest
    approach to the axis line (range t_r >= 0) lies between the caps, no farther beyond them than
    inside the side, that is the minimum. Elsewhere (near a cap) a golden-section search finds it:
    the signed distance of a convex solid is convex along a line. Its bracket: the ray's closest
    approach to the axis segment (range t_c, at distance D) +- (L + r + 2 D); farther along, the
    distance exceeds D, its value at t_c."""
    return ray_cylinder_sdf_many(origins, rays, [(p0, p1, r)])[0]


def ray_cylinder_sdf_many(origins: np.ndarray, rays: np.ndarray,
                          cylinders: list[tuple[np.ndarray, np.ndarray, float]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`ray_cylinder_sdf` of the same rays against several cylinders (p0, p1, r), with one
    golden-section search for the near-cap rays of all of them: the search is elementwise, so each
    result equals its own call bit for bit, at a fraction of the per-call cost."""
    out, searches = [], []
    for p0, p1, r in cylinders:
        length = np.linalg.norm(p1 - p0)
        axis = (p1 - p0) / length
        w = origins - p0
        a0, a1 = w @ axis, rays @ axis  # along the axis at range t: a0 + a1 t
        wp, dp = w - a0[:, None] * axis, rays - a1[:, None] * axis  # radial offset at range t: wp + t dp
        c0, c1, c2 = (np.einsum("ij,ij->i", *pair) for pair in ((wp, wp), (wp, dp), (dp, dp)))
        t_r = -c1 / np.maximum(c2, 1e-12)
        side = np.sqrt(np.maximum(c0 + c1 * t_r, 0.0)) - r
        cap = np.abs(a0 + a1 * t_r - length / 2) - length / 2
        near_cap = np.flatnonzero((c2 < 1e-9) | (t_r < 0) | (cap > np.minimum(side, 0.0)))
        out.append([side, t_r, near_cap])
        if len(near_cap):
            dist, t_c = ray_segment_distance(origins[near_cap], rays[near_cap], p0, p1)
            half = length + r + 2 * dist
            k = len(near_cap)
            searches.append([v[near_cap] for v in (a0, a1, c0, c1, c2)]
                            + [np.full(k, r), np.full(k, length), np.maximum(t_c - half, 0.0), t_c + half])
    if searches:
        a0, a1, c0, c1, c2, r, length, lo, hi = (np.concatenate(v) for v in zip(*searches))
        best, at = _golden_min(_along_ray_sdf(a0, a1, c0, c1, c2, r, length), lo, hi)
        k = 0
        for item in out:
            n = len(item[2])
            if n:
                item[0], item[1] = item[0].copy(), item[1].copy()
                item[0][item[2]], item[1][item[2]] = best[k:k + n], at[k:k + n]
                k += n
    return [(sdf, t) for sdf, t, _ in out]


def cylinder_residuals(theta: np.ndarray, ev: Evidence, params: FitParams) -> tuple[np.ndarray, np.ndarray]:
    """(point residuals [2N] in m: radial distance to the surface, then distance beyond an end;
    ray residuals [M] in sigmas: the solid cylinder's least signed distance along each outline ray
    (0 where it grazes the silhouette) over pixel_sigma pixels at the range of that minimum)."""
    return cylinder_residuals_many([theta], ev, params)[0]


def cylinder_residuals_many(thetas: list[np.ndarray], ev: Evidence,
                            params: FitParams) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`cylinder_residuals` at several parameter vectors (a Jacobian's steps), each equal to
    its own call (see :func:`ray_cylinder_sdf_many`)."""
    points, cylinders = [], []
    for theta in thetas:
        p0, p1 = _cylinder_axis(theta)
        r = theta[3]
        axis = (p1 - p0) / np.linalg.norm(p1 - p0)
        rel = ev.points - p0
        along = rel @ axis
        radial = np.linalg.norm(rel - along[:, None] * axis, axis=1) - r
        length = np.linalg.norm(p1 - p0)
        beyond = np.maximum(-along, 0.0) + np.maximum(along - length, 0.0)
        points.append(np.concatenate([radial, beyond]))
        cylinders.append((p0, p1, r))
    out = []
    for pr, (sdf, rng) in zip(points, ray_cylinder_sdf_many(ev.origins, ev.rays, cylinders)):
        ray_sigma = np.maximum(rng, 0.5) * ev.pixel_rad * params.pixel_sigma
        out.append((pr, sdf / ray_sigma))
    return out


def fit_cylinder(ev: Evidence, params: FitParams) -> Fit:
    """Fit, then drop the points and rays that the fit calls outliers (beyond trim_sigmas robust
    sigmas: a mast's arm, a background point the gate let through) and fit again from there.
    Fewer than 3 points: the outline rays alone (see _cylinder_init)."""
    ev = ev.thinned(params)
    theta0 = _cylinder_init(ev)
    ev = _near_axis(ev, theta0[:2], params.max_radius_m + 0.2)
    first = _fit_cylinder_once(ev, params, theta0)
    pr, rr = cylinder_residuals(first.x, ev, params)
    n = len(ev.points)
    radial = np.abs(pr[:n])  # off the surface; a point beyond an end says the cylinder is longer: kept
    keep_p = radial <= max(params.trim_sigmas * 1.4826 * np.median(radial), 2 * params.point_sigma_m) if n else np.ones(0, bool)
    keep_r = np.abs(rr) <= max(params.trim_sigmas * 1.4826 * np.median(np.abs(rr)), 2.0) if len(rr) else np.ones(0, bool)
    if keep_p.sum() >= 3 or n < 3:
        ev = Evidence(ev.points[keep_p], ev.origins[keep_r], ev.rays[keep_r], ev.pixel_rad[keep_r])
    result = _fit_cylinder_once(ev, params, first.x)
    pr, rr = cylinder_residuals(result.x, ev, params)
    ray_px = rr * params.pixel_sigma
    values = dict(zip(CYLINDER_NAMES, map(float, result.x)))
    return Fit("cylinder", values, sigmas(result.jac, result.cost, CYLINDER_NAMES), rms(pr[: len(ev.points)]), rms(ray_px),
               float(result.cost), bool(result.success))


def _near_axis(ev: Evidence, xy: np.ndarray, reach: float) -> Evidence:
    """The points within ``reach`` (horizontally) of a vertical axis at xy, and the rays that pass
    within reach of it: what lies farther (a mast's arm, a wall the gate let through) cannot be
    this cylinder's surface or silhouette. Evidence with points of which fewer than 3 are near
    is kept whole (the start was off)."""
    keep_p = np.hypot(*(ev.points[:, :2] - xy).T) <= reach
    o, d = ev.origins[:, :2] - xy, ev.rays[:, :2]
    dn = np.linalg.norm(d, axis=1)
    along = np.einsum("ij,ij->i", -o, d) / np.maximum(dn, 1e-9) ** 2
    closest = o + np.clip(along, 0, None)[:, None] * d
    keep_r = np.linalg.norm(closest, axis=1) <= reach
    if keep_p.sum() < 3 <= len(ev.points):
        return ev
    return Evidence(ev.points[keep_p], ev.origins[keep_r], ev.rays[keep_r], ev.pixel_rad[keep_r])


def view_rays(ev: Evidence) -> tuple[np.ndarray, np.ndarray]:
    """(camera centres [V,3], unit mean outline ray of each [V,3]): one line of sight per view
    (the rays of one camera centre), through about the middle of what it saw."""
    origins, view = np.unique(ev.origins, axis=0, return_inverse=True)
    mean = np.zeros((len(origins), 3))
    np.add.at(mean, view.ravel(), ev.rays)
    return origins, mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)


def triangulate(origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """The point [D] nearest (least squares) to the lines (origins [V,D], unit dirs [V,D]); D = 2
    or 3. Needs two lines that are not parallel."""
    P = np.eye(origins.shape[1])[None] - dirs[:, :, None] * dirs[:, None, :]  # projectors off each line
    return np.linalg.lstsq(P.sum(axis=0), np.einsum("vij,vj->i", P, origins), rcond=None)[0]


def baseline_deg(ev: Evidence) -> float:
    """Largest angle (deg) between the views' lines of sight (view_rays): the parallax that
    places an element seen only by its outline; 0 with fewer than two views."""
    _, dirs = view_rays(ev)
    if len(dirs) < 2:
        return 0.0
    return float(np.degrees(np.arccos(np.clip((dirs @ dirs.T).min(), -1.0, 1.0))))


def _cylinder_init(ev: Evidence) -> np.ndarray:
    """Axis at the median x, y of the lower half of the points (a mast arm is at the top), moved a
    typical radius away from the cameras (only the near side is seen); ends at the points' extent.
    Fewer than 3 points: the axis where the views' lines of sight cross (horizontally), the ends
    at the lowest and highest outline rays where they pass it."""
    pts = ev.points
    if len(pts) < 3:
        origins, dirs = view_rays(ev)
        flat = dirs[:, :2] / np.maximum(np.linalg.norm(dirs[:, :2], axis=1, keepdims=True), 1e-12)
        centre = triangulate(origins[:, :2], flat)
        horizontal = np.maximum(np.linalg.norm(ev.rays[:, :2], axis=1), 1e-9)
        reach = np.einsum("ij,ij->i", centre - ev.origins[:, :2], ev.rays[:, :2]) / horizontal
        z = ev.origins[:, 2] + reach * ev.rays[:, 2] / horizontal
        z0, z1 = np.percentile(z, 1), np.percentile(z, 99)
        return np.array([*centre, z0, 0.08, max(z1, z0 + 0.2), 0.0, 0.0])
    low = pts[pts[:, 2] <= np.median(pts[:, 2])]
    centre = np.median(low[:, :2], axis=0)
    away = centre - np.mean(ev.origins[:, :2], axis=0) if len(ev.origins) else np.zeros(2)
    away = away / max(np.linalg.norm(away), 1e-9)
    z0, z1 = np.percentile(pts[:, 2], 1), np.percentile(pts[:, 2], 99) + 0.05
    return np.array([*(centre + 0.08 * away), z0, 0.08, max(z1, z0 + 0.2), 0.0, 0.0])


def ray_heights(ev: Evidence, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the height, m, at which each outline ray passes nearest a vertical axis at xy,
    horizontally; the index of its view, the rays that share a camera centre). Rays nearly
    vertical or pointing away from the axis are left out."""
    o, d = ev.origins[:, :2] - xy, ev.rays[:, :2]
    dd = np.einsum("ij,ij->i", d, d)
    t = -np.einsum("ij,ij->i", o, d) / np.maximum(dd, 1e-12)
    ok = (dd > 1e-6) & (t > 0)
    _, view = np.unique(ev.origins[ok], axis=0, return_inverse=True)
    return ev.origins[ok, 2] + t[ok] * ev.rays[ok, 2], view.ravel()


def end_bounds(ev: Evidence, theta0: np.ndarray, params: FitParams) -> tuple[float, float]:
    """(lowest foot, highest top) a cylinder may take: foot_margin_m below the lower of the lowest
    point and the height that foot_views views' rays reach down to at the start's axis, and
    top_margin_m above the higher of the highest point and the height that top_views views' rays
    reach up to there (all views, where fewer saw it). No evidence of an object lies beyond its
    ends: without the top's bound a top with no rim ray ran away (574 m), and one or two stray
    views of a taller object behind held it up; without the foot's, one stray detection of
    something low, whose outline rays passed a traffic light's axis 1.3 m up, stretched the light
    (hanging 5 m up) down to there (tests/data/light_stray_view.npz)."""
    lowest = [float(ev.points[:, 2].min())] if len(ev.points) else []
    highest = [float(ev.points[:, 2].max())] if len(ev.points) else []
    z, view = ray_heights(ev, theta0[:2])
    if len(z):
        n = int(view.max()) + 1
        up, down = np.full(n, -np.inf), np.full(n, np.inf)
        np.maximum.at(up, view, z)
        np.minimum.at(down, view, z)
        highest.append(float(np.sort(up)[::-1][min(params.top_views, n) - 1]))
        lowest.append(float(np.sort(down)[min(params.foot_views, n) - 1]))
    return ((min(lowest) if lowest else float(theta0[2])) - params.foot_margin_m,
            (max(highest) if highest else float(theta0[4])) + params.top_margin_m)


def _fit_cylinder_once(ev: Evidence, params: FitParams, theta0: np.ndarray):
    """One robust least-squares fit from theta0, its Jacobian by forward differences of
    JACOBIAN_STEP (the default steps scale with the world coordinates and fall below the
    search's tolerance)."""
    tilt = 0.1 if params.fit_tilt else 1e-9
    foot, top = end_bounds(ev, theta0, params)
    lower = np.array([-np.inf, -np.inf, foot, 0.01, -np.inf, -tilt, -tilt])
    upper = np.array([np.inf, np.inf, np.inf, params.max_radius_m, top, tilt, tilt])
    ends0 = theta0[[2, 4]].copy()

    def funs(thetas):
        out = []
        for theta, (pr, rr) in zip(thetas, cylinder_residuals_many(thetas, ev, params)):
            prior = theta[5:] / params.tilt_sigma if params.fit_tilt else np.zeros(2)
            # weak priors keep the ends near the points' extent where no outline ray sees them
            # (a top above every image, a foot behind a parked car)
            ends = (theta[[2, 4]] - ends0) / params.end_sigma_m
            out.append(np.concatenate([pr / params.point_sigma_m, rr, prior, ends,
                                       [min(theta[4] - theta[2] - MIN_CYLINDER_HEIGHT_M, 0.0) * 100]]))
        return out

    def fun(theta):
        return funs([theta])[0]

    def jac(theta):
        steps = []
        for j in range(len(theta)):
            step = theta.copy()
            step[j] += JACOBIAN_STEP if theta[j] + JACOBIAN_STEP <= upper[j] else -JACOBIAN_STEP
            steps.append(step)
        f0, *fs = funs([theta] + steps)  # one batched evaluation: each equals its own fun() call
        J = np.empty((len(f0), len(theta)))
        for j, (step, f) in enumerate(zip(steps, fs)):
            J[:, j] = (f - f0) / (step[j] - theta[j])
        return J

    return solve(fun, np.clip(theta0, lower + 1e-9, upper - 1e-9), lower, upper, params, jac)
