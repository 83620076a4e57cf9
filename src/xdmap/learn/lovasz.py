"""Lovász-softmax loss (Berman, Rannen Triki, Blaschko, CVPR 2018): a convex surrogate of the
per-class Jaccard loss 1 - IoU, which Cylinder3D adds to cross-entropy so that small classes
(poles, signs, lights) weigh as much as the ground.

For class c with foreground fg_i = [label_i == c] and errors e_i = |fg_i - p_ic|, sort the errors
in descending order; the Lovász extension of the Jaccard loss is the dot product of the sorted
errors with the gradient g of the Jaccard loss along that order:
J_k = 1 - |fg ∩ first k| / |fg ∪ first k| evaluated as 1 - (G - cumsum(fg)_k) / (G + cumsum(1 - fg)_k)
with G = Σ fg, and g = (J_1, J_2 - J_1, ..., J_n - J_{n-1}).
"""

from __future__ import annotations

import torch


def lovasz_grad(fg_sorted: torch.Tensor) -> torch.Tensor:
    """[P] float gradient of the Jaccard loss along the given order of foreground flags [P] float (0/1)."""
    total = fg_sorted.sum()
    intersection = total - fg_sorted.cumsum(0)
    union = total + (1.0 - fg_sorted).cumsum(0)
    jaccard = 1.0 - intersection / union
    if fg_sorted.numel() > 1:
        jaccard = torch.cat([jaccard[:1], jaccard[1:] - jaccard[:-1]])
    return jaccard


def lovasz_softmax(probs: torch.Tensor, labels: torch.Tensor, ignore: int = 255,
                   classes: str | list[int] = "present") -> torch.Tensor:
    """Scalar mean Lovász-softmax loss over classes.

    probs [N,C] float class probabilities (rows sum to 1); labels [N] int64 class ids, ``ignore``
    marks points that take no part. classes: 'present' (classes with at least one valid point),
    'all' (every class; an absent class then contributes its largest probability, the Lovász
    extension against an empty foreground) or a list of class ids. Returns a zero that carries a
    gradient when no point (or no class) is left.
    """
    valid = labels != ignore
    p, y = probs[valid], labels[valid]
    if p.shape[0] == 0:
        return probs.sum() * 0.0
    wanted = list(range(probs.shape[1])) if classes in ("all", "present") else [int(c) for c in classes]
    losses = []
    for c in wanted:
        fg = (y == c).to(p.dtype)
        if classes == "present" and fg.sum() == 0:
            continue
        errors = (fg - p[:, c]).abs()
        errors_sorted, perm = torch.sort(errors, descending=True)
        losses.append(torch.dot(errors_sorted, lovasz_grad(fg[perm])))
    if not losses:
        return probs.sum() * 0.0
    return torch.stack(losses).mean()
