"""Semantic segmentation: IoU per class from one confusion matrix accumulated over all
evaluated pixels (2D, those that hold a LiDAR return) or points (3D, SemanticKITTI protocol).

Conventions, following semantic-kitti-api where it is right and fixing where it is not:
  - void: a reference label of ``ignore`` (255) removes the pixel or point from scoring; a
    prediction of ``ignore`` is not special (it counts against the reference's class, as any
    wrong label);
  - a class absent from both the reference and the prediction has IoU NaN, not 0, and mIoU
    averages the classes that are defined (semantic-kitti-api scores such a class 0);
  - mIoU is over the three object classes; background is trained, not averaged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xdmap import labels

N_CLASSES = 4  # background, pole, traffic light, traffic sign


@dataclass
class ConfusionMatrix:
    """counts[ref, pred] over classes 0..n_classes-1, and missed[ref]: reference pixels whose
    prediction is no class at all (e.g. ignore); accumulate() batch by batch."""

    n_classes: int = N_CLASSES
    ignore: int = labels.IGNORE
    counts: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))  # (0, 0): zeros of n_classes
    missed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self):
        if self.counts.shape == (0, 0):
            self.counts = np.zeros((self.n_classes, self.n_classes), np.int64)
        if self.missed.shape == (0,):
            self.missed = np.zeros(self.n_classes, np.int64)

    def accumulate(self, pred: np.ndarray, ref: np.ndarray) -> "ConfusionMatrix":
        pred, ref = np.asarray(pred).ravel(), np.asarray(ref).ravel()
        if pred.shape != ref.shape:
            raise ValueError(f"prediction and reference differ in size: {pred.shape} vs {ref.shape}")
        keep = ref != self.ignore
        pred, ref = pred[keep].astype(np.int64), ref[keep].astype(np.int64)
        bad = (ref >= self.n_classes) | (ref < 0)
        if bad.any():
            raise ValueError(f"reference labels outside 0..{self.n_classes - 1} (and {self.ignore}): "
                             f"{np.unique(ref[bad])[:10].tolist()}")
        # a prediction outside the classes (ignore included) is wrong for every class: count it as
        # a miss of the reference class without crediting any predicted class
        valid = (pred >= 0) & (pred < self.n_classes)
        self.counts += np.bincount(ref[valid] * self.n_classes + pred[valid],
                                   minlength=self.n_classes ** 2).reshape(self.n_classes, self.n_classes)
        self.missed += np.bincount(ref[~valid], minlength=self.n_classes)
        return self

    def iou(self) -> np.ndarray:
        """[n_classes] IoU = TP / (TP + FP + FN); NaN for a class absent from both sides."""
        tp = np.diag(self.counts).astype(np.float64)
        fp = self.counts.sum(axis=0) - tp
        fn = self.counts.sum(axis=1) - tp + self.missed
        union = tp + fp + fn
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(union > 0, tp / np.where(union > 0, union, 1), np.nan)

    def miou(self, classes=labels.OBJECT_CLASSES) -> float:
        values = self.iou()[list(classes)]
        return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")

    def recall(self) -> np.ndarray:
        """[n_classes] TP / (TP + FN): the share of each reference class labelled as itself."""
        tp = np.diag(self.counts).astype(np.float64)
        ref = self.counts.sum(axis=1) + self.missed
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(ref > 0, tp / np.where(ref > 0, ref, 1), np.nan)
