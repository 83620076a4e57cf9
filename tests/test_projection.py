"""Pinhole and spherical projection round trips, FOV flags and the +-180 deg seam."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar

CAM = PinholeCamera.from_hfov(640, 240, 100.0)
LIDAR = SphericalLidar.uniform(rows=32, fov_up_deg=15.0, fov_down_deg=-25.0, columns=1024, sweep_period_s=0.1,
                               max_range_m=100.0, min_range_m=1.0)


def test_pinhole_known_pixel():
    f = 320.0 / np.tan(np.radians(50.0))
    uv, ok = CAM.project(np.array([[1.0, 0.5, 10.0]]))
    assert ok[0]
    assert np.allclose(uv[0], [319.5 + f * 0.1, 119.5 + f * 0.05])
    assert np.isclose(CAM.hfov_deg, 100.0)


@given(st.floats(0, 639), st.floats(0, 239), st.floats(0.5, 80.0))
def test_pinhole_round_trip(u, v, depth):
    ray = CAM.rays(np.array([[u, v]]))[0]
    uv, ok = CAM.project(ray[None] * depth / ray[2])
    assert ok[0] and np.allclose(uv[0], [u, v], atol=1e-6)


def test_pinhole_round_trip_with_distortion():
    cam = PinholeCamera(K=CAM.K, width=640, height=240, distortion=np.array([-0.1, 0.02, 0.001, -0.001, 0.0]))
    uv = np.array([[10.0, 20.0], [320.0, 120.0], [600.0, 200.0]])
    back, ok = cam.project(cam.rays(uv) * 7.0)
    assert ok.all() and np.allclose(back, uv, atol=1e-3)


def test_pinhole_points_behind_are_flagged():
    uv, ok = CAM.project(np.array([[0.0, 0.0, -5.0], [0.0, 0.0, 5.0]]))
    assert list(ok) == [False, True]
    assert np.isnan(uv[0]).all() and not CAM.in_image(uv)[0] and CAM.in_image(uv)[1]


def test_spherical_round_trip_of_every_beam_including_point_zero():
    dirs = LIDAR.directions().reshape(-1, 3)
    rows, cols = np.divmod(np.arange(len(dirs)), LIDAR.columns)
    r, c, rng, valid = LIDAR.project(dirs * 12.5)
    assert valid.all()
    assert np.array_equal(r, rows) and np.array_equal(c, cols)
    assert r[0] == 0 and c[0] == 0  # point index 0 is a real point in pixel (0, 0)
    assert np.allclose(rng, 12.5)


def test_spherical_independent_resolutions():
    assert LIDAR.shape == (32, 1024)
    assert np.allclose(np.diff(LIDAR.elevations_deg), -40.0 / 32)
    assert np.allclose(np.diff(LIDAR.column_azimuth()), -2 * np.pi / 1024)
    assert LIDAR.vertical_fov_deg == (15.0, -25.0)


def test_points_outside_vertical_fov_are_flagged_not_clamped():
    pts = np.array([[10.0, 0.0, 10.0 * np.tan(np.radians(16.0))], [10.0, 0.0, 10.0 * np.tan(np.radians(-26.0))],
                    [10.0, 0.0, 10.0 * np.tan(np.radians(14.9))]])
    r, _, _, valid = LIDAR.project(pts)
    assert list(valid) == [False, False, True]
    assert list(r) == [-1, -1, 0]


def test_seam_columns():
    """Just left of straight back is column 0; just right of it is the last column; forward is the middle."""
    eps = 1e-3
    pts = np.array([[-10.0, eps, 0.0], [-10.0, -eps, 0.0], [10.0, eps, 0.0], [10.0, -eps, 0.0]])
    _, c, _, _ = LIDAR.project(pts)
    assert list(c) == [0, 1023, 511, 512]


def test_column_times_span_the_sweep_with_forward_at_the_trigger():
    dt = LIDAR.time_offset()
    assert np.isclose(dt[0], -0.05 + 0.05 / 1024) and np.isclose(dt[-1], 0.05 - 0.05 / 1024)
    forward = np.argmin(np.abs(LIDAR.column_azimuth()))
    assert abs(dt[forward]) <= 0.1 / 1024


def test_irregular_beams_nearest_row():
    lidar = SphericalLidar(np.array([10.0, 2.0, 0.0, -1.0, -15.0]), 64, 0.1, 100.0, 1.0)
    el = np.radians(np.array([9.0, 5.9, 6.1, -0.4, -0.6, -8.1, -17.9, -23.0]))
    pts = np.stack([np.cos(el), np.zeros_like(el), np.sin(el)], axis=1) * 5.0
    r, _, _, valid = lidar.project(pts)
    assert list(r[valid]) == [0, 1, 0, 2, 3, 4, 4]
    assert list(valid) == [True] * 7 + [False]


@settings(deadline=None, max_examples=60)
@given(st.lists(st.floats(-40.0, 40.0), min_size=2, max_size=40, unique=True), st.integers(0, 2**32 - 1))
def test_the_row_lookup_equals_a_binary_search_over_the_beam_midpoints(elevations, seed):
    """The elevation-bin lookup of SphericalLidar.project gives the row a binary search gives,
    for irregular beams, for random points and for points on and next to every boundary."""
    el = np.array(sorted(elevations, reverse=True))
    if np.min(-np.diff(el)) < 1e-3:
        return
    lidar = SphericalLidar(el, 90, 0.1, 100.0, 0.5)
    bounds = (el[:-1] + el[1:]) / 2.0
    top, bottom = lidar.vertical_fov_deg
    edges = np.r_[bounds, top, bottom]
    probe = np.r_[edges, np.nextafter(edges, 90.0), np.nextafter(edges, -90.0),
                  np.random.default_rng(seed).uniform(bottom - 5.0, top + 5.0, 500)]
    e = np.radians(probe)
    pts = np.stack([np.cos(e), np.zeros_like(e), np.sin(e)], axis=1) * 9.0
    row, _, _, valid = lidar.project(pts)
    el_pts = np.degrees(np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1])))
    expected = np.searchsorted(-bounds, -el_pts, side="right")
    assert np.array_equal(valid, (el_pts <= top) & (el_pts >= bottom))
    assert np.array_equal(row[valid], expected[valid]) and (row[~valid] == -1).all()


def test_beam_directions_are_computed_once_and_read_only():
    d = LIDAR.directions()
    assert d is LIDAR.directions() and not d.flags.writeable
