"""Point-cloud primitives: voxel keys, voxel sums and means, k-nearest-neighbour normals.

Every result is a function of its inputs alone (no threads, fixed summation order), so that
the LiDAR odometry built on them gives the same bytes run after run.

Voxel keys pack a point's integer voxel cell (floor(p / voxel_m) per axis) and an optional
small bin number (a firing-time bin) into one int64: each axis gets ``axis_bits(n_bins)``
signed bits, so cells must lie in [-2^(b-1), 2^(b-1)), i.e. coordinates within
``key_range_m(voxel_m, n_bins)`` of the origin (262 km at 0.25 m without bins); outside it
``voxel_keys`` raises instead of letting two far-apart voxels share a key.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

KEY_BITS = 63  # of an int64, the sign bit left unused


def axis_bits(n_bins: int = 1) -> int:
    """Signed bits per axis of a voxel key that also holds a bin number in [0, n_bins)."""
    return (KEY_BITS - int(n_bins - 1).bit_length()) // 3


def key_range_m(voxel_m: float, n_bins: int = 1) -> float:
    """Largest |coordinate| (m) whose voxel a key can hold: voxel_m * 2^(axis_bits - 1)."""
    return voxel_m * 2.0 ** (axis_bits(n_bins) - 1)


def voxel_keys(points: np.ndarray, voxel_m: float, bins: np.ndarray | None = None, n_bins: int = 1) -> np.ndarray:
    """[N] int64 key of each point's voxel (and bin).

    points: [N,3] float m; bins: [N] int in [0, n_bins) or None (all in bin 0). Raises
    ValueError, naming the limit, for a point outside ``key_range_m`` or a bin outside range."""
    bits = axis_bits(n_bins)
    half = 1 << (bits - 1)
    cells = np.floor(np.asarray(points, dtype=np.float64) / voxel_m)
    if cells.size and not (np.all(cells >= -half) and np.all(cells < half)):
        far = float(np.max(np.abs(np.asarray(points, dtype=np.float64))))
        raise ValueError(f"voxel keys: a coordinate of {far:.6g} m lies outside the packing range of "
                         f"+-{key_range_m(voxel_m, n_bins):.6g} m ({bits} bits per axis of {voxel_m} m voxels)")
    cells = cells.astype(np.int64) + half  # in [0, 2^bits)
    keys = (cells[:, 0] << (2 * bits)) | (cells[:, 1] << bits) | cells[:, 2]
    if n_bins > 1:
        bins = np.asarray(bins, dtype=np.int64)
        if bins.size and (bins.min() < 0 or bins.max() >= n_bins):
            raise ValueError(f"voxel keys: bins must lie in [0, {n_bins}), got [{bins.min()}, {bins.max()}]")
        keys = (keys << (KEY_BITS - 3 * bits)) | bins
    return keys


def group_sums(keys: np.ndarray, values: np.ndarray,
               weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sums of the value rows that share a key.

    keys: [N] int64; values: [N,C] float; weights: [N] float or None (1 each). Returns the
    sorted unique keys [G] and [G,C+1] float64 sums: sum(w * values) per column, then
    sum(w) (with unit weights, the count) as the last column. Sums run in point order (bincount)."""
    values = np.asarray(values, dtype=np.float64).reshape(len(keys), -1)
    unique, inverse = np.unique(keys, return_inverse=True)
    w = np.ones(len(keys)) if weights is None else np.asarray(weights, dtype=np.float64)
    out = np.empty((len(unique), values.shape[1] + 1))
    for c in range(values.shape[1]):
        out[:, c] = np.bincount(inverse, weights=w * values[:, c], minlength=len(unique))
    out[:, -1] = np.bincount(inverse, weights=w, minlength=len(unique))
    return unique, out


def means_of(sums: np.ndarray) -> np.ndarray:
    """[G,C] means from group_sums' [G,C+1] sums (sum / count)."""
    return sums[:, :-1] / sums[:, -1:]


def voxel_means(points: np.ndarray, voxel_m: float, extra: np.ndarray | None = None, bins: np.ndarray | None = None,
                n_bins: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the points in each voxel (and bin), and the mean of their extra columns.

    points: [N,3] float m; extra: [N,E] or [N] float (e.g. firing times, s) or None. Returns
    means [G,3+E] float64 (points' coordinates, then extra) and counts [G] float64, ordered by key."""
    values = points if extra is None else np.c_[points, np.asarray(extra, dtype=np.float64).reshape(len(points), -1)]
    _, sums = group_sums(voxel_keys(points, voxel_m, bins, n_bins), values)
    return means_of(sums), sums[:, -1]


def normals(points: np.ndarray, k: int = 20, radius_m: float = np.inf, at: np.ndarray | None = None,
            tree: cKDTree | None = None, return_spread: bool = False):
    """Unit surface normals [M,3] float64 from the k nearest of ``points`` ([N,3] m).

    The normal of point i is the eigenvector of the smallest eigenvalue of the covariance of
    its k nearest points within radius_m (itself included); [0, 0, 0] where fewer than 3 are
    found. ``at`` ([M] int indices into points) picks the points to fit (default: all);
    ``tree`` is a k-d tree of ``points`` when the caller has one. The sign is arbitrary.
    With return_spread, also the spread [M] float64: middle over largest eigenvalue, in [0, 1]
    (near 0 where the neighbours lie along a line and the normal is poorly defined; 0 without one)."""
    points = np.asarray(points, dtype=np.float64)
    at = np.arange(len(points)) if at is None else np.asarray(at, dtype=np.int64)
    out, spread = np.zeros((len(at), 3)), np.zeros(len(at))
    if len(at) == 0 or len(points) == 0:
        return (out, spread) if return_spread else out
    tree = cKDTree(points) if tree is None else tree
    k = min(k, len(points))
    distance, index = tree.query(points[at], k=k, distance_upper_bound=radius_m)
    distance, index = distance.reshape(len(at), k), index.reshape(len(at), k)
    found = np.isfinite(distance)  # [M,k]; a missing neighbour has index N
    n = found.sum(axis=1)
    ok = n >= 3
    if ok.any():
        neighbours = points[np.where(found[ok], index[ok], 0)]  # [m,k,3]
        w = found[ok].astype(np.float64)  # [m,k]
        mean = np.einsum("mkj,mk->mj", neighbours, w) / n[ok, None]
        d = (neighbours - mean[:, None, :]) * w[:, :, None]
        cov = np.matmul(d.transpose(0, 2, 1), d)  # [m,3,3], k-fold sums in a fixed order
        out[ok], spread[ok] = smallest_eigenvector(cov)
    return (out, spread) if return_spread else out


def smallest_eigenvector(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unit eigenvector of the smallest eigenvalue of each symmetric 3x3 matrix [M,3,3], and
    the spread [M] (middle over largest eigenvalue), in closed form: the eigenvalues from the
    trigonometric solution of the characteristic cubic, the eigenvector as the longest cross
    product of two rows of cov - lambda_min I. A batch of LAPACK calls (``np.linalg.eigh``) costs
    2.6 times as much for 3x3 matrices. The vector agrees with eigh's to about 1e-7 rad where
    the smallest eigenvalue is 1e-4 of the largest (a plane of 20 points with 1 cm noise over
    1 m). For a multiple of the identity (or zero) it is [0, 0, 0] with spread 0, so the normal
    constrains nothing; where the two smallest eigenvalues coincide (points on a line) the
    normal is undefined and the spread near 0 says so. Sign arbitrary."""
    cov = np.asarray(cov, dtype=np.float64)
    a00, a11, a22 = cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2]
    a01, a02, a12 = cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 ** 2 + b11 ** 2 + b22 ** 2 + 2.0 * (a01 ** 2 + a02 ** 2 + a12 ** 2)) / 6.0)
    scale = np.where(p > 0, p, 1.0)
    det = (b00 * (b11 * b22 - a12 ** 2) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)) / scale ** 3
    phi = np.arccos(np.clip(det / 2.0, -1.0, 1.0)) / 3.0
    largest = q + 2.0 * p * np.cos(phi)
    smallest = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    middle = 3.0 * q - largest - smallest
    rows = cov - smallest[:, None, None] * np.eye(3)
    crosses = np.stack([np.cross(rows[:, 0], rows[:, 1]), np.cross(rows[:, 0], rows[:, 2]),
                        np.cross(rows[:, 1], rows[:, 2])], axis=1)  # [M,3,3]
    length = np.linalg.norm(crosses, axis=2)
    best = np.argmax(length, axis=1)
    pick = np.arange(len(cov))
    vector, norm = crosses[pick, best], length[pick, best]
    # with two equal smallest eigenvalues the rows span one line and every cross product vanishes
    good = norm > 1e-9 * np.maximum(largest, np.finfo(np.float64).tiny) ** 2
    vector = np.where(good[:, None], vector / np.where(good, norm, 1.0)[:, None], 0.0)
    spread = np.where(good, np.clip(middle, 0.0, None) / np.maximum(largest, np.finfo(np.float64).tiny), 0.0)
    return vector, spread
