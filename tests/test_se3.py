"""SE(3) algebra: properties that must hold for any rigid transform (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from xdmap.geometry import se3

coords = st.floats(-100.0, 100.0, allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def transforms(draw):
    q = np.array([draw(unit) for _ in range(4)])
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    t = np.array([draw(coords) for _ in range(3)])
    return se3.from_xyz_quat(t, q / np.linalg.norm(q))


@given(transforms())
def test_inverse_composes_to_identity(T):
    assert np.allclose(se3.compose(T, se3.inverse(T)), np.eye(4), atol=1e-9)
    assert np.allclose(se3.compose(se3.inverse(T), T), np.eye(4), atol=1e-9)


@given(transforms(), transforms(), transforms())
def test_compose_is_associative_and_matches_applying_in_turn(A, B, C):
    assert np.allclose(se3.compose(se3.compose(A, B), C), se3.compose(A, se3.compose(B, C)), atol=1e-7)
    p = np.array([[1.0, -2.0, 3.0], [0.0, 0.0, 0.0]])
    assert np.allclose(se3.apply(se3.compose(A, B), p), se3.apply(A, se3.apply(B, p)), atol=1e-7)


@given(transforms())
def test_transforms_are_rigid_and_preserve_distances(T):
    assert se3.is_rigid(T)
    p, q = np.array([1.0, 2.0, 3.0]), np.array([-4.0, 0.5, 2.0])
    assert np.isclose(np.linalg.norm(se3.apply(T, p) - se3.apply(T, q)), np.linalg.norm(p - q))


@given(transforms())
def test_quaternion_round_trip(T):
    xyz, q = se3.to_xyz_quat(T)
    assert q[3] >= 0.0 and np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(se3.from_xyz_quat(xyz, q), T, atol=1e-9)


@settings(max_examples=50)
@given(transforms(), transforms(), st.floats(0.0, 1.0))
def test_interpolation_hits_end_points_and_moves_at_constant_rate(A, B, w):
    times = np.array([10.0, 12.0])
    poses = np.stack([A, B])
    ends = se3.interpolate(times, poses, times)
    assert np.allclose(ends, poses, atol=1e-9)
    mid = se3.interpolate(times, poses, np.array([10.0 + 2.0 * w]))[0]
    assert np.allclose(mid[:3, 3], (1 - w) * A[:3, 3] + w * B[:3, 3], atol=1e-9)
    # slerp: the rotation angle travelled is proportional to time
    _, angle_total = se3.relative_error(B, A)
    _, angle_part = se3.relative_error(mid, A)
    assert np.isclose(angle_part, w * angle_total, atol=1e-6)


def test_interpolation_refuses_to_extrapolate():
    poses = np.stack([np.eye(4), se3.from_xyz_yaw(np.array([1.0, 0, 0]), 0.5)])
    with pytest.raises(ValueError, match="outside"):
        se3.interpolate(np.array([0.0, 1.0]), poses, np.array([1.5]))


def test_is_rigid_rejects_scale_reflection_and_bad_last_row():
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    assert se3.is_rigid(se3.make(R, [1, 2, 3]))
    assert not se3.is_rigid(se3.make(1.01 * R, [1, 2, 3]))
    assert not se3.is_rigid(se3.make(np.diag([1.0, 1.0, -1.0]), [0, 0, 0]))
    bad = se3.make(R, [0, 0, 0])
    bad[3, 0] = 0.1
    assert not se3.is_rigid(bad)


def test_known_composition():
    """A 90 deg yaw then a 1 m step forward moves along +y."""
    T = se3.compose(se3.from_xyz_yaw(np.zeros(3), np.pi / 2), se3.make(np.eye(3), [1.0, 0.0, 0.0]))
    assert np.allclose(T[:3, 3], [0.0, 1.0, 0.0])
    assert np.isclose(se3.yaw_of(T), np.pi / 2)


@given(transforms(), st.lists(st.floats(-1e-3, 1e-3, allow_nan=False), min_size=9, max_size=9))
def test_orthonormalised_is_the_nearest_rotation_and_keeps_the_translation(T, noise):
    """A rotation perturbed off SO(3) (as chained products drift) comes back to the nearest
    rotation: rigid, within the perturbation of the original, and a rotation stays itself."""
    drifted = T.copy()
    drifted[:3, :3] += np.reshape(noise, (3, 3))
    fixed = se3.orthonormalised(drifted)
    assert se3.is_rigid(fixed, tol=1e-12) and np.array_equal(fixed[:3, 3], T[:3, 3])
    assert np.abs(fixed[:3, :3] - T[:3, :3]).max() < 1e-2
    # nearest in the Frobenius norm: no closer than the rotation we started from
    assert np.linalg.norm(fixed[:3, :3] - drifted[:3, :3]) <= np.linalg.norm(T[:3, :3] - drifted[:3, :3]) + 1e-12
    assert np.allclose(se3.orthonormalised(T), T, atol=1e-12)


def test_orthonormalised_turns_a_reflection_into_a_rotation_and_works_on_batches():
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    assert np.linalg.det(se3.orthonormalised(mirror)[:3, :3]) == pytest.approx(1.0)
    batch = np.stack([np.eye(4), se3.from_xyz_yaw(np.array([1.0, 2.0, 3.0]), 0.5)])
    assert se3.orthonormalised(batch).shape == (2, 4, 4)
    assert np.allclose(se3.orthonormalised(batch), batch, atol=1e-12)
