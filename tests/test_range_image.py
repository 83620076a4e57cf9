"""Range-image projection: z-buffer, index 0, vertical FOV, and polygons across the seam."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.range_image import fill_polygon, image_coords, project_points, project_points_argsort

LIDAR = SphericalLidar.uniform(16, 15.0, -25.0, 360, 0.1, 100.0, 0.5)


def test_nearest_point_wins_and_point_zero_is_a_point():
    # three points on one beam direction at 10, 5 and 20 m: point 1 (5 m) wins; point 0 alone elsewhere
    d = np.array([1.0, 0.0, 0.0])
    left = np.array([0.0, 1.0, 0.0])
    xyz = np.stack([left * 7.0, d * 10.0, d * 5.0, d * 20.0])
    proj = project_points(xyz, LIDAR)
    r0, c0 = proj.row[0], proj.col[0]
    assert proj.index[r0, c0] == 0 and proj.range[r0, c0] == pytest.approx(7.0)  # index 0 is kept
    r, c = proj.row[1], proj.col[1]
    assert (proj.row[1:] == r).all() and (proj.col[1:] == c).all()
    assert proj.index[r, c] == 2 and proj.range[r, c] == pytest.approx(5.0)
    assert proj.winner.tolist() == [True, False, True, False]
    assert proj.valid.sum() == 2 and (proj.range[~proj.valid] == -1).all()


def test_ties_go_to_the_lower_index_and_match_argsort_otherwise():
    rng = np.random.default_rng(0)
    xyz = rng.normal(0, 20, (20000, 3)) * [1, 1, 0.1]
    xyz = np.vstack([xyz, xyz[:100]])  # exact duplicates: same range, same pixel
    proj = project_points(xyz, LIDAR)
    assert not proj.winner[20000:].any()  # the later copy never wins
    index, image = project_points_argsort(xyz, LIDAR)
    assert np.allclose(np.where(proj.valid, proj.range, -1), image)  # same ranges as RangeNet++


def test_the_zbuffer_equals_a_sort_by_pixel_range_and_index():
    # a reference z-buffer: sort the valid points by (pixel, range, index) and keep each pixel's first
    rng = np.random.default_rng(1)
    xyz = rng.normal(0, 15, (30000, 3)) * [1, 1, 0.1]
    xyz = np.vstack([xyz, xyz[:500], xyz[:50] * (1 + 1e-9)])  # exact copies, and copies 1e-9 farther
    proj = project_points(xyz, LIDAR)
    ok = proj.row >= 0
    pix = proj.row[ok].astype(np.int64) * LIDAR.columns + proj.col[ok]
    idx = np.flatnonzero(ok)
    order = np.lexsort((idx, proj.depth[ok], pix))
    keep = np.r_[True, pix[order][1:] != pix[order][:-1]]
    expected = np.full(LIDAR.shape[0] * LIDAR.columns, -1)
    expected[pix[order][keep]] = idx[order][keep]
    assert np.array_equal(proj.index.ravel(), expected)
    assert np.array_equal(proj.range.ravel()[expected >= 0], proj.depth[expected[expected >= 0]].astype(np.float32))
    assert proj.winner.sum() == (expected >= 0).sum() and not proj.winner[30000:].any()


def test_points_outside_the_vertical_fov_are_flagged_not_clamped():
    xyz = np.array([[10.0, 0.0, 10.0], [10.0, 0.0, -10.0], [10.0, 0.0, 0.0]])  # +45, -45, 0 deg
    proj = project_points(xyz, LIDAR)
    assert proj.row.tolist()[:2] == [-1, -1] and proj.row[2] >= 0
    assert proj.valid.sum() == 1 and not proj.valid[0].any() and not proj.valid[-1].any()


def test_a_polygon_across_the_rear_seam_is_split_not_smeared():
    # a 20 deg wide plate straight behind the car: azimuth 170..190 deg
    az = np.radians([170.0, 190.0, 190.0, 170.0])
    pts = np.stack([-np.abs(np.cos(az)) * 10, np.sin(az) * 10, np.array([-1.0, -1.0, 1.0, 1.0])], axis=1)
    x, y, _ = image_coords(pts, LIDAR)
    mask = np.zeros(LIDAR.shape, np.uint8)
    fill_polygon(mask, x, y)
    cols = np.flatnonzero(mask.any(axis=0))
    assert 18 <= len(cols) <= 22  # 20 columns of 1 deg, not the ~340 between the two sides
    assert cols.min() == 0 and cols.max() == LIDAR.columns - 1
    assert set(cols) <= set(range(12)) | set(range(LIDAR.columns - 12, LIDAR.columns))


@settings(max_examples=50, deadline=None)
@given(st.floats(-179.0, 179.0), st.floats(-20.0, 10.0), st.floats(2.0, 80.0))
def test_image_coords_agree_with_the_pixel_of_a_point(az_deg, el_deg, r):
    az, el = np.radians(az_deg), np.radians(el_deg)
    p = np.array([[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]]) * r
    x, y, rng = image_coords(p, LIDAR)
    row, col, _, valid = LIDAR.project(p)
    assert rng[0] == pytest.approx(r)
    assert abs(x[0] - col[0]) <= 0.5 + 1e-9
    if valid[0]:
        assert abs(y[0] - row[0]) <= 0.5 + 1e-6


def test_network_inputs_hold_the_winning_point():
    from xdmap.render.range_image import network_inputs

    xyz = np.array([[10.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 8.0, 1.0]])
    channels, valid = network_inputs(xyz, np.array([0.1, 0.7, 0.3]), LIDAR)
    assert valid.sum() == 2 and channels.shape == (5, 16, 360)
    r, c = np.nonzero(valid & (channels[0] < 6))
    assert channels[:, r[0], c[0]].tolist() == pytest.approx([5.0, 5.0, 0.0, 0.0, 0.7])
    assert (channels[:, ~valid] == 0).all()


def test_projection_depth_is_the_norm_of_each_point_bit_for_bit():
    xyz = np.random.default_rng(3).normal(0.0, 20.0, (5000, 3))
    assert np.array_equal(project_points(xyz, LIDAR).depth, np.linalg.norm(xyz, axis=1))
