"""Point-cloud primitives (xdmap.geometry.clouds): voxel keys, sums and means, kNN normals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from xdmap.geometry import clouds

points_strategy = arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)),
                         elements=st.floats(-50.0, 50.0, allow_nan=False))


def test_voxel_means_known_answers():
    points = np.array([[0.1, 0.1, 0.1], [0.3, 0.2, 0.4], [0.6, 0.0, 0.0], [-0.1, 0.2, 0.2], [0.7, 0.4, 0.2]])
    times = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    means, counts = clouds.voxel_means(points, 0.5, extra=times)
    # keys sort by x cell first: (-1,0,0) < (0,0,0) < (1,0,0)
    assert np.allclose(means, [[-0.1, 0.2, 0.2, 4.0], [0.2, 0.15, 0.25, 1.5], [0.65, 0.2, 0.1, 4.0]])
    assert counts.tolist() == [1.0, 2.0, 2.0]
    keys, sums = clouds.group_sums(np.array([7, 3, 7, 7]), np.array([[1.0, 2.0], [5.0, 5.0], [3.0, 4.0], [2.0, 0.0]]))
    assert keys.tolist() == [3, 7] and sums.tolist() == [[5.0, 5.0, 1.0], [6.0, 6.0, 3.0]]
    _, weighted = clouds.group_sums(np.array([1, 1]), np.array([[1.0], [3.0]]), weights=np.array([3.0, 1.0]))
    assert weighted.tolist() == [[6.0, 4.0]]  # sum(w x), sum(w): a mean of 1.5


def test_time_bins_keep_the_two_ends_of_a_sweep_apart():
    points = np.array([[10.1, 0.1, 0.0], [10.2, 0.1, 0.0], [10.15, 0.12, 0.0]])
    means, counts = clouds.voxel_means(points, 0.25, extra=[0.0, 0.099, 0.001], bins=np.array([0, 31, 0]), n_bins=32)
    assert counts.tolist() == [2.0, 1.0] and means[:, 3].tolist() == [0.0005, 0.099]
    with pytest.raises(ValueError, match=r"bins must lie in \[0, 32\)"):
        clouds.voxel_keys(points, 0.25, np.array([0, 32, 0]), 32)


@given(points_strategy, st.floats(0.05, 5.0))
def test_a_voxel_mean_stays_in_its_voxel(points, voxel_m):
    keys = clouds.voxel_keys(points, voxel_m)
    unique, inverse = np.unique(keys, return_inverse=True)
    means, counts = clouds.voxel_means(points, voxel_m)
    assert len(means) == len(unique) and counts.sum() == len(points)
    lo = np.full((len(unique), 3), np.inf)
    hi = np.full((len(unique), 3), -np.inf)
    np.minimum.at(lo, inverse, points)
    np.maximum.at(hi, inverse, points)
    assert np.all(means >= lo - 1e-9) and np.all(means <= hi + 1e-9)  # within its points' bounds
    cell = np.floor(points / voxel_m)
    assert np.all(np.floor(means / voxel_m)[inverse] >= cell - 1) and np.all(np.floor(means / voxel_m)[inverse] <= cell)


@given(points_strategy, st.randoms(use_true_random=False))
def test_point_order_does_not_matter(points, random):
    order = list(range(len(points)))
    random.shuffle(order)
    a, ca = clouds.voxel_means(points, 0.5)
    b, cb = clouds.voxel_means(points[order], 0.5)
    assert np.array_equal(ca, cb) and np.allclose(a, b, rtol=0, atol=1e-12)


@settings(max_examples=50)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.1, 1.0), st.floats(-1000.0, 1000.0))
def test_the_normals_of_a_plane_are_its_normal(a, b, c, offset):
    n = np.array([a, b, c]) / np.linalg.norm([a, b, c])
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    grid = np.stack(np.meshgrid(np.arange(-5, 5) * 0.3, np.arange(-5, 5) * 0.3), -1).reshape(-1, 2)
    points = offset * n + grid[:, :1] * u + grid[:, 1:] * v
    found = clouds.normals(points, k=20)
    assert np.allclose(np.abs(found @ n), 1.0, atol=1e-6)
    some = clouds.normals(points, k=20, at=np.array([0, 7]))
    assert np.array_equal(some, found[[0, 7]])


def test_fewer_than_three_neighbours_give_a_zero_normal():
    points = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [5.0, 0.0, 0.0], [5.1, 0.0, 0.0], [5.0, 0.1, 0.0]])
    found = clouds.normals(points, k=20, radius_m=1.0)
    assert np.array_equal(found[:2], np.zeros((2, 3)))  # a pair: only 2 within 1 m
    assert np.allclose(np.abs(found[2:, 2]), 1.0)  # three in the z = 0 plane
    assert clouds.normals(points[:2]).tolist() == [[0.0, 0.0, 0.0]] * 2
    assert clouds.normals(np.zeros((0, 3))).shape == (0, 3)


def test_voxel_keys_refuse_coordinates_outside_the_packing_range():
    voxel = 0.25
    limit = clouds.key_range_m(voxel)
    assert clouds.axis_bits() == 21 and limit == pytest.approx(262144.0)
    assert clouds.axis_bits(32) == 19 and clouds.key_range_m(voxel, 32) == pytest.approx(65536.0)
    edge = np.array([[-limit, -limit, -limit], [limit - 0.01, limit - 0.01, limit - 0.01], [0.0, 0.0, 0.0]])
    keys = clouds.voxel_keys(edge, voxel)
    assert len(set(keys.tolist())) == 3 and np.all(keys >= 0)
    for far in ([limit, 0.0, 0.0], [0.0, -limit - 0.3, 0.0], [0.0, 0.0, 1e9]):
        with pytest.raises(ValueError, match=r"outside the packing range of \+-262144 m \(21 bits per axis"):
            clouds.voxel_keys(np.array([far]), voxel)
    with pytest.raises(ValueError, match=r"packing range of \+-65536 m \(19 bits"):
        clouds.voxel_keys(np.array([[7e4, 0.0, 0.0]]), voxel, np.array([3]), 32)


@given(arrays(np.int64, st.tuples(st.integers(1, 30), st.just(3)), elements=st.integers(-(2**18), 2**18 - 1)),
       st.integers(0, 31))
def test_distinct_cells_and_bins_get_distinct_keys(cells, b):
    points = (cells + 0.5) * 0.25
    bins = np.full(len(cells), b)
    keys = clouds.voxel_keys(points, 0.25, bins, 32)
    assert len(np.unique(keys)) == len(np.unique(cells, axis=0))
    other = clouds.voxel_keys(points, 0.25, (bins + 1) % 32, 32)
    assert not set(keys.tolist()) & set(other.tolist())


def test_smallest_eigenvector_known_answers():
    cov = np.stack([np.diag([3.0, 2.0, 1.0]), np.diag([1.0, 5.0, 0.5]), np.eye(3), np.zeros((3, 3))])
    vector, spread = clouds.smallest_eigenvector(cov)
    assert np.allclose(np.abs(vector[:2]), [[0, 0, 1], [0, 0, 1]], atol=1e-12)
    assert np.allclose(spread[:2], [2.0 / 3.0, 1.0 / 5.0])
    assert vector[2:].tolist() == [[0.0, 0.0, 0.0]] * 2 and spread[2:].tolist() == [0.0, 0.0]  # no plane at all


@settings(max_examples=60)
@given(arrays(np.float64, (3, 3), elements=st.floats(-1.0, 1.0)), st.floats(1e-3, 1.0), st.floats(1e-3, 1.0),
       st.floats(1e-4, 1.0))
def test_smallest_eigenvector_agrees_with_lapack(basis, large, middle, small):
    """Of a symmetric matrix with distinct eigenvalues, the closed form gives eigh's vector and spread."""
    q = np.linalg.qr(basis + 3.0 * np.eye(3))[0]  # an orthonormal basis
    values = np.sort([large, middle, small])
    assume(np.min(np.diff(values)) > 1e-3 * values[-1])
    cov = (q * values) @ q.T
    vector, spread = clouds.smallest_eigenvector(cov[None])
    w, v = np.linalg.eigh(cov)
    assert abs(abs(float(vector[0] @ v[:, 0])) - 1.0) < 1e-9
    assert spread[0] == pytest.approx(w[1] / w[2], rel=1e-9, abs=1e-12)
