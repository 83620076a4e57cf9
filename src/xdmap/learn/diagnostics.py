"""What a model predicts, per class, so that "predicts nothing" shows in the evaluation log
without opening a model (issue 22).

Per set of frames (the evaluated test frames, and a spread of training frames):
- the predicted pixels (2D: pixels with a return; 3D: points) of each class, beside the count
  the reference labels hold;
- for the 2D Mask2Former models, the queries by their most likely class (no object included):
  how many, the quartiles of that probability, how many pass the panoptic score threshold, and
  the median of their largest mask probability (a kept query whose mask never reaches 0.5 makes
  an empty segment).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from xdmap import labels
from xdmap.metrics.semantic import N_CLASSES

NO_OBJECT = "no_object"


class PredictionDiagnostics:
    """Accumulates predictions of one model on one set of frames; :meth:`summary` reports them."""

    def __init__(self, score_threshold: float = 0.5):
        self.score_threshold = score_threshold
        self.predicted = np.zeros(N_CLASSES, np.int64)
        self.reference = np.zeros(N_CLASSES, np.int64)
        self.frames = 0
        self._scores: dict[int, list[float]] = {}
        self._peaks: dict[int, list[float]] = {}

    def add_pixels(self, predicted: np.ndarray) -> None:
        """One frame's predicted classes of its scored elements."""
        self.frames += 1
        self.predicted += np.bincount(np.asarray(predicted, np.int64).ravel(), minlength=256)[:N_CLASSES]

    def add_reference(self, reference: np.ndarray) -> None:
        """One frame's reference classes of the same elements (ignore 255 is not counted)."""
        self.reference += np.bincount(np.asarray(reference, np.int64).ravel(), minlength=256)[:N_CLASSES]

    def add_queries(self, probs: np.ndarray, peak: np.ndarray) -> None:
        """One image's query class probabilities [Q,C+1] (last: no object) and each query's
        largest mask probability [Q]."""
        top = probs.argmax(-1)
        for q, c in enumerate(top.tolist()):
            self._scores.setdefault(c, []).append(float(probs[q, c]))
            self._peaks.setdefault(c, []).append(float(peak[q]))

    def summary(self) -> dict:
        """{frames, classes: {name: {predicted, reference}}, queries: {name: {n, score_q25, score_median,
        score_q75, kept, mask_peak_median}}} (queries only where some were seen)."""
        out: dict[str, Any] = {"frames": self.frames, "classes": {}, "queries": {}}
        for c in range(N_CLASSES):
            out["classes"][labels.class_name(c)] = {"predicted": int(self.predicted[c]),
                                                    "reference": int(self.reference[c])}
        for c in sorted(self._scores):
            name = labels.class_name(c) if c < N_CLASSES else NO_OBJECT
            s, p = np.array(self._scores[c]), np.array(self._peaks[c])
            kept = (s > self.score_threshold) if name != NO_OBJECT else np.zeros(len(s), bool)
            out["queries"][name] = {"n": int(len(s)), "score_q25": round(float(np.quantile(s, 0.25)), 3),
                                    "score_median": round(float(np.median(s)), 3),
                                    "score_q75": round(float(np.quantile(s, 0.75)), 3), "kept": int(kept.sum()),
                                    "mask_peak_median": round(float(np.median(p[kept])), 3) if kept.any() else None}
        return out

    def silent_classes(self) -> list[str]:
        """The object classes the reference holds but the model predicts nowhere."""
        return [labels.class_name(c) for c in labels.OBJECT_CLASSES if self.reference[c] > 0 and self.predicted[c] == 0]


def log_lines(what: str, summary: dict) -> list[str]:
    """Readable lines of a :meth:`PredictionDiagnostics.summary`."""
    lines = [f"{what}: {summary['frames']} frames; predicted / reference per class: "
             + ", ".join(f"{k} {v['predicted']} / {v['reference']}" for k, v in summary["classes"].items())]
    for name, q in summary["queries"].items():
        lines.append(f"{what}: queries whose top class is {name}: {q['n']}, score quartiles {q['score_q25']} / "
                     f"{q['score_median']} / {q['score_q75']}, kept {q['kept']}, "
                     f"median mask peak of kept {q['mask_peak_median']}")
    return lines
