"""XD-MAP label rendering: occlusion order, dilation, margins, the seam, the element range."""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.geometry import se3
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.xdmap_labels import LabelParams, render_xdmap, within_range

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


def test_dilation_adds_one_pixel_all_around():
    thin = _render([_sign(5, 15.0, 0.0)], dilate_px=0)
    grown = _render([_sign(5, 15.0, 0.0)], dilate_px=1)
    rows, cols = np.nonzero(thin.instance == 5)
    rows2, cols2 = np.nonzero(grown.instance == 5)
    assert (rows2.min(), rows2.max()) == (rows.min() - 1, rows.max() + 1)
    assert (cols2.min(), cols2.max()) == (cols.min() - 1, cols.max() + 1)
    box = (np.ptp(rows) + 3) * (np.ptp(cols) + 3)
    assert (grown.instance == 5).sum() == box  # a rectangle grows by exactly its one-pixel frame


def test_point_labels_follow_the_margins():
    """A pole r = 0.15 and a light r = 0.2 side by side, a sign plate: points at known offsets."""
    rows = [_pole(1, 10.0, -3.0, r=0.15), _pole(2, 10.0, 3.0, r=0.2, h=4.0, label=labels.TRAFFIC_LIGHT),
            _sign(3, 12.0, 0.0, z=2.5, yaw=np.pi)]
    # pole: radial 0.15 + 0.06 (in, margin 7 cm) and + 0.08 (out), on the side facing the sensor
    pts_world = np.array([[10.0 - 0.21, -3.0, 2.0], [10.0 - 0.23, -3.0, 2.0],
                          [10.0 - 0.24, 3.0, 2.0], [10.0 - 0.26, 3.0, 2.0],  # light: margin 5 cm
                          [12.0 - 0.04, 0.0, 2.5], [12.0 - 0.06, 0.0, 2.5]])  # sign: 10 cm box
    out = _render(rows, xyz=se3.apply(se3.inverse(T_WL), pts_world), dilate_px=1)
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
