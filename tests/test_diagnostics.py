"""The evaluation's diagnostics (xdmap.learn.diagnostics): predicted and reference counts per
class, the queries by top class, and the classes a model never predicts, on known inputs."""

from __future__ import annotations

import numpy as np

from xdmap.learn.diagnostics import PredictionDiagnostics, log_lines


def test_counts_queries_and_silent_classes():
    d = PredictionDiagnostics(score_threshold=0.5)
    d.add_pixels(np.array([0, 0, 1, 1, 1]))
    d.add_reference(np.array([0, 0, 1, 2, 255]))
    d.add_pixels(np.array([0, 3]))
    probs = np.array([[0.1, 0.7, 0.0, 0.0, 0.2],   # pole, kept
                      [0.0, 0.4, 0.0, 0.1, 0.5],   # no object
                      [0.2, 0.3, 0.0, 0.0, 0.5],   # no object
                      [0.1, 0.45, 0.0, 0.05, 0.4]])  # pole, below the threshold
    d.add_queries(probs, np.array([0.3, 0.9, 0.1, 0.8]))
    s = d.summary()
    assert s["frames"] == 2
    assert s["classes"]["pole"] == {"predicted": 3, "reference": 1}
    assert s["classes"]["traffic_light"] == {"predicted": 0, "reference": 1}
    assert s["classes"]["background"]["predicted"] == 3
    assert s["queries"]["pole"] == {"n": 2, "score_q25": 0.512, "score_median": 0.575, "score_q75": 0.637, "kept": 1,
                                    "mask_peak_median": 0.3}
    assert s["queries"]["no_object"]["n"] == 2 and s["queries"]["no_object"]["kept"] == 0
    assert d.silent_classes() == ["traffic_light"]
    lines = log_lines("semantic2d x seed 1, test frames", s)
    assert lines[0].startswith("semantic2d x seed 1, test frames: 2 frames; predicted / reference per class: background 3 / 2")
    assert any("top class is pole: 2" in line and "kept 1" in line for line in lines)
