"""The set loss of xdmap.learn.mask_loss: pixels that no target holds (ignore, no return) take
no part in any term, the matching is Hungarian on the stated costs, a perfect prediction's mask
terms vanish, and the draw of num_points keeps only labelled pixels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap.learn import mask_loss, range2d
from xdmap.learn.mask_loss import LossWeights

torch.set_num_threads(1)
I = 255


def _frame(seed: int, h: int = 8, w: int = 16):
    """A random frame's labels (a pole, a sign, background, ignore and no-return pixels) and a
    random prediction of 5 queries at full resolution on 2 layers."""
    rng = np.random.default_rng(seed)
    sem = np.zeros((h, w), np.int64)
    ins = np.zeros((h, w), np.int64)
    sem[:, 3] = 1
    ins[:, 3] = 7
    sem[1:3, 9:12] = 3
    ins[1:3, 9:12] = 9
    sem[:, 13:] = I  # outside the camera's view
    valid = rng.random((h, w)) > 0.2
    t = [torch.from_numpy(a)[None] for a in (sem, ins, valid)]
    cls = [torch.randn(1, 5, 5, generator=torch.Generator().manual_seed(seed + k), requires_grad=True) for k in (0, 1)]
    masks = [torch.randn(1, 5, h, w, generator=torch.Generator().manual_seed(seed + 7 + k), requires_grad=True)
             for k in (0, 1)]
    return t, cls, masks, (sem != I) & valid


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), task=st.sampled_from(["semantic", "panoptic"]), scale=st.floats(0.1, 50.0),
       mask_points=st.sampled_from([0, 6]))
def test_an_unscored_pixel_changes_no_loss(seed, task, scale, mask_points):
    (sem, ins, valid), cls, masks, scored = _frame(seed)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, task)
    weights = LossWeights(pixel_ce_weight=2.0, mask_points=mask_points)
    torch.manual_seed(seed)  # the same uncertainty points in both calls
    before, _ = mask_loss.total_loss(cls, masks, mask_labels, class_labels, weights)
    before.backward()
    for m in masks:  # no gradient reaches an unscored pixel
        assert float(m.grad[0][:, ~torch.from_numpy(scored)].abs().max()) == 0.0
    noise = torch.from_numpy(np.where(scored, 0.0, scale).astype(np.float32))
    changed = [(m + noise * torch.randn_like(m)).detach() for m in masks]
    torch.manual_seed(seed)
    after, _ = mask_loss.total_loss([c.detach() for c in cls], changed, mask_labels, class_labels, weights)
    assert float(after) == pytest.approx(float(before.detach()), rel=1e-6, abs=1e-6)


def test_a_scored_pixel_does_change_the_loss():
    (sem, ins, valid), cls, masks, scored = _frame(3)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, "semantic")
    w = LossWeights()
    before, _ = mask_loss.total_loss(cls, masks, mask_labels, class_labels, w)
    r, c = np.argwhere(scored)[0]
    bumped = [m.detach().clone() for m in masks]
    for m in bumped:
        m[0, :, r, c] += 5.0
    after, _ = mask_loss.total_loss(cls, bumped, mask_labels, class_labels, w)
    assert float(after.detach()) != pytest.approx(float(before.detach()))


def test_a_perfect_prediction_leaves_only_the_unavoidable_terms():
    (sem, ins, valid), _, _, _ = _frame(5)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, "panoptic")
    m = mask_labels[0]  # background, pole 7, sign 9
    q = 5
    logits = torch.full((1, q, *m.shape[1:]), -40.0)
    logits[0, :len(m)] = torch.where(m > 0, 40.0, -40.0)
    cls = torch.full((1, q, 5), -40.0)
    cls[0, torch.arange(len(m)), class_labels[0]] = 40.0
    cls[0, len(m):, 4] = 40.0  # the other queries say no object
    total, terms = mask_loss.total_loss([cls], [logits], mask_labels, class_labels, LossWeights(pixel_ce_weight=1.0))
    assert terms["ce"] < 1e-6 and terms["mask"] < 1e-6 and terms["pixel_ce"] < 1e-6
    # dice: 1 - (2|m| + 1) / (2|m| + 1) = 0 exactly at saturated probabilities
    assert terms["dice"] < 1e-6 and float(total) < 1e-5


def test_matching_pairs_each_target_with_the_query_that_predicts_it():
    mask_labels = [torch.tensor([[[1.0, 1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0, 1.0]]])]  # [M=2, 1, 4]
    class_labels = [torch.tensor([0, 1])]
    t = mask_loss.image_targets(mask_labels[0], class_labels[0])
    logits = torch.tensor([[-9.0, -9.0, 9.0, 9.0], [0.0, 0.0, 0.0, 0.0], [9.0, 9.0, -9.0, -9.0]])
    cls = torch.zeros(3, 5)
    q, m = mask_loss.match(cls, logits, t, LossWeights())
    assert dict(zip(m.tolist(), q.tolist())) == {0: 2, 1: 0}


def test_num_points_draws_only_labelled_pixels_and_all_when_fewer():
    (sem, ins, valid), _, _, scored = _frame(11)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, "semantic")
    torch.manual_seed(0)
    t = mask_loss.image_targets(mask_labels[0], class_labels[0], num_points=10)
    assert len(t.index) == 10 and scored.ravel()[t.index.numpy()].all()
    assert (t.masks.sum(0) == 1).all()  # every drawn pixel belongs to exactly one target
    everything = mask_loss.image_targets(mask_labels[0], class_labels[0], num_points=10_000)
    np.testing.assert_array_equal(everything.index.numpy(), np.flatnonzero(scored.ravel()))
    np.testing.assert_array_equal(everything.pixel_class.numpy(), sem[0].numpy().ravel()[np.flatnonzero(scored.ravel())])


def test_an_image_without_targets_only_teaches_no_object():
    mask_labels = [torch.zeros((0, 4, 8))]
    class_labels = [torch.zeros(0, dtype=torch.int64)]
    cls = torch.zeros(1, 3, 5, requires_grad=True)
    masks = torch.randn(1, 3, 4, 8, requires_grad=True)
    total, terms = mask_loss.total_loss([cls], [masks], mask_labels, class_labels, LossWeights(pixel_ce_weight=1.0))
    total.backward()
    assert terms["mask"] == terms["dice"] == terms["pixel_ce"] == 0.0
    assert terms["ce"] == pytest.approx(np.log(5.0), rel=1e-6)  # uniform logits, target no object
    assert masks.grad is None or float(masks.grad.abs().max()) == 0.0


def test_pixel_class_weights_make_a_weighted_mean_of_the_pixel_cross_entropy():
    (sem, ins, valid), cls, masks, scored = _frame(21)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, "semantic")
    t = mask_loss.image_targets(mask_labels[0], class_labels[0])
    plain = mask_loss.layer_loss(cls[0], masks[0], [t], (8, 16), LossWeights(pixel_ce_weight=1.0))["pixel_ce"]
    ones = mask_loss.layer_loss(cls[0], masks[0], [t], (8, 16),
                                LossWeights(pixel_ce_weight=1.0, pixel_class_weights=(1.0, 1.0, 1.0, 1.0)))["pixel_ce"]
    assert float(ones.detach()) == pytest.approx(float(plain.detach()), rel=1e-6)
    # by hand: the class scores of the semantic inference, normalised, at the sign's pixels alone
    only_sign = mask_loss.layer_loss(cls[0], masks[0], [t], (8, 16),
                                     LossWeights(pixel_ce_weight=1.0, pixel_class_weights=(0.0, 0.0, 0.0, 5.0)))
    probs = cls[0][0].softmax(-1)[:, :-1]
    flat = masks[0][0].flatten(1)[:, t.index]
    s = torch.einsum("qc,qp->cp", probs, flat.sigmoid())
    s = s / s.sum(0, keepdim=True)
    sign = t.pixel_class == 3
    assert float(only_sign["pixel_ce"].detach()) == pytest.approx(float(-s[3, sign].log().mean().detach()), rel=1e-5)


def test_balanced_class_weights_have_a_pixel_mean_of_one():
    w = range2d.balanced_class_weights(np.array([900, 80, 5, 15]), 0.5)
    f = np.array([900, 80, 5, 15]) / 1000
    assert float((f * np.array(w)).sum()) == pytest.approx(1.0)
    assert w[2] / w[0] == pytest.approx((900 / 5) ** 0.5)
    assert range2d.balanced_class_weights(np.array([10, 0, 5, 5]), 1.0)[1] == pytest.approx(4 / 3)  # absent: the max
    assert range2d.balanced_class_weights(np.array([10, 0, 5, 5]), 0.0) == (1.0, 1.0, 1.0, 1.0)


def test_balanced_mask_bce_weighs_a_masks_pixels_as_much_as_its_negatives():
    logits = torch.tensor([[2.0, -1.0, 0.5, -3.0, 0.0, 1.0, -2.0, 0.0, 0.0, 0.0]])
    goal = torch.tensor([[1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, goal, reduction="none")[0]
    expected = 0.5 * float(bce[:2].mean()) + 0.5 * float(bce[2:].mean())
    assert float(mask_loss._mask_bce(logits, goal, True)[0]) == pytest.approx(expected, rel=1e-6)
    assert float(mask_loss._mask_bce(logits, goal, False)[0]) == pytest.approx(float(bce.mean()), rel=1e-6)
    # the matching cost of a pair is its loss
    assert float(mask_loss._pairwise_bce(logits, goal, True)[0, 0]) == pytest.approx(expected, rel=1e-6)
    assert float(mask_loss._pairwise_bce(logits, goal, False)[0, 0]) == pytest.approx(float(bce.mean()), rel=1e-6)


def test_uncertain_points_keep_the_pixels_nearest_the_boundary():
    logits = torch.tensor([[-9.0, 0.2, 7.0, -0.1, 3.0], [5.0, 5.0, -4.0, 0.0, 8.0]])
    torch.manual_seed(0)
    # 2,000 candidates over 5 pixels hold every pixel; all 4 points by uncertainty: the least |logit|
    at = mask_loss.uncertain_points(logits, 4, oversample_ratio=500.0, importance_sample_ratio=1.0)
    assert at.tolist() == [[3, 3, 3, 3], [3, 3, 3, 3]]
    torch.manual_seed(0)
    mixed = mask_loss.uncertain_points(logits, 8, oversample_ratio=500.0, importance_sample_ratio=0.5)
    assert mixed.shape == (2, 8) and (mixed[:, :4] == 3).all()  # the other 4 are uniform draws
    with pytest.raises(ValueError, match="oversample_ratio >= 1"):
        mask_loss.uncertain_points(logits, 4, oversample_ratio=0.5)
    with pytest.raises(ValueError, match="no scored pixel"):
        mask_loss.uncertain_points(torch.zeros(1, 0), 4)


@settings(max_examples=30, deadline=None)
@given(k=st.integers(1, 4), p=st.integers(1, 40), n=st.integers(1, 50), oversample=st.floats(1.0, 5.0),
       importance=st.floats(0.0, 1.0), seed=st.integers(0, 1000))
def test_uncertain_points_are_scored_pixels_and_repeat_with_the_seed(k, p, n, oversample, importance, seed):
    logits = torch.randn(k, p, generator=torch.Generator().manual_seed(seed))
    torch.manual_seed(seed)
    at = mask_loss.uncertain_points(logits, n, oversample, importance)
    torch.manual_seed(seed)
    again = mask_loss.uncertain_points(logits, n, oversample, importance)
    assert at.shape == (k, n) and at.dtype == torch.int64
    assert int(at.min()) >= 0 and int(at.max()) < p
    assert torch.equal(at, again)


def test_mask_points_put_a_thin_masks_positives_back_in_its_loss():
    """A 2-pixel mask in 400 scored pixels, predicted at -3 (p 0.05) on its pixels and far below
    elsewhere: the mean over every pixel hardly feels the missed positives, the uncertainty points
    (all near the boundary) weigh them as Mask2Former's points would."""
    h, w = 20, 20
    target = torch.zeros(2, h, w)
    target[1, 5, 5:7] = 1.0
    target[0] = 1.0 - target[1]
    logits = torch.full((1, 2, h, w), -12.0)
    logits[0, 0] = torch.where(target[0] > 0, 12.0, -12.0)  # background: right
    logits[0, 1, 5, 4:8] = -3.0  # the thin mask: uncertain around its pixels, missed
    cls = torch.full((1, 2, 5), -20.0)
    cls[0, 0, 0] = cls[0, 1, 1] = 20.0
    labels = [target], [torch.tensor([0, 1])]
    _, dense = mask_loss.total_loss([cls], [logits], *labels, LossWeights())
    torch.manual_seed(0)
    _, points = mask_loss.total_loss([cls], [logits], *labels, LossWeights(mask_points=16))
    # dense: the pole's BCE is ~(2 x 3.05) / 400 per pixel, halved over the 2 masks
    assert dense["mask"] == pytest.approx((2 * 3.0486) / 400 / 2, rel=0.02)
    assert points["mask"] > 10 * dense["mask"]
