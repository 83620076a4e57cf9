"""Motion compensation: a wall and a pole measured by a moving rolling-shutter LiDAR are put back."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap.geometry import se3
from xdmap.motion import PoseTrack, compensate, constant_velocity_track, scale_motion

T_VL = se3.make(np.eye(3), [1.0, 0.0, 1.9])


def _track(speed=10.0, yaw_rate=0.3):
    """A car turning at constant speed and yaw rate, sampled at 10 Hz."""
    t = np.arange(0.0, 2.01, 0.1)
    yaw = yaw_rate * t
    xy = np.stack([np.sin(yaw), 1 - np.cos(yaw)], axis=1) * speed / yaw_rate
    return PoseTrack(t, se3.from_xyz_yaw(np.c_[xy, np.zeros(len(t))], yaw), margin_s=0.1), speed


def _measure(world: np.ndarray, times: np.ndarray, track: PoseTrack) -> np.ndarray:
    """Raw points: each world point in the LiDAR frame of its own time (what the sensor reports)."""
    T_world_lidar = track.at(times) @ T_VL
    return np.einsum("nij,nj->ni", se3.inverse(T_world_lidar), np.c_[world, np.ones(len(world))])[:, :3]


def _wall_and_pole():
    """A wall behind the car at x = -20 (y in [-10, 10], seen at the start and the end of the sweep)
    and a pole of radius 0.1 at (-12, -6): surface points and the time at which a clockwise LiDAR
    (trigger t = 1 s at az = 0, 0.1 s sweep, the car at the origin) sees them."""
    y, z = np.meshgrid(np.linspace(-10, 10, 60), np.linspace(0, 4, 8))
    wall = np.c_[np.full(y.size, -20.0), y.ravel(), z.ravel()]
    a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.linspace(0, 4, 8))
    pole = np.c_[-12 + 0.1 * np.cos(a.ravel()), -6 + 0.1 * np.sin(a.ravel()), z.ravel()]
    points = np.vstack([wall, pole])
    azimuth = np.arctan2(points[:, 1], points[:, 0])
    times = 1.0 - azimuth / (2 * np.pi) * 0.1  # clockwise: negative azimuth is seen later
    return points, times, len(wall)


def test_compensation_restores_a_distorted_wall_and_pole():
    track, speed = _track()
    world, times, n_wall = _wall_and_pole()
    raw = _measure(world, times, track)
    truth = se3.apply(se3.inverse(track.at(np.array([1.0]))[0] @ T_VL), world)
    # as measured the scan is distorted by up to speed * sweep / 2
    distortion = np.linalg.norm(raw - truth, axis=1)
    assert distortion.max() > 0.3
    fixed = compensate(raw, times, 1.0, track, T_VL, time_step_s=1e-9)
    assert np.abs(fixed - truth).max() < 1e-6
    # in the world, the wall is flat again and the pole round at its radius
    T_ref = track.at(np.array([1.0]))[0] @ T_VL
    wall, raw_wall = se3.apply(T_ref, fixed[:n_wall]), se3.apply(T_ref, raw[:n_wall])
    assert np.allclose(wall[:, 0], -20.0, atol=1e-6) and np.ptp(raw_wall[:, 0]) > 0.3
    pole, raw_pole = se3.apply(T_ref, fixed[n_wall:]), se3.apply(T_ref, raw[n_wall:])
    assert np.allclose(np.hypot(pole[:, 0] + 12, pole[:, 1] + 6), 0.1, atol=1e-6)
    assert np.abs(np.hypot(raw_pole[:, 0] + 12, raw_pole[:, 1] + 6) - 0.1).max() > 0.05


def test_time_grouping_error_stays_below_speed_times_step():
    track, speed = _track()
    world, times, _ = _wall_and_pole()
    raw = _measure(world, times, track)
    exact = compensate(raw, times, 1.0, track, T_VL, time_step_s=1e-9)
    grouped = compensate(raw, times, 1.0, track, T_VL, time_step_s=1e-4)
    assert np.abs(grouped - exact).max() < speed * 1e-4  # half a step of motion, at most


def test_track_extrapolates_within_margin_only():
    track, speed = _track()
    before = track.at(np.array([-0.05]))[0]
    # constant velocity: half a step back along the first segment
    expected = track.T[0] @ scale_motion(se3.compose(se3.inverse(track.T[0]), track.T[1]), -0.5)
    assert np.allclose(before, expected)
    with pytest.raises(ValueError, match="outside the poses' span"):
        track.at(np.array([-0.2]))


def test_constant_velocity_track_is_identity_at_reference():
    rel = se3.from_xyz_yaw(np.array([1.0, 0.1, 0.0]), 0.02)
    track = constant_velocity_track(5.0, rel, 0.1, margin_s=0.1)
    assert np.allclose(track.at(np.array([5.0]))[0], np.eye(4))
    assert np.allclose(track.at(np.array([5.1]))[0], rel)
    back = track.at(np.array([4.9]))[0]  # constant velocity backwards: rotation inverted, translation negated
    assert np.allclose(back[:3, :3], rel[:3, :3].T) and np.allclose(back[:3, 3], -rel[:3, 3])


def test_empty_scan_compensates_to_empty():
    track, _ = _track()
    assert compensate(np.zeros((0, 3)), np.zeros(0), 1.0, track, T_VL).shape == (0, 3)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(0.0, 20.0), st.floats(-0.05, 0.05))
def test_points_at_the_reference_time_do_not_move(yaw_rate, speed, dt):
    yaw_rate = yaw_rate if abs(yaw_rate) > 1e-3 else 1e-3
    track, _ = _track(speed + 1e-3, yaw_rate)
    points = np.random.default_rng(0).uniform(-20, 20, (50, 3))
    assert np.allclose(compensate(points, np.full(50, 1.0), 1.0, track, T_VL), points, atol=1e-9)
    # and compensation to t_ref then back to t is the identity
    there = compensate(points, np.full(50, 1.0 + dt), 1.0, track, T_VL, time_step_s=1e-9)
    back = compensate(there, np.full(50, 1.0), 1.0 + dt, track, T_VL, time_step_s=1e-9)
    assert np.allclose(back, points, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.5, 0.5), st.floats(-2.0, 2.0),
       st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=8))
def test_a_point_moved_by_its_share_of_a_motion(rx, ry, rz, tx, shares):
    """move_scaled maps point i by scale_motion(rel, s_i): the vectorised Rodrigues rotation
    equals the matrices one by one, and matches the constant-velocity deskew of compensate."""
    from scipy.spatial.transform import Rotation

    from xdmap.motion import move_scaled

    rel = se3.make(Rotation.from_rotvec([rx, ry, rz]).as_matrix(), [tx, 0.3 * tx, -0.1])
    s = np.array(shares)
    points = np.c_[np.linspace(-30, 30, len(s)), np.linspace(5, -5, len(s)), np.full(len(s), 1.5)]
    moved = move_scaled(rel, s, points)
    one_by_one = np.stack([se3.apply(scale_motion(rel, si), p[None])[0] for si, p in zip(s, points)])
    assert np.allclose(moved, one_by_one, atol=1e-9)
    track = constant_velocity_track(1.0, rel, 0.1, 0.1)
    t = 1.0 + 0.1 * s
    deskewed = se3.apply(T_VL, compensate(points, t, 1.0, track, T_VL, time_step_s=1e-12))
    assert np.allclose(move_scaled(rel, s, se3.apply(T_VL, points)), deskewed, atol=1e-6)
