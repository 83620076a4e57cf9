"""Baselines B1 and B2: labels only inside the camera's view, ignore outside it."""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.detect.base import Detection, _row
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.baselines import render_baseline
from xdmap.render.range_image import project_points
from xdmap.sim.drive import camera_rotation

LIDAR = SphericalLidar.uniform(32, 15.0, -25.0, 720, 0.1, 100.0, 0.5)
CAMERA = PinholeCamera.from_hfov(400, 200, 100.0)
T_CAMERA_LIDAR = se3.inverse(se3.make(camera_rotation(0.0), [0.0, 0.0, 0.0]))  # camera at the LiDAR, looking +x


def _scene():
    """A pole (r 0.15) 10 m ahead, a wall 20 m ahead behind it, and a wall behind the car."""
    z = np.linspace(-1.0, 2.0, 40)
    a = np.linspace(-0.6, 0.6, 9)
    pole = np.array([[10.0 - 0.15 * np.cos(t), 0.15 * np.sin(t), h] for t in a for h in z])
    wall = np.array([[20.0, y, h] for y in np.linspace(-3, 3, 61) for h in z])
    behind = np.array([[-15.0, y, h] for y in np.linspace(-3, 3, 31) for h in z])
    xyz = np.vstack([pole, wall, behind])
    kind = np.r_[np.zeros(len(pole)), np.ones(len(wall)), np.full(len(behind), 2)]
    # the pole's mask in the camera, a pixel wider on each side (as a network draws it)
    uv, _ = CAMERA.project(se3.apply(T_CAMERA_LIDAR, pole))
    mask = np.zeros((CAMERA.height, CAMERA.width), bool)
    c0, c1 = int(np.floor(uv[:, 0].min())) - 1, int(np.ceil(uv[:, 0].max())) + 1
    r0, r1 = int(np.floor(uv[:, 1].min())), int(np.ceil(uv[:, 1].max()))
    mask[r0:r1 + 1, c0:c1 + 1] = True
    det = pd.DataFrame([_row(0, 0, Detection(labels.POLE, 0.9, mask))])
    return xyz, kind, det


def test_b2_labels_every_point_in_the_mask_and_ignores_outside_the_view():
    xyz, kind, det = _scene()
    proj = project_points(xyz, LIDAR)
    out = render_baseline("b2", xyz, proj.index, det, LIDAR, CAMERA, T_CAMERA_LIDAR)
    assert (out.point_semantic[kind == 0] == labels.POLE).mean() > 0.95
    assert (out.point_semantic[kind == 2] == labels.IGNORE).all()  # behind the car: outside the view
    wall_in_mask = (kind == 1) & (out.point_semantic == labels.POLE)
    assert wall_in_mask.any()  # depth preserving, shape blind: the wall behind the mask is labelled too
    assert set(np.unique(out.point_semantic[kind == 1])) <= {labels.BACKGROUND, labels.POLE}
    # the range image: ignore at the rear, pole pixels ahead
    assert (out.semantic[:, :10] == labels.IGNORE).all() and (out.semantic == labels.POLE).any()
    assert (out.instance[out.semantic == labels.POLE] == 1).all()


def test_b1_lifts_the_mask_to_one_depth_and_keeps_the_wall_out():
    xyz, kind, det = _scene()
    proj = project_points(xyz, LIDAR)
    out = render_baseline("b1", xyz, proj.index, det, LIDAR, CAMERA, T_CAMERA_LIDAR)
    assert (out.point_semantic[kind == 0] == labels.POLE).mean() > 0.9
    assert not (out.point_semantic[kind == 1] == labels.POLE).any()  # 10 m away from the lifted plane
    assert (out.point_semantic[kind == 2] == labels.IGNORE).all()
    assert (out.semantic == labels.POLE).sum() > 0


def test_no_detections_leaves_background_in_view_and_ignore_outside():
    xyz, kind, det = _scene()
    proj = project_points(xyz, LIDAR)
    out = render_baseline("b2", xyz, proj.index, det.iloc[:0], LIDAR, CAMERA, T_CAMERA_LIDAR)
    assert (out.point_semantic[kind < 2] == labels.BACKGROUND).all()
    assert set(np.unique(out.semantic)) == {labels.BACKGROUND, labels.IGNORE}
