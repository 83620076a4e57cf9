"""Figures show what they claim: their panels, and the class colours where there are labels."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from xdmap import figures, io, labels, plotting
from xdmap.split import TestArea


def _semantic() -> np.ndarray:
    sem = np.zeros((8, 32), np.uint8)
    sem[2:6, 4] = labels.POLE
    sem[1:3, 10:13] = labels.TRAFFIC_SIGN
    sem[4, 20] = labels.TRAFFIC_LIGHT
    return sem


def test_label_overlays_draw_each_variant_in_the_class_colours_over_the_range_image(tmp_path):
    rng = np.full((8, 32), 12.0, np.float32)
    rng[:, 28:] = -1.0  # no return
    xdmap, b2 = _semantic(), np.where(np.arange(32) < 16, _semantic(), labels.IGNORE).astype(np.uint8)
    fig = plotting.label_overlays(rng, {"xdmap_r50_f10_mc": xdmap, "b2_r50_f10_mc": b2}, 7)
    assert len(fig.axes) == 3 and [ax.get_title() for ax in fig.axes[1:]] == ["xdmap_r50_f10_mc", "b2_r50_f10_mc"]
    for ax, sem in zip(fig.axes[1:], (xdmap, b2)):
        shown = np.asarray(ax.images[0].get_array())
        for c in (*labels.OBJECT_CLASSES, labels.IGNORE):
            if (sem == c).any():
                assert np.allclose(shown[sem == c], plotting.class_colour(c))
        background = sem == labels.BACKGROUND
        assert np.allclose(shown[background & (rng > 0)], 0.75) and np.allclose(shown[background & (rng < 0)], 0.25)
    plotting.save(fig, tmp_path / "overlay.png")
    image = io.load_png(tmp_path / "overlay.png")[..., :3]
    for c in labels.OBJECT_CLASSES:
        assert (np.abs(image.astype(int) - labels.CLASSES[c][1]).max(axis=-1) <= 1).any()


def test_size_against_distance_has_a_box_per_distance_bin_at_the_data():
    sizes = pd.DataFrame({"distance_m": [3.0, 4.0, 5.0, 25.0, 26.0], "height_px": [10, 12, 14, 3, 5],
                          "width_px": [4, 4, 6, 1, 1]})
    fig = figures.size_vs_distance(sizes)
    assert len(fig.axes) == 2
    heights = fig.axes[0]
    assert [t.get_text() for t in heights.get_xticklabels()] == ["0-10", "10-20", "20-30"]
    medians = [line.get_ydata()[0] for line in heights.lines if line.get_color() == "C1"]  # boxplot medians
    assert medians[0] == 12 and medians[-1] == 4


def test_split_map_has_a_panel_per_city_with_each_split_in_its_colour():
    splits = {s: pd.DataFrame({"sequence": s, "city": city, "frame": [0, 1, 2], "t": 0.0, "x": [0.0, 50.0, 150.0],
                               "y": 0.0, "split": ["test", "buffer", "train"], "area": ["a", "a", ""],
                               "evaluate": [True, False, False]})
              for s, city in (("s1", "north"), ("s2", "south"))}
    square = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    fig = figures.split_map(splits, [TestArea("a", "north", square), TestArea("b", "south", square)], 100.0)
    assert len(fig.axes) == 2 and "north" in fig.axes[0].get_title() and "south" in fig.axes[1].get_title()
    colours = {tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in fig.axes[0].collections
               if len(c.get_offsets()) and len(c.get_facecolor())}
    for hexcolour in figures.SPLIT_COLOURS.values():
        assert tuple(np.round([int(hexcolour[k:k + 2], 16) / 255 for k in (1, 3, 5)], 3)) in colours


@pytest.mark.parametrize("label", labels.OBJECT_CLASSES)
def test_class_colours_are_the_taxonomy_s(label):
    assert np.allclose(plotting.class_colour(label) * 255, labels.CLASSES[label][1])
