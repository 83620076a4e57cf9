"""The frame browser's library (xdmap.browser.build) with known answers; the page itself is tested
in a real browser on the ci run (tests/test_workflow.py)."""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pandas as pd
import pytest

from xdmap import labels
from xdmap.browser.build import (NO_VALUE, FrameLayers, choose_frames, edge_tile, frame_blob, frame_iou, label_tile,
                                 path_points, scalar_tile)
from xdmap.config import ConfigError, validate_config
from tests.test_config import _raw


def _split(frames, evaluated):
    return pd.DataFrame({"frame": frames, "evaluate": [f in evaluated for f in frames]})


def test_every_evaluated_frame_is_shown_and_the_others_spread_evenly():
    rendered = np.arange(0, 100, 2)
    shown = choose_frames(rendered, _split(list(range(100)), {10, 11, 50}), 5)
    # 11 is not rendered; 5 others spread over the 48 rendered frames left (positions 0, 12, 24, 35, 47)
    assert shown.tolist() == [0, 10, 26, 50, 52, 74, 98]
    assert choose_frames(rendered, _split(list(range(100)), set()), 500).tolist() == rendered.tolist()


def _layers(truth, other):
    shape = truth.shape
    return FrameLayers(np.ones(shape, np.float32), np.zeros(shape, np.float32),
                       {"truth": truth, "xdmap": other}, {}, np.zeros((0, 2)), np.zeros(0, np.float32),
                       np.zeros(0, np.int64), {}, np.ones(shape, bool), np.eye(4))


def test_the_frames_iou_counts_the_pixels_where_both_give_a_value():
    P, S = labels.POLE, labels.TRAFFIC_SIGN
    truth = np.array([[P, P, 0, 0, S, NO_VALUE]], np.uint8)
    other = np.array([[P, 0, P, NO_VALUE, 0, P]], np.uint8)
    iou = frame_iou(_layers(truth, other))["xdmap"]
    # pole: intersection 1, union 3 (the pixel where truth has no value is not counted)
    assert iou == {"pole": round(1 / 3, 4), "traffic_light": None, "traffic_sign": 0.0}
    assert frame_iou(dataclasses.replace(_layers(truth, other), classes={"xdmap": other})) == {}  # no truth


def test_tiles_colour_classes_and_leave_background_transparent():
    sem = np.array([[0, labels.POLE, labels.TRAFFIC_LIGHT, NO_VALUE]], np.uint8)
    rgba = label_tile(sem)
    assert rgba[0, 0, 3] == 0 and rgba[0, 3, 3] == 0
    assert tuple(rgba[0, 1]) == (*labels.CLASSES[labels.POLE][1], 255)
    lut = np.stack([np.arange(256)] * 3, axis=1).astype(np.uint8)
    scalar = scalar_tile(np.array([[0.0, 50.0, 100.0, 200.0]]), 100.0, lut)
    assert scalar[0, :, 0].tolist() == [0, 128, 255, 255] and (scalar[..., 3] == 255).all()


def test_the_camera_edge_wraps_around_the_range_image():
    view = np.zeros((4, 10), bool)
    view[:, :3] = True
    view[:, 8:] = True  # the view crosses the seam: columns 8, 9, 0, 1, 2
    edge = edge_tile(view)[..., 3] == 255
    assert edge[:, 2].all() and edge[:, 8].all()  # its two sides
    assert not edge[:, 0].any() and not edge[:, 9].any()  # not the seam
    assert not edge[1:3, 1].any()


def test_a_frames_data_is_aligned_and_decodes_to_its_arrays():
    H, W, N = 2, 3, 5
    layers = FrameLayers(np.full((H, W), 12.345, np.float32), np.zeros((H, W), np.float32),
                         {"xdmap": np.full((H, W), 1, np.uint8)}, {"xdmap": np.arange(H * W, dtype=np.uint32).reshape(H, W)},
                         np.array([[1.25, -2.0]] * N), np.linspace(0, 1, N).astype(np.float32),
                         np.arange(N) - 1, {"xdmap": np.ones(N, np.uint8)}, np.ones((H, W), bool), np.eye(4))
    blob, layout = frame_blob(layers)
    blob = zlib.decompress(zlib.compress(blob))
    sizes = {"u4": 4, "i4": 4, "u2": 2, "i2": 2, "u1": 1}
    arrays = {}
    for name, dtype, offset, length in layout:
        assert offset % sizes[dtype] == 0, name  # a typed array view needs its alignment
        arrays[name] = np.frombuffer(blob, f"<{dtype}", length, offset)
    assert arrays["range_cm"].tolist() == [1234] * H * W
    assert arrays["instance_xdmap"].tolist() == list(range(H * W))
    assert arrays["point_x_dm"].tolist() == [12] * N and arrays["point_y_dm"].tolist() == [-20] * N
    assert arrays["point_pixel"].tolist() == [-1, 0, 1, 2, 3]
    assert arrays["point_intensity_u8"].tolist() == [0, 64, 128, 191, 255]


def test_the_path_keeps_a_point_every_step_and_the_last():
    xy = np.stack([np.arange(0.0, 10.5, 0.5), np.zeros(21)], axis=1)
    assert [p[0] for p in path_points(xy, 2.0)] == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]


def test_the_browsers_variant_and_baselines_must_be_rendered():
    cfg = _raw("ci")
    cfg["browser"] = {"variant": "xdmap_r70_f2_mc"}
    with pytest.raises(ConfigError, match="browser.variant: xdmap_r70_f2_mc not in labels.variants"):
        validate_config(cfg)
    cfg["browser"] = {"baselines": ["b1_r50_f10_mc", "b1_r50_f10_nomc"]}
    with pytest.raises(ConfigError, match="expected at most one B1 and one B2"):
        validate_config(cfg)
