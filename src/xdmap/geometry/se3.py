"""Rigid transforms as 4x4 homogeneous matrices.

Conventions: ``T_a_b`` maps points from frame b into frame a (``p_a = T_a_b @ p_b``),
so ``T_a_c = T_a_b @ T_b_c``. Batches are ``[..., 4, 4]`` float64 arrays. Quaternions
are scalar-last ``(qx, qy, qz, qw)``, as scipy writes them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

RIGID_TOLERANCE = 1e-6


def make(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """[..., 4, 4] transform from [..., 3, 3] rotation matrices and [..., 3] translations."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    shape = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = rotation
    T[..., :3, 3] = translation
    T[..., 3, 3] = 1.0
    return T


def from_xyz_quat(xyz: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """[..., 4, 4] transform from [..., 3] translation and [..., 4] quaternion (x, y, z, w)."""
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    R = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(quat.shape[:-1] + (3, 3))
    return make(R, xyz)


def to_xyz_quat(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation [..., 3] and unit quaternion [..., 4] (x, y, z, w, with w >= 0)."""
    T = np.asarray(T, dtype=np.float64)
    quat = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat(canonical=True)
    return T[..., :3, 3].copy(), quat.reshape(T.shape[:-2] + (4,))


def from_xyz_yaw(xyz: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """[..., 4, 4] transform: translation [..., 3], rotation about z by yaw [...] (rad)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return make(R, xyz)


def yaw_of(T: np.ndarray) -> np.ndarray:
    """Heading (rad) of the x axis of T projected on the xy plane."""
    T = np.asarray(T)
    return np.arctan2(T[..., 1, 0], T[..., 0, 0])


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s), exact (R^T, -R^T t), not a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def orthonormalised(T: np.ndarray) -> np.ndarray:
    """T ([..., 4, 4]) with its rotation replaced by the nearest rotation matrix (SVD, Frobenius
    norm) and its last row reset: chained products drift off SO(3) in the last bits, and the
    inverse-as-transpose then feeds that drift back into every later product."""
    T = np.asarray(T, dtype=np.float64)
    U, _, Vt = np.linalg.svd(T[..., :3, :3])
    flip = np.sign(np.linalg.det(U @ Vt))  # -1 where the nearest orthogonal matrix is a reflection
    U = U.copy()
    U[..., :, 2] *= flip[..., None]
    return make(U @ Vt, T[..., :3, 3])


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Product T1 @ T2 @ ... with broadcasting over leading dimensions."""
    out = np.asarray(transforms[0], dtype=np.float64)
    for T in transforms[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Transform [..., 3] points by T ([4, 4], or [..., 4, 4] matching the points' batch)."""
    T = np.asarray(T, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    if T.ndim == 2:
        return points @ T[:3, :3].T + T[:3, 3]
    return np.einsum("...ij,...j->...i", T[..., :3, :3], points) + T[..., :3, 3]


def is_rigid(T: np.ndarray, tol: float = RIGID_TOLERANCE) -> bool:
    """True if T is a finite 4x4 proper rigid transform (R^T R = I, det R = +1, last row 0 0 0 1)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol)
    )


def interpolate(times: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """SE(3) interpolation: translation linear, rotation by slerp, between bracketing poses.

    times: [N] strictly increasing (s); poses: [N, 4, 4]; query: [M] (s), each within
    [times[0], times[-1]]. Returns [M, 4, 4]. Raises ValueError outside the range:
    extrapolating a pose silently is how scans get smeared.
    """
    times = np.asarray(times, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    query = np.atleast_1d(np.asarray(query, dtype=np.float64))
    if times.ndim != 1 or len(times) < 2 or poses.shape != (len(times), 4, 4):
        raise ValueError(f"interpolate needs [N>=2] times and [N,4,4] poses, got {times.shape}, {poses.shape}")
    if np.any(np.diff(times) <= 0):
        raise ValueError("interpolate: times must be strictly increasing")
    if query.size and (query.min() < times[0] or query.max() > times[-1]):
        raise ValueError(
            f"interpolate: query time(s) in [{query.min():.6f}, {query.max():.6f}] s lie outside "
            f"the poses' span [{times[0]:.6f}, {times[-1]:.6f}] s"
        )
    idx = np.clip(np.searchsorted(times, query, side="right") - 1, 0, len(times) - 2)
    w = (query - times[idx]) / (times[idx + 1] - times[idx])
    xyz = (1.0 - w)[:, None] * poses[idx, :3, 3] + w[:, None] * poses[idx + 1, :3, 3]
    # slerp on the bracketing pairs only: R_i exp(w log(R_i^T R_i+1)); building a Slerp over a
    # long series for every query costs more than the interpolation itself
    r0 = Rotation.from_matrix(poses[idx, :3, :3])
    step = r0.inv() * Rotation.from_matrix(poses[idx + 1, :3, :3])
    rotations = r0 * Rotation.from_rotvec(w[:, None] * step.as_rotvec())
    return make(rotations.as_matrix(), xyz)


def relative_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation error (m) and rotation angle error (rad) of inverse(T_true) @ T_est."""
    D = compose(inverse(T_true), T_est)
    angle = Rotation.from_matrix(D[..., :3, :3].reshape(-1, 3, 3)).magnitude().reshape(D.shape[:-2])
    return np.linalg.norm(D[..., :3, 3], axis=-1), angle


def exp(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """[N,4,4] exp of the twists (v [N,3] m, w [N,3] rad): constant body velocity and rate for unit time."""
    theta = np.linalg.norm(w, axis=1)
    W = np.zeros((len(w), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W -= np.swapaxes(W, 1, 2)
    small = theta < 1e-8
    th = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(th)) / th**2)
    b = np.where(small, 1.0 / 6.0, (th - np.sin(th)) / th**3)
    V = np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)
    return make(Rotation.from_rotvec(w).as_matrix(), np.einsum("nij,nj->ni", V, v))


def fit_rigid_2d(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray]:
    """(yaw, shift [2]) minimising |R(yaw) src + shift - dst|^2 over [N,2] pairs (Kabsch in 2D)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    H = (src - cs).T @ (dst - cd)
    yaw = float(np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1]))
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return yaw, cd - R @ cs
