"""The parametric map: parallax gate, association, primitive fits with known answers, quality,
reprojection, Table 1 and the PLY export."""

from __future__ import annotations

import logging

import numpy as np
import open3d as o3d
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import REPO
from tests.mapping_scenes import CAMERA, WallDrive, camera_pose, cylinder_evidence, plate_evidence
from xdmap import artifacts, labels
from xdmap.detect import masks
from xdmap.drive import RawDrive
from xdmap.mapping.associate import AssociationParams, associate
from xdmap.mapping.build import MapParams, Visibility, build_map, detection_rates
from xdmap.mapping.export import save_ply
from xdmap.mapping.facing import FacingParams, column_points, front_vote
from xdmap.geometry.primitives import plate_sdf
from xdmap.mapping.fit import (MIN_CYLINDER_HEIGHT_M, Evidence, Fit, FitParams, end_bounds, fit_cylinder,
                               ray_cylinder_sdf, ray_cylinder_sdf_many, ray_heights)
from xdmap.mapping.plate_fit import fit_sign
from xdmap.mapping.observations import GateParams, Observation, depth_gate, silhouette_edges
from xdmap.mapping.quality import map_quality, match, quality_table, summarise, table1
from xdmap.mapping.reproject import render_map
from xdmap.poses.table import load_poses


def test_edge_points_lie_half_a_pixel_outside_the_mask():
    mask = np.zeros((6, 8), bool)
    mask[2:4, 3:5] = True
    edges = masks.edge_points(mask)
    assert len(edges) == 8
    assert edges[:, 0].min() == 2.5 and edges[:, 0].max() == 4.5 and edges[:, 1].min() == 1.5 and edges[:, 1].max() == 3.5
    border = np.zeros((6, 8), bool)
    border[0:2, 0:2] = True  # in the image corner: only the two inner sides are silhouette
    assert len(masks.edge_points(border)) == 4 and len(masks.edge_points(border, drop_border=False)) == 8


def test_depth_gate_keeps_the_pole_in_front_of_the_wall():
    rng = np.random.default_rng(0)
    pole = rng.normal(10.0, 0.03, 10)
    wall = rng.normal(20.0, 0.05, 30)
    stray = np.array([4.0, 4.1])  # two points of something in front, too few to be the object
    keep = depth_gate(np.concatenate([stray, pole, wall]), GateParams())
    assert not keep[:2].any() and keep[2:12].all() and not keep[12:].any()
    assert depth_gate(np.zeros(0), GateParams()).shape == (0,)


def test_cylinder_fit_recovers_a_known_pole():
    ev, views = cylinder_evidence(r=0.1, z0=0.12, z1=5.0)
    fit = fit_cylinder(ev, FitParams())
    p = fit.params
    assert np.hypot(p["x"] - 12.0, p["y"] - 4.0) < 0.01
    assert p["radius"] == pytest.approx(0.1, abs=0.005)
    assert p["z_top"] == pytest.approx(5.0, abs=0.02) and p["z"] == pytest.approx(0.12, abs=0.02)
    assert fit.rms_rays_px < 1.0 and fit.sigma["radius"] < 0.01


def test_ray_cylinder_sdf_is_zero_on_grazing_rays_and_signed_elsewhere():
    """Rays from x = -10 along +x past an upright cylinder (r 0.2, foot 0 at the origin, top 1):
    grazing the side, grazing the top rim from above at a slant, missing by 0.1 m, through it."""
    p0, p1, r = np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.2
    rim = np.array([0.2, 0.0, 1.0])  # seen from above at (-10, 0, 3), the far top rim is the outline
    slant = (rim - [-10.0, 0.0, 3.0]) / np.linalg.norm(rim - [-10.0, 0.0, 3.0])
    origins = np.array([[-10.0, 0.2, 0.5], [-10.0, 0.0, 3.0], [-10.0, 0.3, 0.5], [-10.0, 0.0, 0.5]])
    rays = np.array([[1.0, 0.0, 0.0], slant, [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    sdf, t = ray_cylinder_sdf(origins, rays, p0, p1, r)
    assert sdf[:3] == pytest.approx([0.0, 0.0, 0.1], abs=1e-5) and sdf[3] == pytest.approx(-0.2, abs=1e-5)
    assert t[0] == pytest.approx(10.0, abs=1e-3) and t[1] == pytest.approx(np.linalg.norm(rim - origins[1]), abs=1e-3)


def test_one_search_for_several_cylinders_equals_a_call_for_each_bit_for_bit():
    """The Jacobian's steps share one golden-section search (ray_cylinder_sdf_many)."""
    ev = cylinder_evidence(r=0.18, z0=3.0, z1=3.9)[0]
    rng = np.random.default_rng(2)
    cylinders = [(np.array([12.0, 4.0, 3.0]) + rng.normal(0, 0.05, 3), np.array([12.0, 4.0, 3.9]) + rng.normal(0, 0.05, 3),
                  0.18 + 0.01 * k) for k in range(8)]
    together = ray_cylinder_sdf_many(ev.origins, ev.rays, cylinders)
    for (p0, p1, r), (sdf, t) in zip(cylinders, together):
        alone = ray_cylinder_sdf(ev.origins, ev.rays, p0, p1, r)
        assert np.array_equal(sdf, alone[0]) and np.array_equal(t, alone[1])
    assert ray_cylinder_sdf_many(ev.origins, ev.rays, []) == []


def test_cylinder_fit_places_a_traffic_light_s_ends_at_its_silhouette_rim():
    """A traffic light (r 0.18, 0.9 m tall, foot at 4.6 m) seen by cameras at 1.5 m from 12
    positions along the road: the outline rays that graze the rims of its caps give the foot and
    the top, with its LiDAR points and without them."""
    ev, _ = cylinder_evidence(r=0.18, z0=4.6, z1=5.5)
    for evidence in (ev, Evidence(ev.points[:0], ev.origins, ev.rays, ev.pixel_rad)):
        p = fit_cylinder(evidence, FitParams()).params
        assert p["z"] == pytest.approx(4.6, abs=0.02) and p["z_top"] == pytest.approx(5.5, abs=0.02)
        assert p["radius"] == pytest.approx(0.18, abs=0.01)


def test_a_top_above_the_image_does_not_pull_the_cylinder_down():
    """Near views cut a 9 m pole off at the image's top edge: those edges are not outline rays,
    and the side rays below them only ask for a cylinder at least that tall; the far views that
    show the top place it."""
    ev, mask_list = cylinder_evidence(r=0.1, z1=9.0)
    assert any(m[0].any() for m in mask_list)  # some views cut the pole at the image border
    p = fit_cylinder(ev, FitParams()).params
    assert p["z_top"] == pytest.approx(9.0, abs=0.02)


def test_ray_heights_are_where_rays_pass_the_axis_view_by_view():
    """From (10, 0, 1.5), a ray towards the axis at the origin rising 0.1 per metre passes it at
    2.5 m; one pointing away and one straight up meet it nowhere. A second camera's ray is
    another view."""
    up = np.array([-1.0, 0.0, 0.1]) / np.linalg.norm([-1.0, 0.0, 0.1])
    origins = np.array([[10.0, 0.0, 1.5], [10.0, 0.0, 1.5], [10.0, 0.0, 1.5], [0.0, 10.0, 1.5]])
    rays = np.array([up, -up, [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    z, view = ray_heights(Evidence(np.zeros((0, 3)), origins, rays, np.full(4, 1e-3)), np.zeros(2))
    assert z == pytest.approx([2.5, 1.5]) and view[0] != view[1]


def test_a_top_is_bounded_by_its_points_and_the_rays_of_top_views_views():
    """Five views whose rays reach 2, 3, 4, 5 and 6 m, points up to 2.5 m: with top_views 3 the
    top may go to 4 m + top_margin_m; with 1, to 6 m + the margin; points alone set it where
    their top is higher."""
    cams = np.array([[10.0, 0.0, 1.5], [0.0, 10.0, 1.5], [-10.0, 0.0, 1.5], [0.0, -10.0, 1.5], [7.0, 7.0, 1.5]])
    targets = np.c_[np.zeros((5, 2)), [2.0, 3.0, 4.0, 5.0, 6.0]]
    rays = (targets - cams) / np.linalg.norm(targets - cams, axis=1, keepdims=True)
    theta0 = np.array([0.0, 0.0, 0.0, 0.1, 2.5, 0.0, 0.0])
    ev = Evidence(np.array([[0.05, 0.0, 2.5]]), cams, rays, np.full(5, 1e-3))
    assert end_bounds(ev, theta0, FitParams(top_views=3))[1] == pytest.approx(4.0 + 0.25)
    assert end_bounds(ev, theta0, FitParams(top_views=1))[1] == pytest.approx(6.0 + 0.25)
    high = Evidence(np.array([[0.05, 0.0, 7.0]]), cams, rays, np.full(5, 1e-3))
    assert end_bounds(high, theta0, FitParams(top_views=3))[1] == pytest.approx(7.0 + 0.25)


def test_a_foot_is_bounded_by_its_points_and_the_rays_of_foot_views_views():
    """The mirror of the top's bound: five views whose rays reach down to 2, 3, 4, 5 and 6 m,
    points down to 6.5 m: with foot_views 3 the foot may sink to 4 m - foot_margin_m; with 1, to
    2 m - the margin; points alone set it where they reach lower."""
    cams = np.array([[10.0, 0.0, 1.5], [0.0, 10.0, 1.5], [-10.0, 0.0, 1.5], [0.0, -10.0, 1.5], [7.0, 7.0, 1.5]])
    targets = np.c_[np.zeros((5, 2)), [2.0, 3.0, 4.0, 5.0, 6.0]]
    rays = (targets - cams) / np.linalg.norm(targets - cams, axis=1, keepdims=True)
    theta0 = np.array([0.0, 0.0, 6.5, 0.1, 7.0, 0.0, 0.0])
    ev = Evidence(np.array([[0.05, 0.0, 6.5]]), cams, rays, np.full(5, 1e-3))
    assert end_bounds(ev, theta0, FitParams(foot_views=3))[0] == pytest.approx(4.0 - 0.25)
    assert end_bounds(ev, theta0, FitParams(foot_views=1))[0] == pytest.approx(2.0 - 0.25)
    low = Evidence(np.array([[0.05, 0.0, 1.0]]), cams, rays, np.full(5, 1e-3))
    assert end_bounds(low, theta0, FitParams(foot_views=3))[0] == pytest.approx(1.0 - 0.25)


def test_a_hanging_light_is_not_pulled_down_by_one_stray_view():
    """The evidence of a traffic light on a mast arm in the default run (seq2's local frame, 35
    detections, 81 points 5.1-6.0 m up, 1520 outline rays; tests/data/light_stray_view.npz). The
    truth light is 0.93 m tall, 5.32-6.25 m up in the world: 5.13-6.06 m in that frame, whose
    height offset (-0.19 m) is the median over seq2's sign plates. One view's 28 rays pass its axis
    1.3 m up: bounded by every view the light reached down to 1.3 m (4.8 m long), bounded by
    foot_views (3) views it ends within 0.05 m of the truth at both ends."""
    a = np.load(REPO / "tests" / "data" / "light_stray_view.npz")
    ev = Evidence(a["points"], np.repeat(a["origins"], a["counts"], axis=0), a["rays"],
                  np.repeat(a["pixel_rad"], a["counts"]))
    one_view = fit_cylinder(ev, FitParams(foot_views=1)).params
    assert one_view["z"] < 1.5
    p = fit_cylinder(ev, FitParams()).params
    assert p["z"] == pytest.approx(5.13, abs=0.05) and p["z_top"] == pytest.approx(6.06, abs=0.05)


def test_a_post_whose_top_is_hidden_behind_its_sign_stays_within_its_evidence():
    """The evidence of one sign's post in the default run (seq2, 36 detections, 210 points up to
    2.09 m, 3180 outline rays; tests/data/post_behind_sign.npz): its top edge touches the plate's
    mask, so no rim ray bounds it, and side rays only ask the top to reach them. Its top went to
    574 m; the post is 2.55 m tall. Two far detections (2 points each) put rays 4.8 and 5.3 m up
    at its axis: bounded by every view it would end at 5.27 m, bounded by top_views (3) views
    it ends below 3 m."""
    a = np.load(REPO / "tests" / "data" / "post_behind_sign.npz")
    ev = Evidence(a["points"], np.repeat(a["origins"], a["counts"], axis=0), a["rays"],
                  np.repeat(a["pixel_rad"], a["counts"]))
    one_view = fit_cylinder(ev, FitParams(top_views=1)).params
    assert 5.0 < one_view["z_top"] < 5.6
    p = fit_cylinder(ev, FitParams()).params
    assert 2.0 < p["z_top"] < 3.0 and p["z"] == pytest.approx(-0.08, abs=0.05)


def test_a_cylinder_fit_shorter_than_the_minimum_is_rejected_as_degenerate():
    """The evidence of a default-run candidate pole (seq2: 17 points 5.6-5.9 m up, 606 rays;
    tests/data/degenerate_pole.npz) fits a 0.5 m-radius cylinder whose foot ends above its top:
    not an object. The map rejects it, naming the height."""
    from xdmap.mapping.build import MapParams, _fit_element

    a = np.load(REPO / "tests" / "data" / "degenerate_pole.npz")
    ev = Evidence(a["points"], a["origins"], a["rays"], a["pixel_rad"])
    fit = fit_cylinder(ev, FitParams())
    assert fit.params["z_top"] - fit.params["z"] < MIN_CYLINDER_HEIGHT_M
    members = [Observation(k, k, labels.POLE, np.zeros((0, 3)), np.zeros(3), np.zeros((0, 3)), np.array([1.0, 0, 0]),
                           1e-3, 0) for k in range(3)]
    found, _, reason = _fit_element(members, ev, MapParams())
    assert found is None and reason.startswith("degenerate cylinder: height ")


def test_cylinder_fit_survives_parallax_contamination_and_a_partial_view():
    """Only the bottom third carries LiDAR points, and 40 points of a wall 6 m behind leaked in:
    the top comes from the outline rays, the wall is trimmed."""
    ev, _ = cylinder_evidence(r=0.15, z1=6.0, visible_fraction=0.33, seed=3)
    rng = np.random.default_rng(1)
    wall = np.c_[np.full(40, 18.0) + rng.normal(0, 0.02, 40), rng.uniform(3.8, 4.2, 40), rng.uniform(0.2, 2.0, 40)]
    ev = Evidence(np.vstack([ev.points, wall]), ev.origins, ev.rays, ev.pixel_rad)
    p = fit_cylinder(ev, FitParams()).params
    assert np.hypot(p["x"] - 12.0, p["y"] - 4.0) < 0.03
    assert p["radius"] == pytest.approx(0.15, abs=0.02)
    assert p["z_top"] == pytest.approx(6.0, abs=0.15)


@pytest.mark.parametrize("shape, w, h", [("rectangle", 0.9, 0.6), ("circle", 0.7, 0.7), ("triangle", 1.0, 0.87)])
def test_sign_fit_recovers_shape_size_and_facing(shape, w, h):
    ev, _ = plate_evidence(shape, w=w, h=h, yaw=np.pi + 0.1, seed=2)
    fit, costs = fit_sign(ev, FitParams())
    assert fit.shape == shape and min(costs, key=costs.get) == shape
    p = fit.params
    assert np.linalg.norm([p["x"] - 15.0, p["y"] - 4.0, p["z"] - 2.6]) < 0.02
    assert p["width"] == pytest.approx(w, abs=0.03) and p["height"] == pytest.approx(h, abs=0.03)
    facing_error = (p["yaw"] - (np.pi + 0.1) + np.pi / 2) % np.pi - np.pi / 2  # the plane, mod pi
    assert abs(np.degrees(facing_error)) < 1.0


@pytest.mark.parametrize("shape, w, h", [("rectangle", 0.9, 0.6), ("circle", 0.7, 0.7), ("triangle", 1.0, 0.87)])
def test_a_ray_only_plate_fit_recovers_each_shape(shape, w, h):
    """No LiDAR points: the outline rays of 10 views place, size and shape the plate."""
    ev, _ = plate_evidence(shape, w=w, h=h, yaw=np.pi + 0.1, seed=2)
    fit, costs = fit_sign(Evidence(ev.points[:0], ev.origins, ev.rays, ev.pixel_rad), FitParams())
    assert fit.shape == shape and min(costs, key=costs.get) == shape
    p = fit.params
    assert np.linalg.norm([p["x"] - 15.0, p["y"] - 4.0, p["z"] - 2.6]) < 0.03
    assert p["width"] == pytest.approx(w, abs=0.03) and p["height"] == pytest.approx(h, abs=0.03)
    facing_error = (p["yaw"] - (np.pi + 0.1) + np.pi / 2) % np.pi - np.pi / 2
    assert abs(np.degrees(facing_error)) < 3.0
    assert all(np.isfinite(v) and v < 0.02 for k, v in fit.sigma.items() if k != "yaw")


def test_a_ray_only_pole_fit_recovers_the_pole_and_states_its_uncertainty():
    """A thin pole (r 0.05, 0.12-4 m) with no LiDAR points, seen by 12 views along the road."""
    ev, _ = cylinder_evidence(r=0.05, z0=0.12, z1=4.0)
    fit = fit_cylinder(Evidence(ev.points[:0], ev.origins, ev.rays, ev.pixel_rad), FitParams())
    p = fit.params
    assert np.hypot(p["x"] - 12.0, p["y"] - 4.0) < 0.03 and p["radius"] == pytest.approx(0.05, abs=0.01)
    assert p["z"] == pytest.approx(0.12, abs=0.03) and p["z_top"] == pytest.approx(4.0, abs=0.03)
    sigma = fit.sigma
    assert all(np.isfinite(sigma[k]) and 0 < sigma[k] < 0.05 for k in ("x", "y", "z", "radius", "z_top"))


def test_ray_only_elements_are_mapped_when_determined_and_rejected_with_a_reason_when_not():
    """Through build_map's element step: a point-less pole seen with parallax is fitted; seen
    from one spot (all views from the same line of sight) it is rejected as not determined."""
    from xdmap.mapping.build import _fit_element

    ev, _ = cylinder_evidence(r=0.05, z0=0.12, z1=4.0)
    views = np.unique(ev.origins, axis=0)
    members = [Observation(k, k, labels.POLE, np.zeros((0, 3)), o, np.zeros((0, 3)), np.array([1.0, 0, 0]), 1 / 403, 0)
               for k, o in enumerate(views)]
    ev = Evidence(ev.points[:0], ev.origins, ev.rays, ev.pixel_rad)
    fit, _, reason = _fit_element(members, ev, MapParams())
    assert reason == "" and fit.shape == "cylinder"
    one = np.all(ev.origins == views[0], axis=1)
    still = Evidence(ev.points, np.repeat(views[[0]], 2 * one.sum(), axis=0), np.tile(ev.rays[one], (2, 1)),
                     np.tile(ev.pixel_rad[one], 2))
    fit, _, reason = _fit_element(members[:2], still, MapParams())
    assert fit is None and reason.startswith("ray-only (0 points): views 0.0 deg apart")


def _pole_fit(centre: np.ndarray) -> Fit:
    params = {"x": centre[0], "y": centre[1], "z": centre[2] - 2.0, "radius": 0.1, "z_top": centre[2] + 2.0,
              "tilt_x": 0.0, "tilt_y": 0.0}
    return Fit("cylinder", params, {k: 0.01 for k in params}, 0.01, 0.5, 1.0, True)


def test_an_element_behind_a_wall_is_not_missed_where_the_wall_hides_it():
    """A pole detected from frames 0-6 and hidden by a wall in frames 7-11: the scans say the
    wall is in the way, so those frames are no chance to see it."""
    drive = WallDrive()
    visibility = Visibility(drive, drive.track)
    centre = WallDrive.POLE_CENTRE
    occluded = np.concatenate([visibility.occluded(f, centre[None], np.array([0.1])) for f in range(12)])
    assert not occluded[:7].any() and occluded[7:].all()
    members = [Observation(f, f, labels.POLE, np.zeros((0, 3)), drive.camera_centre(f), np.zeros((0, 3)),
                           np.array([1.0, 0, 0]), 1 / 403, 0) for f in range(7)]
    reach = np.percentile([np.linalg.norm(centre - o.origin) for o in members], 75)
    assert np.flatnonzero(visibility.seen_from(centre, reach)).tolist() == list(range(2, 12))  # in view and range
    # of those 10 frames, 7-11 are hidden: 5 chances (frames 2-6), all taken
    assert detection_rates([_pole_fit(centre)], [members], visibility) == [(7, 5)]
    # detected in frames 0-2 only (in range from frame 1 on): the clear frames 3-6 are misses
    assert detection_rates([_pole_fit(centre)], [members[:3]], visibility) == [(3, 6)]


def test_outline_points_next_to_another_mask_are_not_silhouette():
    """A plate with a post in front of it (another detection) cutting a strip out of its mask:
    the edges along the post are the post's silhouette, not the plate's."""
    plate = np.zeros((40, 60), bool)
    plate[10:30, 10:50] = True
    post = np.zeros_like(plate)
    post[5:40, 28:32] = True
    plate &= ~post
    count = plate.astype(np.int32) + post  # the frame's masks covering each pixel
    edges = silhouette_edges(plate, count, 2)
    assert len(edges) and not ((edges[:, 0] > 25.5) & (edges[:, 0] < 33.5)).any()  # post cols 28-31, +- 2 px
    assert len(silhouette_edges(plate, plate.astype(np.int32), 2)) == len(masks.edge_points(plate))


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["rectangle", "circle", "triangle"]), st.floats(0.3, 1.5), st.floats(0.3, 1.5),
       st.floats(-1, 1), st.floats(-1, 1))
def test_plate_sdf_is_negative_inside_and_zero_on_the_outline(shape, w, h, u, v):
    h = w if shape == "circle" else h
    d = plate_sdf(shape, np.array([u]), np.array([v]), w, h)[0]
    inside = {"rectangle": abs(u) < w / 2 and abs(v) < h / 2, "circle": np.hypot(u, v) < w / 2,
              "triangle": v > -h / 2 and abs(u) < (w / 2) * (h / 2 - v) / h}[shape]
    assert (d < 0) == inside or abs(d) < 1e-9
    # scaling the point onto the boundary along a ray from the centre gives zero distance
    corners = {"rectangle": (w / 2, h / 2), "circle": (w / 2 * np.cos(0.3), w / 2 * np.sin(0.3)),
               "triangle": (0.0, h / 2)}[shape]
    assert abs(plate_sdf(shape, np.array([corners[0]]), np.array([corners[1]]), w, h)[0]) < 1e-9


def _obs(detection, frame, label, centre, n=10, rng=None, origin=(0.0, 0.0, 1.5)):
    rng = rng or np.random.default_rng(detection)
    points = np.asarray(centre) + rng.normal(0, 0.03, (n, 3)) * [1, 1, 10] if n else np.zeros((0, 3))
    origin = np.asarray(origin, float)
    ray = np.asarray(centre, float) - origin
    return Observation(detection, frame, label, points, origin, np.zeros((0, 3)), ray / np.linalg.norm(ray),
                       1 / 400, n)


def test_association_groups_views_merges_fragments_and_drops_one_offs():
    obs = [_obs(i, i, labels.POLE, (10.0, 3.0, 2.0)) for i in range(5)]  # pole A, 5 views
    obs += [_obs(10 + i, i, labels.POLE, (13.0, 3.0, 2.0)) for i in range(4)]  # pole B, 3 m away
    obs += [_obs(20, 2, labels.POLE, (10.3, 3.0, 2.0))]  # a fragment of A, 0.3 m off
    obs += [_obs(30, 3, labels.TRAFFIC_SIGN, (10.0, 3.0, 2.5))]  # a sign at A: another class, one-off
    obs += [_obs(40, 9, labels.POLE, (13.0, 3.0, 2.0), n=0, origin=(0.0, 3.2, 1.5))]  # B seen without points
    groups, rejected = associate(obs, AssociationParams(gate_m=0.8, merge_m=0.4, min_observations=3))
    as_ids = sorted(sorted(obs[i].detection for i in g) for g in groups)
    assert as_ids == [[0, 1, 2, 3, 4, 20], [10, 11, 12, 13, 40]]
    assert [[obs[i].detection for i in g] for g in rejected] == [[30]]


def test_empty_detections_give_an_empty_map_and_a_warning(ci_drive, caplog):
    drive = RawDrive.open(ci_drive)
    with caplog.at_level(logging.WARNING):
        table, rejected = build_map(drive, artifacts.DETECTIONS.empty(), None, MapParams())
    assert len(table) == 0 and list(table.columns) == artifacts.MAP.names and len(rejected) == 0
    assert "no detections; the map is empty" in caplog.text


def test_render_map_draws_a_sign_straight_ahead_where_it_projects():
    origin, R = camera_pose(0.0, 0.0, 0.0)
    T_wc = np.eye(4)
    T_wc[:3, :3], T_wc[:3, 3] = R, origin
    sign = pd.DataFrame([{"element": 7, "class": 3, "shape": "rectangle", "x": 10.0, "y": 0.0, "z": 1.5,
                          "yaw": np.pi, "width": 1.0, "height": 0.8, "radius": np.nan, "tilt_x": np.nan,
                          "tilt_y": np.nan}])
    ids = render_map(sign, CAMERA, T_wc, 60.0)
    f = CAMERA.K[0, 0]
    rows, cols = np.nonzero(ids == 7)
    assert np.ptp(cols) + 1 == pytest.approx(f * 1.0 / 10.0, abs=2) and np.ptp(rows) + 1 == pytest.approx(f * 0.08, abs=2)
    assert abs(cols.mean() - CAMERA.K[0, 2]) < 1 and abs(rows.mean() - CAMERA.K[1, 2]) < 1
    assert not render_map(sign.assign(x=-10.0), CAMERA, T_wc, 60.0).any()  # behind the camera


def test_quality_summary_and_table1_known_counts():
    truth = pd.DataFrame({"truth_instance": [1, 2, 3], "label": [1, 1, 3], "shape": ["cylinder", "cylinder", "circle"],
                          "x": [0.0, 5.0, 9.0], "y": [0.0, 0.0, 0.0], "z": [0.0, 0.0, 2.0]})
    elements = pd.DataFrame({"element": [1, 2, 3], "class": [1, 1, 3], "x": [0.1, 20.0, 9.0], "y": [0.0, 0.0, 0.3],
                             "z": [0.0, 0.0, 2.0]})
    pairs = match(elements, truth, 0.5)
    assert sorted((i, j) for i, j, _ in pairs) == [(0, 0), (2, 2)]
    counts = pd.DataFrame([{"class": "pole", "frame": "local", "truth": 2, "elements": 2, "matched": 1, "matched_any": 1,
                            "sequence": "a"}])
    errors = pd.DataFrame([{"element": 1, "truth_instance": 1, "class": 1, "position_m": 0.1, "radius_m": 0.01,
                            "height_m": 0.2, "width_m": np.nan, "plate_height_m": np.nan, "facing_deg": np.nan,
                            "shape_ok": np.nan, "frame": "local", "sequence": "a"}])
    row = summarise(counts, errors).iloc[0]
    assert (row["recall"], row["precision"], row["median_position_m"]) == (0.5, 0.5, 0.1)
    assert np.isnan(row["facing_within_10deg"])  # no plates: no facing
    assert list(quality_table({"a": counts}, {"a": errors})["sequence"]) == ["a", "all"]
    signs = errors.iloc[[0, 0, 0, 0]].assign(**{"class": 3, "facing_deg": [2.0, 9.9, 179.0, 30.0], "shape_ok": 1.0})
    sign_counts = counts.assign(**{"class": "traffic_sign", "truth": 4, "elements": 4, "matched": 4, "matched_any": 4})
    row = summarise(sign_counts, signs).iloc[0]
    assert row["median_facing_deg"] == pytest.approx(19.95) and row["facing_within_10deg"] == 0.5
    poses = pd.DataFrame({"x": [0.0, 3.0, 3.0], "y": [0.0, 4.0, 4.0]})
    split = pd.DataFrame({"sequence": "a", "split": ["train", "test", "test"], "evaluate": [False, True, False]})
    # a city map's view: the fifth element (a sign) is the city's, never detected by this sequence
    maps = {"a": pd.DataFrame({"class": [1, 1, 2, 3, 3], "detections": [[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12], []]})}
    t1 = table1({"a": poses}, {"a": split}, maps)
    assert t1.iloc[0][["length_km", "f_train", "f_eval", "n_TS", "n_TL", "n_P"]].tolist() == [0.005, 1, 1, 1, 1, 2]
    assert t1.iloc[-1]["sequence"] == "Total"


def _post_points(offset_m: float, radius_m: float, sensor_side: float, n: int = 9) -> np.ndarray:
    """Points [n,3] on the half of a vertical post surface that faces a sensor on the plate's
    sensor_side (+1: the normal's side), the post's axis offset_m along the normal, below a
    plate of height 1 m centred at the origin facing +x (across = +y)."""
    a = np.linspace(-0.8, 0.8, n) * np.pi / 2
    depth = offset_m + sensor_side * radius_m * np.cos(a)
    return np.stack([depth, radius_m * np.sin(a), np.linspace(-0.7, -1.5, n)], axis=1)


@pytest.mark.parametrize("post_side", [-1.0, 1.0])
@pytest.mark.parametrize("sensor_side", [-1.0, 1.0])
@pytest.mark.parametrize("radius", [0.04, 0.06])
def test_the_post_under_a_sign_tells_its_front_from_either_side(post_side, sensor_side, radius):
    """A plate facing +x whose post stands on post_side (the front is the other side): every
    sensor position finds the front, seeing the post behind the plate or in front of it."""
    sign = pd.Series({"x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0, "height": 1.0})
    params = FacingParams()
    post = _post_points(post_side * (0.02 + radius), radius, sensor_side)
    clutter = np.array([[0.0, 0.0, -0.4], [0.5, 0.0, -1.0], [0.0, 0.9, -1.0], [0.0, 0.0, -3.0]])  # plate, off-column
    depth = column_points(np.vstack([post, clutter]), sign, params)
    assert len(depth) == len(post)
    assert front_vote(depth, sensor_side, params) == -post_side


def test_map_of_a_simulated_drive_exports_a_ply(ci_drive, ci_config, tmp_path):
    from xdmap.detect.base import detect_drive
    from xdmap.detect.factory import make_detector
    from xdmap.poses.estimate import PoseParams, estimate_poses

    drive = RawDrive.open(ci_drive)
    detections = detect_drive(make_detector(ci_config["detector"], drive, ci_config["seed"]), drive)
    poses = estimate_poses(drive, PoseParams())
    artifacts.POSES.save(tmp_path / "poses.parquet", poses, sequence="ci_a")
    track = load_poses(tmp_path / "poses.parquet").track
    table, rejected = build_map(drive, detections, track, MapParams.from_config(ci_config["mapping"]))
    assert len(table) >= 3 and set(table["class"]) <= set(labels.OBJECT_CLASSES)
    assert (table["n_detections"] >= 3).all() and len(rejected) > 0 and rejected["reason"].str.len().min() > 0
    used = [d for ds in table["detections"] for d in ds]
    assert len(used) == len(set(used))  # a detection belongs to one element
    save_ply(tmp_path / "map.ply", table)
    mesh = o3d.io.read_triangle_mesh(str(tmp_path / "map.ply"))
    assert len(mesh.triangles) > 10 * len(table)
    # scoring: the fitted map finds true objects, and its signs face the way they do; an empty
    # map scores zero recall and still runs
    counts, errors = map_quality(drive, table, detections, poses)
    local = summarise(counts, errors).query("frame == 'local'")
    assert local["matched"].sum() >= 3 and errors.query("frame == 'local'")["position_m"].max() < 0.5
    signs = errors.query("frame == 'local' and `class` == 3")
    assert len(signs) >= 2 and (signs["facing_deg"] < 10).all()
    assert set(table.loc[table["class"] == 3, "facing"]) <= {"post_points", "post", "cameras"}
    assert (table.loc[table["class"] != 3, "facing"] == "").all()
    empty, _ = build_map(drive, detections.iloc[:0], track, MapParams())
    counts, errors = map_quality(drive, empty, detections.iloc[:0], poses)
    assert counts["matched"].sum() == 0 and len(errors) == 0
    save_ply(tmp_path / "empty.ply", empty)
    assert len(o3d.io.read_triangle_mesh(str(tmp_path / "empty.ply")).vertices) == 0


def test_a_pole_detection_given_the_light_class_is_left_out_of_the_light():
    """Six detections of a light hanging at 2.7-3.6 m agree on its height band; a detection of
    its pole that the detector called a light (points from the ground up) falls outside it."""
    from xdmap.mapping.build import off_height_members

    rng = np.random.default_rng(3)

    def obs(k, z0, z1):
        pts = np.c_[rng.normal(10.0, 0.05, 40), rng.normal(0.0, 0.05, 40), rng.uniform(z0, z1, 40)]
        return Observation(detection=k, frame=k, label=labels.TRAFFIC_LIGHT, points=pts, origin=np.zeros(3),
                           edge_rays=np.zeros((0, 3)), centre_ray=np.array([1.0, 0.0, 0.0]), pixel_rad=0.001,
                           n_candidates=40)

    light = [obs(k, 2.7 + 0.05 * (k % 3), 3.6 - 0.05 * (k % 2)) for k in range(6)]
    members = light[:3] + [obs(6, 0.12, 3.6)] + light[3:]
    assert off_height_members(members).tolist() == [False, False, False, True, False, False, False]
    assert not off_height_members(members[:2] + [members[3]]).any()  # three members: too few votes to judge
    assert not off_height_members(light).any()


# ------------------------------------------------------------------------------------- city map

def _seq_map(xy: list[tuple[float, float]], cls: list[int] | None = None, n: int = 5) -> pd.DataFrame:
    rows = [{c: np.nan for c in artifacts.MAP.names} | {
        "element": k + 1, "class": (cls or [labels.POLE] * len(xy))[k], "shape": "cylinder", "x": x, "y": y, "z": 0.0,
        "radius": 0.1, "height": 3.0, "n_detections": n, "n_views": n, "n_visible": n, "n_points": 50, "n_rays": 10,
        "facing": "", "detections": [100 * (k + 1) + d for d in range(n)]} for k, (x, y) in enumerate(xy)]
    return artifacts.MAP.conform(pd.DataFrame(rows, columns=artifacts.MAP.names))


def test_the_city_map_fuses_copies_and_lends_each_sequence_what_only_others_mapped():
    """Two sequences map six shared poles, b's frame 0.4 m east of a's; b alone maps a seventh, and
    an eighth that a mapped 1.3 m off (0.9 m once b's frame is shifted onto a's: fused): a's view
    gets the seventh moved 0.4 m west, b's view nothing."""
    from xdmap.mapping.city import CityParams, fuse, sequence_view

    shared = [(10.0 * k, 5.0) for k in range(6)]
    a = _seq_map(shared + [(30.0, -7.3)])
    b = _seq_map([(x + 0.4, y) for x, y in shared] + [(25.4, -5.0), (30.4 + 0.9, -7.3)], n=7)
    city = fuse({"a": a, "b": b}, CityParams())
    assert len(city) == 15 and city["object"].nunique() == 8  # 7 shared, b's seventh
    assert set(city["sequence"]) == {"a", "b"}
    view = sequence_view(city, "a", CityParams())
    own = city[city["sequence"] == "a"]
    assert set(own["object"]) <= set(view["element"]) and view["element"].is_unique
    lent = view[[len(d) == 0 for d in view["detections"]]]
    assert len(lent) == 1 and lent["x"].iloc[0] == pytest.approx(25.0) and lent["y"].iloc[0] == pytest.approx(-5.0)
    kept = view.set_index("element").loc[own["object"]]
    assert [list(d) for d in kept["detections"]] == [list(d) for d in own["detections"]]  # own fits untouched
    view_b = sequence_view(city, "b", CityParams())
    assert len(view_b) == 8 and all(len(d) > 0 for d in view_b["detections"])


def test_two_frames_further_apart_than_fuse_m_are_shifted_before_matching():
    """b's frame lies 1.6 m east and 0.3 m north of a's, beyond fuse_m: matched as they are, no pole
    would be shared; shifted by the median offset of the mutual nearest pairs within shift_m, all
    six are, and the shift is the frames' offset."""
    from xdmap.mapping.city import CityParams, _key_points, frame_shift, fuse

    xy = [(10.0 * k, 5.0 + 0.1 * k) for k in range(6)]
    a, b = _seq_map(xy), _seq_map([(x + 1.6, y + 0.3) for x, y in xy])
    shift, n = frame_shift(_key_points(a), a["class"].to_numpy(), _key_points(b), b["class"].to_numpy())
    assert n == 6 and shift == pytest.approx([-1.6, -0.3, 0.0])
    assert fuse({"a": a, "b": b}, CityParams())["object"].nunique() == 6
    assert fuse({"a": a, "b": b}, CityParams(shift_m=1.0))["object"].nunique() == 12  # no pair to shift by


def test_the_city_map_never_joins_two_elements_of_one_sequence():
    from xdmap.mapping.city import CityParams, fuse

    a = _seq_map([(0.0, 0.0), (0.9, 0.0)])
    b = _seq_map([(0.45, 0.0)])
    city = fuse({"a": a, "b": b}, CityParams(fuse_m=1.0))
    objects = city.groupby("object")["sequence"].apply(list)
    assert all(len(s) == len(set(s)) for s in objects) and city["object"].nunique() == 2


def test_an_empty_city_map_stops_the_run_unless_the_config_accepts_it(ci_drive, caplog):
    """Sequences that map nothing give a city map without elements: every XD-MAP label would be
    background, so it is an error naming the key, or, with mapping.allow_empty, a logged choice."""
    from xdmap.mapping.city import Source, city_map
    from xdmap.mapping.empty import EmptyMapError

    drive = RawDrive.open(ci_drive)
    sources = [Source(drive, artifacts.DETECTIONS.empty(), None)]
    with pytest.raises(EmptyMapError, match=r"city map of sequences ci_a: the map has no element.*set "
                                            r"mapping.allow_empty: true"):
        city_map(sources, MapParams())
    with caplog.at_level(logging.WARNING):
        table, _ = city_map(sources, MapParams(allow_empty=True))
    assert len(table) == 0 and "ci_a: the map has no element (mapping.allow_empty)" in caplog.text


@pytest.mark.parametrize("detected, visible, chance", [
    (3, 9, 0.00836), (3, 10, 0.01150), (2, 10, 0.08614), (10, 50, 1.586e-4), (7, 5, 7.8125e-10), (0, 12, 1.0)])
def test_the_look_alike_chance_is_the_binomial_tail_of_the_detections(detected, visible, chance):
    """P(X >= k) for X ~ Binomial(n, 0.05) (n <= 10 worked by hand): (3, 9) keeps at alpha 0.01, (3, 10) not,
    so three detections need at most 9 frames that could see the element, while a fixed 20 % rate
    would keep them in up to 15; and 10 of 50 (20 %) is far beyond chance. More detections than
    frames that could see (occlusion judged wrong) count as seen in every one."""
    from xdmap.mapping.lookalike import chance as tail

    assert tail([detected], [visible], 0.05)[0] == pytest.approx(chance, rel=2e-3)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 80), st.floats(0.01, 0.3))
def test_the_look_alike_chance_falls_with_detections_and_rises_with_frames(k, n, rate):
    from xdmap.mapping.lookalike import chance

    def look_alike_chance(k, n, rate):
        return float(chance([k], [n], rate)[0])

    assert look_alike_chance(k + 1, n, rate) <= look_alike_chance(k, n, rate) + 1e-12
    assert look_alike_chance(k, n + 1, rate) >= look_alike_chance(k, n, rate) - 1e-12


def test_the_look_alike_test_is_a_rate_or_the_binomial_tail():
    from xdmap.mapping.build import looks_alike

    rate, binomial = MapParams(look_alike_test="rate"), MapParams(look_alike_test="binomial", look_alike_alpha=0.01)
    assert looks_alike(3, 15, rate, 0.05) == "" and looks_alike(3, 16, rate, 0.05) == "rate < 0.2"
    assert looks_alike(3, 9, binomial, 0.05) == "" and looks_alike(3, 10, binomial, 0.05).startswith(
        "a look-alike would be, at rate 0.05, with chance 0.0115 > 0.01")
    assert looks_alike(10, 60, rate, 0.05) and not looks_alike(10, 60, binomial, 0.05)  # 17 %: rare for a look-alike
    assert looks_alike(10, 60, binomial, 0.1)  # at a rate of 10 %, 10 of 60 is not rare


def test_the_estimated_test_takes_the_rate_of_the_candidates_or_falls_back_with_a_warning(caplog):
    from xdmap.mapping.build import look_alike_rate

    rng = np.random.default_rng(1)
    n = rng.integers(10, 60, 90)
    k = rng.binomial(n, np.r_[np.full(30, 0.12), rng.uniform(0.5, 1.0, 60)])
    rates = list(zip(k.tolist(), n.tolist()))
    assert look_alike_rate(rates, MapParams(look_alike_test="binomial"), "s") == 0.05
    assert MapParams().look_alike_test == "estimated"
    with caplog.at_level(logging.INFO):
        got = look_alike_rate(rates, MapParams(look_alike_test="estimated"), "s")
    assert got == pytest.approx(0.12, abs=0.025) and "s: look-alike rate" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert look_alike_rate(rates[:4], MapParams(look_alike_test="estimated"), "s") == 0.05
    assert "s: no look-alike rate estimated (estimate_rate: 4 candidates" in caplog.text
