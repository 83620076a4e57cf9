"""Metrics on hand-computed cases (architecture section 7)."""

from __future__ import annotations

import numpy as np
import pytest

from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix

IGN = 255


def test_iou_of_two_squares_computed_by_hand():
    ref = np.zeros((10, 10), np.uint8)
    pred = np.zeros((10, 10), np.uint8)
    ref[0:4, 0:4] = 1  # 16 pixels of class 1
    pred[2:6, 2:6] = 1  # 16 predicted, 4 overlap
    cm = ConfusionMatrix().accumulate(pred, ref)
    iou = cm.iou()
    assert iou[1] == pytest.approx(4 / 28)
    assert iou[0] == pytest.approx((100 - 28) / (100 - 4))
    assert np.isnan(iou[2]) and np.isnan(iou[3])  # absent from both sides: NaN, not 0
    assert cm.miou() == pytest.approx(4 / 28)  # mean over the defined object classes only
    assert cm.recall()[1] == pytest.approx(4 / 16)


def test_ignore_applies_to_the_reference_only():
    ref = np.array([1, 1, IGN, IGN, 0, 0])
    pred = np.array([1, 0, 1, 0, IGN, 0])
    cm = ConfusionMatrix().accumulate(pred, ref)
    assert cm.counts.sum() + cm.missed.sum() == 4  # the two ignore references are not scored
    # pred = ignore on a background reference is a miss of background, not a free pass
    assert cm.iou()[0] == pytest.approx(1 / 3)  # TP 1 (last), FN 1 (ignore pred) + FP 1 (index 1)
    assert cm.iou()[1] == pytest.approx(1 / 2)
    with pytest.raises(ValueError, match="differ in size"):
        cm.accumulate(pred[:3], ref)


def test_confusion_accumulates_over_batches():
    rng = np.random.default_rng(0)
    ref, pred = rng.integers(0, 4, 1000), rng.integers(0, 4, 1000)
    whole = ConfusionMatrix().accumulate(pred, ref)
    parts = ConfusionMatrix().accumulate(pred[:300], ref[:300]).accumulate(pred[300:], ref[300:])
    assert np.array_equal(whole.counts, parts.counts)


def test_panoptic_quality_by_hand():
    """Class 1: reference A (10 px) matched by prediction a with IoU 8/12; reference B (4 px)
    missed; prediction c (3 px) false. PQ = (8/12) / (1 + 0.5 + 0.5)."""
    n = 40
    ref_sem, ref_inst = np.zeros(n, int), np.zeros(n, int)
    pred_sem, pred_inst = np.zeros(n, int), np.zeros(n, int)
    ref_sem[0:10], ref_inst[0:10] = 1, 1  # A
    ref_sem[20:24], ref_inst[20:24] = 1, 2  # B
    pred_sem[2:12], pred_inst[2:12] = 1, 7  # a: 8 shared with A, union 12
    pred_sem[30:33], pred_inst[30:33] = 1, 9  # c
    pq = PanopticQuality().accumulate(pred_sem, pred_inst, ref_sem, ref_inst)
    c1 = pq.per_class()[1]
    assert (c1["TP"], c1["FP"], c1["FN"]) == (1, 1, 1)
    assert c1["SQ"] == pytest.approx(8 / 12) and c1["RQ"] == pytest.approx(1 / 2)
    assert c1["PQ"] == pytest.approx((8 / 12) / 2)
    assert np.isnan(pq.per_class()[2]["PQ"])  # nothing of class 2 anywhere
    assert pq.mean()["PQ"] == pytest.approx((8 / 12) / 2)
    # with min_points = 5 the 4-point reference B and the 3-point prediction c are left out
    strict = PanopticQuality(min_points=5).accumulate(pred_sem, pred_inst, ref_sem, ref_inst).per_class()[1]
    assert (strict["TP"], strict["FP"], strict["FN"]) == (1, 0, 0)


def test_panoptic_ignore_pixels_leave_the_union():
    ref_sem = np.array([1, 1, 1, IGN, IGN, 0])
    ref_inst = np.array([5, 5, 5, 0, 0, 0])
    pred_sem = np.array([1, 1, 0, 1, 1, 0])
    pred_inst = np.array([3, 3, 0, 3, 3, 0])
    c1 = PanopticQuality().accumulate(pred_sem, pred_inst, ref_sem, ref_inst).per_class()[1]
    # without the ignore pixels the prediction is 2 px inside the 3 px reference: IoU 2/3 > 0.5
    assert c1["TP"] == 1 and c1["SQ"] == pytest.approx(2 / 3)
