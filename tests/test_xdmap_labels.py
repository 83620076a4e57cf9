"""XD-MAP label rendering: occlusion order, dilation, margins, the seam, the element range."""

from __future__ import annotations

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap import labels
from xdmap.geometry import se3
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import (LabelParams, PixelBeams, cast_cylinder, element_hits, pixel_beams, render_xdmap,
                                       volume_distance, within_range)

LIDAR = SphericalLidar.uniform(32, 15.0, -25.0, 720, 0.1, 100.0, 0.5)
T_WL = se3.make(np.eye(3), [0.0, 0.0, 1.9])  # LiDAR 1.9 m above the world origin


def _pole(element, x, y, r=0.15, h=6.0, label=labels.POLE):
    return {"element": element, "class": label, "shape": "cylinder", "x": x, "y": y, "z": 0.0, "radius": r,
            "height": h, "tilt_x": 0.0, "tilt_y": 0.0, "width": np.nan, "yaw": np.nan}


def _sign(element, x, y, z=2.5, w=0.8, h=0.8, yaw=np.pi, shape="rectangle"):
    return {"element": element, "class": labels.TRAFFIC_SIGN, "shape": shape, "x": x, "y": y, "z": z,
            "radius": np.nan, "height": h, "tilt_x": np.nan, "tilt_y": np.nan, "width": w, "yaw": yaw}


def _render(rows, xyz=np.zeros((0, 3)), range_m=50.0, **kw):
    return render_xdmap(xyz, T_WL, pd.DataFrame(rows), LIDAR, range_m, LabelParams(**kw))


def test_nearer_elements_overwrite_farther_ones():
    out = _render([_pole(1, 20.0, 0.0, r=0.5), _pole(2, 10.0, 0.0, r=0.15)])
    cols_near = np.flatnonzero((out.instance == 2).any(axis=0))
    assert len(cols_near) > 0 and (out.instance == 1).any()
    # where both project, the near pole wins; the far one shows around it
    assert ((out.instance[:, cols_near] == 1).sum() < (out.instance[:, cols_near] == 2).sum())
    assert (out.semantic[out.instance > 0] == labels.POLE).all()
    # order in the table does not matter
    swapped = _render([_pole(2, 10.0, 0.0, r=0.15), _pole(1, 20.0, 0.0, r=0.5)])
    assert np.array_equal(swapped.instance, out.instance)


def test_dilation_grows_by_an_angle_and_only_into_free_pixels():
    col_deg = 360.0 / LIDAR.columns
    thin = _render([_sign(5, 15.0, 0.0)], dilate_deg=0.0)
    grown = _render([_sign(5, 15.0, 0.0)], dilate_deg=col_deg)
    cols = np.flatnonzero((thin.instance == 5).any(axis=0))
    cols2 = np.flatnonzero((grown.instance == 5).any(axis=0))
    # a plate facing the sensor: grown by one column's angle, it gains exactly one column a side
    assert (cols2.min(), cols2.max()) == (cols.min() - 1, cols.max() + 1)
    assert np.array_equal(grown.instance_undilated, thin.instance)
    assert np.array_equal(grown.semantic_undilated, thin.semantic)
    # a pole just right of the plate, farther away: its rim may not take the plate's own pixels,
    # and the plate's rim may not take the pole's
    both = _render([_sign(5, 15.0, 0.0), _pole(6, 25.0, -0.9, r=0.1)], dilate_deg=2 * col_deg)
    alone = _render([_pole(6, 25.0, -0.9, r=0.1)], dilate_deg=0.0)
    assert (both.instance[thin.instance == 5] == 5).all()
    assert (both.instance[(alone.instance == 6) & (thin.instance == 0)] == 6).all()


def test_pixels_are_labelled_by_the_beam_through_their_centre():
    """A pole r at distance d straight ahead covers the columns whose centre azimuth lies within
    asin(r / d) of it, and no others, without the dilation."""
    r, d = 0.15, 12.0
    out = _render([_pole(1, d, 0.0, r=r)], dilate_deg=0.0)
    az = np.degrees(LIDAR.column_azimuth())
    expected = np.flatnonzero(np.abs(az) <= np.degrees(np.arcsin(r / d)))
    assert np.array_equal(np.flatnonzero((out.instance == 1).any(axis=0)), expected)
    # straight ahead is a column boundary (centres at +-half a column): a 1 cm pole there lies
    # between two beams and covers no pixel undilated, whatever its fill would touch
    assert not _render([_pole(2, d, 0.0, r=0.005)], dilate_deg=0.0, min_area_deg2=0.0).instance.any()


def test_a_sign_seen_from_behind_keeps_the_pixels_its_post_does_not_hide():
    """The per-pixel z-buffer: a plate 15 m ahead on a post; seen from the front the plate hides
    the post's top, seen from behind the post (nearer there) hides only its own strip."""
    post = _pole(2, 15.0, 0.0, r=0.1, h=2.5)  # its top at the plate's centre height
    front = _render([_sign(1, 14.9, 0.0, z=2.5, yaw=np.pi), dict(post)], dilate_deg=0.0)
    behind = _render([_sign(1, 15.1, 0.0, z=2.5, yaw=0.0), dict(post)], dilate_deg=0.0)
    plate_only = _render([_sign(1, 14.9, 0.0, z=2.5, yaw=np.pi)], dilate_deg=0.0).instance == 1
    assert (front.instance[plate_only] == 1).all()
    post_only = _render([post], dilate_deg=0.0).instance == 2
    assert (behind.instance[post_only] == 2).all()
    # from behind, the plate keeps every pixel of it that the post does not cover
    behind_plate = _render([_sign(1, 15.1, 0.0, z=2.5, yaw=0.0)], dilate_deg=0.0).instance == 1
    assert (behind.instance[behind_plate & ~post_only] == 1).all()
    assert (behind_plate & ~post_only).sum() > (behind_plate & post_only).sum() > 0


def test_the_size_filter_is_an_angle_and_keeps_the_same_objects_at_any_resolution():
    fine = SphericalLidar.uniform(128, 15.0, -25.0, 1812, 0.1, 100.0, 0.5)
    small = [_sign(1, 40.0, 0.0, z=2.5, w=0.3, h=0.3)]  # 0.43 x 0.43 deg: 0.18 square degrees
    for lidar in (LIDAR, fine):
        kept = render_xdmap(np.zeros((0, 3)), T_WL, pd.DataFrame(small), lidar, 50.0, LabelParams(min_area_deg2=0.12))
        gone = render_xdmap(np.zeros((0, 3)), T_WL, pd.DataFrame(small), lidar, 50.0, LabelParams(min_area_deg2=0.25))
        assert kept.instance.any() and not gone.instance.any()
    hits = element_hits(T_WL, pd.DataFrame(small + [_pole(2, 80.0, 0.0)]), LIDAR, 50.0, LabelParams(min_area_deg2=0.25))
    assert hits.dropped == {1: "below min_area_deg2", 2: "beyond tau"}


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 0.5), st.floats(2.0, 30.0), st.floats(-3.0, 3.0), st.floats(0.5, 6.0), st.floats(-0.1, 0.1),
       st.floats(-40.0, 40.0), st.floats(-30.0, 30.0), st.floats(0.0, 0.3))
def test_cast_cylinder_agrees_with_marching_along_the_beam(r, d, z0, length, tilt, az, el, grow_deg):
    """The closed-form entry range equals the first sample of a fine march that lies inside the
    (grown) solid cylinder, and a miss is a beam no sample of which lies inside."""
    foot = np.array([d, 0.0, z0])
    top = foot + np.array([tilt * length, 0.0, length])
    beam = np.array([np.cos(np.radians(el)) * np.cos(np.radians(az)), np.cos(np.radians(el)) * np.sin(np.radians(az)),
                     np.sin(np.radians(el))])
    grow = np.radians(grow_deg)
    t_hit = cast_cylinder(beam[None], foot, top, r, grow)[0]
    axis = (top - foot) / np.linalg.norm(top - foot)
    # the growth uses the closest approach to the axis line, as cast_cylinder documents
    w = -foot
    dp, wp = beam - (beam @ axis) * axis, w - (w @ axis) * axis
    t_close = max(-(dp @ wp) / max(dp @ dp, 1e-12), 0.0)
    R, m = r + grow * t_close, grow * t_close
    t = np.linspace(0.0, 60.0, 30001)  # 2 mm steps
    p = t[:, None] * beam - foot
    s = p @ axis
    radial = np.linalg.norm(p - s[:, None] * axis, axis=1)

    def inside(eps):  # the solid shrunk (eps < 0) or grown by eps metres
        return (radial <= R + eps) & (s >= -m - eps) & (s <= np.linalg.norm(top - foot) + m + eps)

    shrunk, expanded = inside(-0.005), inside(0.005)
    if shrunk.any():  # surely hit: the entry lies between the grown and the shrunk solid's entries
        assert t[np.argmax(expanded)] - 0.002 <= t_hit <= t[np.argmax(shrunk)] + 0.002
    elif not expanded.any():  # surely missed
        assert not np.isfinite(t_hit) or t_hit > 60.0


def test_point_labels_follow_the_margins():
    """A pole r = 0.15 and a light r = 0.2 side by side, a sign plate: points at known offsets."""
    rows = [_pole(1, 10.0, -3.0, r=0.15), _pole(2, 10.0, 3.0, r=0.2, h=4.0, label=labels.TRAFFIC_LIGHT),
            _sign(3, 12.0, 0.0, z=2.5, yaw=np.pi)]
    # pole: radial 0.15 + 0.06 (in, margin 7 cm) and + 0.08 (out), on the side facing the sensor
    pts_world = np.array([[10.0 - 0.21, -3.0, 2.0], [10.0 - 0.23, -3.0, 2.0],
                          [10.0 - 0.24, 3.0, 2.0], [10.0 - 0.26, 3.0, 2.0],  # light: margin 5 cm
                          [12.0 - 0.04, 0.0, 2.5], [12.0 - 0.06, 0.0, 2.5]])  # sign: 10 cm box
    out = _render(rows, xyz=se3.apply(se3.inverse(T_WL), pts_world))
    assert out.point_semantic.tolist() == [1, 0, 2, 0, 3, 0]
    assert out.point_instance.tolist() == [1, 0, 2, 0, 3, 0]


def test_a_pole_behind_the_car_is_split_across_the_seam():
    out = _render([_pole(4, -10.0, 0.0, r=0.3)])
    cols = np.flatnonzero((out.instance == 4).any(axis=0))
    assert 0 in cols and LIDAR.columns - 1 in cols
    assert len(cols) < 20  # a few columns on each side, not the whole turn


def test_elements_beyond_tau_are_not_rendered():
    out = _render([_pole(1, 40.0, 0.0), _pole(2, 60.0, 5.0)], range_m=50.0)
    assert (out.instance == 1).any() and not (out.instance == 2).any()
    assert _render([_pole(2, 60.0, 5.0)], range_m=70.0).instance.any()
    # tau is the horizontal distance of the element's centre: a pole whose foot is in range but
    # whose centre leans out of it is not drawn, one leaning in is
    leaning = dict(_pole(3, 49.0, 0.0, h=6.0), tilt_x=0.5)  # centre at x = 49 + 0.5 * 3 = 50.5
    assert not _render([leaning], range_m=50.0).instance.any()
    assert _render([dict(leaning, tilt_x=-0.5)], range_m=50.0).instance.any()


def test_within_range_is_the_horizontal_distance_from_the_sensor():
    points = np.array([[30.0, 40.0, 0.0], [30.0, 40.0, 20.0], [30.0, 40.1, 0.0], [0.0, 0.0, 80.0]])
    assert within_range(points, 50.0).tolist() == [True, True, False, True]


def test_an_empty_map_labels_every_pixel_and_point_background():
    from xdmap import artifacts
    xyz = np.array([[10.0, 0.0, -1.0], [5.0, 5.0, 0.0]])
    out = render_xdmap(xyz, T_WL, artifacts.MAP.empty(), LIDAR, 50.0, LabelParams())
    assert out.semantic.shape == (LIDAR.rows, LIDAR.columns) and not out.instance.any() and not out.semantic.any()
    assert out.point_semantic.tolist() == [labels.BACKGROUND] * 2 and out.point_instance.tolist() == [0, 0]


def test_point_labels_bucketed_by_column_equal_a_scan_of_every_point():
    """label_points takes each element's candidate points from the projection's column buckets
    (the seam included); every point of a labelling volume is found, as a test of all points
    against every volume finds it."""
    rows = [_pole(1, 10.0, -3.0), _pole(2, -12.0, 0.2, r=0.3), _sign(3, 12.0, 0.0, yaw=np.pi),
            _pole(4, 0.5, 8.0, r=0.2, h=4.0, label=labels.TRAFFIC_LIGHT)]
    rng = np.random.default_rng(11)
    table = pd.DataFrame(rows)
    centres = np.array([[10.0, -3.0, 2.0], [-12.0, 0.2, 2.0], [12.0, 0.0, 2.5], [0.5, 8.0, 2.0]])
    pts_world = np.concatenate([c + rng.normal(0.0, 0.25, (400, 3)) for c in centres])
    xyz = se3.apply(se3.inverse(T_WL), pts_world)
    out = _render(rows, xyz=xyz)
    params = LabelParams()
    best = np.full(len(xyz), np.inf)
    expected = np.zeros(len(xyz), np.uint32)
    for row in table.to_dict("records"):
        dist = volume_distance(row, pts_world, T_WL[:3, 3], params)
        better = dist < best
        best[better], expected[better] = dist[better], row["element"]
    assert (expected > 0).sum() > 300 and set(np.unique(expected)) == {0, 1, 2, 3, 4}
    assert np.array_equal(out.point_instance, expected)


def test_pixel_beams_point_at_the_return_each_pixel_holds():
    rng = np.random.default_rng(5)
    xyz = rng.normal(0.0, 15.0, (3000, 3))
    beams = pixel_beams(xyz, LIDAR)
    proj = project_points(xyz, LIDAR)
    held = proj.index.ravel() >= 0
    p = xyz[proj.index.ravel()[held]]
    assert np.array_equal(beams[held], p / np.linalg.norm(p, axis=1, keepdims=True))
    assert np.array_equal(beams[~held], LIDAR.directions().reshape(-1, 3)[~held])
    pix = rng.integers(0, LIDAR.rows * LIDAR.columns, 50)
    assert np.array_equal(PixelBeams(xyz, LIDAR)[pix], beams[pix])
