"""Mask2Former's set loss on range images, scored on labelled pixels only.

transformers' ``Mask2FormerLoss`` samples its matcher points and its mask-loss points uniformly
(and by uncertainty) over the whole image and has no ignore index. On a range image that breaks
in two ways:
- a pixel that no target mask holds (ignore, or no return) is a negative of every mask, the
  background's included: B1/B2 labels are ignore outside the camera's view (about 72 % of the
  image), so most of their "background" supervision was wrong;
- 4,096 points over 32 x 1024 pixels put about 2.7 points of target mass on a 20-pixel pole,
  and under one on a traffic light, so thin objects hardly reach the loss.

This criterion is Mask2Former's (Hungarian matching on class, sigmoid-BCE and dice costs; the
weighted cross-entropy with a down-weighted no-object class; BCE and dice on the matched masks,
normalised by the masks of the batch; the same on every decoder layer's prediction; the pairwise
costs and the dice loss are transformers' own functions), with two changes:
- **scored pixels**: the pixels of an image that some target mask holds. Matching costs, mask
  losses and the pixel loss are taken over those pixels alone, so an ignore pixel or a pixel
  without a return changes no loss (a test perturbs their logits). The class loss does not
  look at pixels.
- **dense**: the mask logits (H/4 x W/4) are upsampled bilinearly to the label's H x W, as the
  inference does, and every scored pixel counts (``num_points`` = 0), or ``num_points`` of them
  drawn uniformly per image from torch's generator (reseeded every step by the training loop).
- **uncertainty points** (optional, ``mask_points`` > 0): each matched mask's BCE and dice are
  taken on ``mask_points`` of the image's scored pixels chosen as Mask2Former chooses its points
  (``get_uncertain_point_coords_with_randomness``): ``oversample_ratio`` x as many candidates
  drawn uniformly, the ``importance_sample_ratio`` share of them nearest the mask's decision
  boundary (least |logit|), the rest drawn uniformly; only here the draws are of scored pixels.
  A thin object whose mask has begun to form keeps its uncertain rim in the loss, where the mean
  over every scored pixel lets thousands of easy negatives dilute its few positives.

And an optional auxiliary per-pixel cross-entropy (``pixel_ce_weight``) on the semantic
inference's class scores sum_q softmax(class_q)[c] * sigmoid(mask_q), normalised over the
classes, against the class of the target mask that holds the pixel: it gives every query's mask
a dense signal from the first step, as the probe in issue 22 found a query model needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

EPS = 1e-6


@dataclass(frozen=True)
class LossWeights:
    """class_weight, mask_weight, dice_weight, no_object_weight: Mask2Former's (also the matcher's
    costs); pixel_ce_weight: the auxiliary per-pixel cross-entropy (0: off); num_points: scored
    pixels drawn per image for matching and the mask losses (0: all of them);
    pixel_class_weights: per class, the weight of its pixels in the pixel cross-entropy (a
    weighted mean; None: all 1); balanced_mask_bce: a mask's BCE (and its matching cost) is the
    mean of its mean over the mask's pixels and its mean over the other scored pixels, so that a
    20-pixel pole is not outweighed a thousand to one by its negatives (False: the mean over
    all scored pixels, Mask2Former's); mask_points, oversample_ratio, importance_sample_ratio: the
    uncertainty points of each matched mask (:func:`uncertain_points`; mask_points 0: every
    scored pixel)."""

    class_weight: float = 2.0
    mask_weight: float = 5.0
    dice_weight: float = 5.0
    no_object_weight: float = 0.1
    pixel_ce_weight: float = 0.0
    num_points: int = 0
    pixel_class_weights: tuple[float, ...] | None = None
    balanced_mask_bce: bool = False
    mask_points: int = 0
    oversample_ratio: float = 3.0
    importance_sample_ratio: float = 0.75


@dataclass(frozen=True, eq=False)
class ImageTargets:
    """One image's targets on its scored pixels: index [P] int64 (flat pixel positions of the
    scored pixels), masks [M,P] float32 in {0, 1}, classes [M] int64, pixel_class [P] int64."""

    index: "torch.Tensor"
    masks: "torch.Tensor"
    classes: "torch.Tensor"
    pixel_class: "torch.Tensor"


def image_targets(mask_labels: "torch.Tensor", class_labels: "torch.Tensor", num_points: int = 0) -> ImageTargets:
    """The scored pixels of one image (held by a target mask of mask_labels [M,H,W]; masks do not
    overlap) and its targets on them; ``num_points`` > 0 draws that many uniformly (torch's
    generator) when there are more."""
    import torch

    flat = mask_labels.flatten(1) > 0.5
    index = torch.nonzero(flat.any(0)).squeeze(1) if len(flat) else torch.zeros(0, dtype=torch.int64)
    if 0 < num_points < len(index):
        index = index[torch.randperm(len(index))[:num_points].sort().values]
    masks = flat[:, index].float()
    owner = masks.argmax(0) if len(masks) else torch.zeros(0, dtype=torch.int64)
    pixel_class = class_labels[owner] if len(masks) else torch.zeros(0, dtype=torch.int64)
    return ImageTargets(index, masks, class_labels.long(), pixel_class.long())


def _pairwise_bce(logits: "torch.Tensor", masks: "torch.Tensor", balanced: bool = False) -> "torch.Tensor":
    """[Q,M] BCE(logits_q, mask_m) of logits [Q,P] and masks [M,P]: the mean over the P pixels
    (transformers' pair_wise_sigmoid_cross_entropy_loss), or (balanced) the mean of the means over
    each mask's pixels and over the others."""
    import torch.nn.functional as F
    from transformers.models.mask2former.modeling_mask2former import pair_wise_sigmoid_cross_entropy_loss

    if not balanced:
        return pair_wise_sigmoid_cross_entropy_loss(logits, masks)
    pos = F.binary_cross_entropy_with_logits(logits, logits.new_ones(()).expand_as(logits), reduction="none")
    neg = F.binary_cross_entropy_with_logits(logits, logits.new_zeros(()).expand_as(logits), reduction="none")
    n_pos = masks.sum(-1).clamp_min(1.0)[None, :]
    n_neg = (1.0 - masks).sum(-1).clamp_min(1.0)[None, :]
    return 0.5 * (pos @ masks.T) / n_pos + 0.5 * (neg @ (1.0 - masks).T) / n_neg


def _mask_bce(logits: "torch.Tensor", goal: "torch.Tensor", balanced: bool) -> "torch.Tensor":
    """[K] BCE of matched logits [K,P] against their masks [K,P], as :func:`_pairwise_bce`."""
    import torch.nn.functional as F

    bce = F.binary_cross_entropy_with_logits(logits, goal, reduction="none")
    if not balanced:
        return bce.mean(1)
    pos = (bce * goal).sum(1) / goal.sum(1).clamp_min(1.0)
    neg = (bce * (1.0 - goal)).sum(1) / (1.0 - goal).sum(1).clamp_min(1.0)
    return 0.5 * pos + 0.5 * neg


def uncertain_points(logits: "torch.Tensor", n: int, oversample_ratio: float = 3.0,
                     importance_sample_ratio: float = 0.75) -> "torch.Tensor":
    """[K,n] int64 indices into the P scored pixels of each row of logits [K,P]: Mask2Former's
    uncertainty sampling on a discrete set. int(n * oversample_ratio) candidates per row are drawn
    uniformly with replacement (torch's generator); the int(n * importance_sample_ratio) of them
    with the least |logit| (the most uncertain; ties keep the draw order) are kept, and the other
    points are drawn uniformly."""
    import torch

    k, p = logits.shape
    if n < 1 or oversample_ratio < 1.0 or not 0.0 <= importance_sample_ratio <= 1.0:
        raise ValueError(f"uncertain_points: expected n >= 1, oversample_ratio >= 1 and importance_sample_ratio in "
                         f"[0, 1], found {n}, {oversample_ratio}, {importance_sample_ratio}")
    if p == 0:
        raise ValueError("uncertain_points: no scored pixel to draw from")
    n_uncertain = int(importance_sample_ratio * n)
    with torch.no_grad():
        candidates = torch.randint(p, (k, max(int(n * oversample_ratio), n_uncertain)), device=logits.device)
        closeness = logits.gather(1, candidates).abs()
        order = torch.sort(closeness, dim=1, stable=True).indices[:, :n_uncertain]
        chosen = candidates.gather(1, order)
        if n > n_uncertain:
            chosen = torch.cat([chosen, torch.randint(p, (k, n - n_uncertain), device=logits.device)], 1)
    return chosen


def match(class_logits: "torch.Tensor", logits: "torch.Tensor", t: ImageTargets,
          w: LossWeights) -> tuple["torch.Tensor", "torch.Tensor"]:
    """Hungarian matching of one image's queries (class_logits [Q,C+1], mask logits on its scored
    pixels [Q,P]) to its targets: (query indices, target indices), min(Q, M) pairs."""
    import torch
    from scipy.optimize import linear_sum_assignment
    from transformers.models.mask2former.modeling_mask2former import pair_wise_dice_loss

    with torch.no_grad():
        if len(t.classes) == 0:
            empty = torch.zeros(0, dtype=torch.int64)
            return empty, empty
        cost = -w.class_weight * class_logits.softmax(-1)[:, t.classes]
        cost = (cost + w.mask_weight * _pairwise_bce(logits, t.masks, w.balanced_mask_bce)
                + w.dice_weight * pair_wise_dice_loss(logits, t.masks))
        finite = torch.nan_to_num(cost, nan=1e9, posinf=1e9, neginf=-1e9).cpu().double().numpy()
        q, m = linear_sum_assignment(finite)
    return torch.as_tensor(q, dtype=torch.int64), torch.as_tensor(m, dtype=torch.int64)


def layer_loss(class_logits: "torch.Tensor", mask_logits: "torch.Tensor", targets: list[ImageTargets],
               image_size: tuple[int, int], w: LossWeights) -> dict[str, "torch.Tensor"]:
    """The loss terms of one decoder layer's prediction (class_logits [B,Q,C+1], mask_logits
    [B,Q,h,w]) on a batch's targets: {ce, mask, dice, pixel_ce}, unweighted."""
    import torch
    import torch.nn.functional as F
    from transformers.models.mask2former.modeling_mask2former import dice_loss

    b, q, _ = class_logits.shape
    no_object = class_logits.shape[-1] - 1
    if tuple(mask_logits.shape[-2:]) != tuple(image_size):
        mask_logits = F.interpolate(mask_logits, size=image_size, mode="bilinear", align_corners=False)
    flat = mask_logits.flatten(2)
    n_masks = max(sum(len(t.classes) for t in targets), 1)
    target_class = torch.full((b, q), no_object, dtype=torch.int64, device=class_logits.device)
    bce = dice = class_logits.new_zeros(())
    pixel_terms = class_logits.new_zeros(())
    n_pixels: float = 0  # a count, or a sum of class weights
    probs = class_logits.softmax(-1)[..., :-1]
    for k, t in enumerate(targets):
        logits = flat[k][:, t.index.to(flat.device)]
        masks = t.masks.to(flat.device)
        qi, mi = match(class_logits[k], logits, t, w)
        target_class[k, qi.to(class_logits.device)] = t.classes[mi].to(class_logits.device)
        if len(qi):
            matched, goal = logits[qi.to(flat.device)], masks[mi.to(flat.device)]
            if w.mask_points > 0:
                at = uncertain_points(matched, w.mask_points, w.oversample_ratio, w.importance_sample_ratio)
                matched, goal = matched.gather(1, at), goal.gather(1, at)
            bce = bce + _mask_bce(matched, goal, w.balanced_mask_bce).sum()
            dice = dice + dice_loss(matched, goal, 1)  # summed over the matched masks
        if w.pixel_ce_weight > 0 and len(t.index):
            scores = torch.einsum("qc,qp->cp", probs[k], logits.sigmoid())
            scores = scores / scores.sum(0, keepdim=True).clamp_min(EPS)
            pc = t.pixel_class.to(flat.device)
            nll = -scores.clamp_min(EPS).log()[pc, torch.arange(len(t.index), device=flat.device)]
            if w.pixel_class_weights is None:
                pixel_terms, n_pixels = pixel_terms + nll.sum(), n_pixels + len(t.index)
            else:
                wi = torch.tensor(w.pixel_class_weights, dtype=nll.dtype, device=nll.device)[pc]
                pixel_terms, n_pixels = pixel_terms + (wi * nll).sum(), n_pixels + float(wi.sum())
    weight = torch.ones(no_object + 1, device=class_logits.device)
    weight[-1] = w.no_object_weight
    ce = F.cross_entropy(class_logits.transpose(1, 2), target_class, weight=weight)
    return {"ce": ce, "mask": bce / n_masks, "dice": dice / n_masks, "pixel_ce": pixel_terms / (n_pixels if n_pixels > 0 else 1.0)}


def total_loss(class_layers: list["torch.Tensor"], mask_layers: list["torch.Tensor"], mask_labels: list["torch.Tensor"],
               class_labels: list["torch.Tensor"], w: LossWeights) -> tuple["torch.Tensor", dict[str, float]]:
    """The weighted sum over the decoder layers (each [B,Q,C+1] and [B,Q,h,w]) of every term,
    and the terms summed over layers (floats, for the log). The scored pixels (and any draw of
    them) are the same for every layer."""
    h, w_ = mask_labels[0].shape[-2:] if mask_labels else mask_layers[0].shape[-2:]
    image_size = (int(h), int(w_))
    targets = [image_targets(m, c, w.num_points) for m, c in zip(mask_labels, class_labels)]
    weights = {"ce": w.class_weight, "mask": w.mask_weight, "dice": w.dice_weight, "pixel_ce": w.pixel_ce_weight}
    total, parts = None, {k: 0.0 for k in weights}
    for cls, masks in zip(class_layers, mask_layers):
        terms = layer_loss(cls, masks, targets, image_size, w)
        for k, v in terms.items():
            parts[k] += float(v.detach())
            total = weights[k] * v if total is None else total + weights[k] * v
    if total is None:
        raise ValueError("total_loss: no decoder layer")
    return total, parts
