"""Robust point-to-plane ICP whose result is a function of its inputs alone.

Open3D's ``registration_icp`` gathers the correspondences and sums the normal equations over
OpenMP threads in whatever order the threads finish: four calls on the same two clouds gave
four different transformations (equal fitness, differing in the last bits), with
``OMP_NUM_THREADS=1`` too, and odometry chains those bits into every later pose. Here the
nearest neighbours come from scipy's k-d tree (each query independent of the others) and the
6x6 system is summed by ``np.einsum`` in one fixed order, so that a drive gives the same poses,
byte for byte, run after run.

Each iteration linearises the point-to-plane residual r = (R p + t - q) . n about the current
transformation, weights it with Tukey's biweight (k = ``robust_kernel_m``), solves the 6x6
normal equations for a small rotation vector and translation, and left-multiplies the update.
The update rotates about the centroid of the moved source points (the sensor's surroundings),
not the target frame's origin: km from that origin the rotation and translation columns of
the system would be nearly parallel, and the solve loses digits in proportion to the distance.
It stops when an update moves less than ``converged_m`` and turns less than ``converged_deg``,
or after ``max_iterations``; the fitness and RMSE it reports are those of the correspondences
that gave the last update (after a converged update they would barely change, and finding them
again would cost a quarter of a registration). A source that depends on the estimate (a scan
deskewed with the motion it implies) is given as ``resample`` and drawn again after each
update, so that deskewing and registration converge in one loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from xdmap.geometry import se3


@dataclass(frozen=True)
class Target:
    """The registration target: points [M,3] float64 m, unit normals [M,3] (zero where a point
    has none: it then constrains nothing) and their k-d tree."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    @staticmethod
    def of(points: np.ndarray, normals: np.ndarray, tree: cKDTree | None = None) -> "Target":
        points = np.ascontiguousarray(points, dtype=np.float64)
        tree = cKDTree(points) if tree is None else tree
        return Target(points, np.ascontiguousarray(normals, dtype=np.float64), tree)


@dataclass(frozen=True)
class Result:
    T: np.ndarray  # [4,4] maps source points onto the target
    fitness: float  # share of source points with a correspondence within max_correspondence_m
    inlier_rmse: float  # RMS point-to-point distance of those correspondences (m)
    iterations: int


def _score(target: Target, points: np.ndarray, max_distance: float):
    """Nearest target index of each point, whether it lies within max_distance, fitness, RMSE."""
    distance, index = target.tree.query(points, k=1, distance_upper_bound=max_distance)
    valid = np.isfinite(distance)
    if not valid.any():
        return index, valid, 0.0, 0.0
    d = distance[valid]
    return index, valid, float(valid.sum() / len(points)), float(np.sqrt(np.dot(d, d) / valid.sum()))


def _update(target: Target, points: np.ndarray, index: np.ndarray, valid: np.ndarray, kernel_m: float,
            center: np.ndarray) -> np.ndarray:
    """The rigid update [4,4] of one Gauss-Newton step, a rotation about ``center`` [3] and a
    translation; the identity when the system is singular."""
    p = points[valid] - center
    q = target.points[index[valid]] - center
    n = target.normals[index[valid]]
    r = np.einsum("ij,ij->i", p - q, n)
    w = np.where(np.abs(r) <= kernel_m, (1.0 - (r / kernel_m) ** 2) ** 2, 0.0)
    J = np.concatenate([np.cross(p, n), n], axis=1)  # d r / d (omega, t)
    Jw = J * w[:, None]
    A = np.einsum("ni,nj->ij", Jw, J)
    b = -np.einsum("ni,n->i", Jw, r)
    try:
        x = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.eye(4)
    if not np.all(np.isfinite(x)):
        return np.eye(4)
    R = Rotation.from_rotvec(x[:3]).as_matrix()
    return se3.make(R, center + x[3:] - R @ center)  # p -> R (p - c) + c + t


def point_to_plane(source: np.ndarray, target: Target, init: np.ndarray, max_correspondence_m: float,
                   robust_kernel_m: float, max_iterations: int, converged_m: float = 5e-4,
                   converged_deg: float = 5e-3,
                   resample: Callable[[np.ndarray], np.ndarray] | None = None) -> Result:
    """Register source points [N,3] (m) onto the target, starting from init [4,4]. resample:
    None, or a function of the estimate T [4,4] giving the source points [N,3] for it (the same
    N; ``source`` is its value at init), called after each update."""
    source = np.ascontiguousarray(source, dtype=np.float64)
    centroid = source.mean(axis=0) if len(source) else np.zeros(3)
    T = np.asarray(init, dtype=np.float64).copy()
    points = se3.apply(T, source)
    index, valid, fitness, rmse = _score(target, points, max_correspondence_m)
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        if not valid.any():
            break
        center = se3.apply(T, centroid)
        update = _update(target, points, index, valid, robust_kernel_m, center)
        T = se3.orthonormalised(update @ T)
        moved = np.linalg.norm(se3.apply(update, center) - center)  # the update's translation at the centroid
        turned = np.degrees(Rotation.from_matrix(update[:3, :3]).magnitude())
        if moved < converged_m and turned < converged_deg:
            break  # fitness and RMSE stay those of the correspondences that gave this last, negligible update
        if resample is not None:
            source = np.ascontiguousarray(resample(T), dtype=np.float64)
        points = se3.apply(T, source)
        index, valid, fitness, rmse = _score(target, points, max_correspondence_m)
    return Result(T, fitness, rmse, iterations)
