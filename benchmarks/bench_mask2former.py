"""Mask2Former on range images on one core, with the default (small ResNet) sizes: train
iterations/s (semantic, batch 4 at 32 x 1024 and batch 2 at the paper's 128 x 1812) and inference
frames/s (semantic, and panoptic with every query kept; full-resolution post-processing).
Targets hold a background mask, two thin poles, a sign and a traffic light per frame. Goal:
about 0.4 s per training step at 32 x 1024, batch 4."""

from __future__ import annotations

import torch

from benchmarks.common import best_of
from xdmap import labels
from xdmap.learn import range2d
from xdmap.learn.range2d import Mask2FormerParams


def _batch(b: int, h: int, w: int, task: str):
    """Random pixel_values [b,5,h,w] and the targets of a fixed layout scaled to the frame."""
    pixels = torch.randn(b, 5, h, w)
    sem = torch.zeros(b, h, w, dtype=torch.uint8)
    ins = torch.zeros(b, h, w, dtype=torch.int64)
    r0, r1 = h // 4, 3 * h // 4
    for i, (c, c0, c1, rows) in enumerate([(labels.POLE, w // 8, w // 8 + 1, (r0, r1)),
                                           (labels.POLE, w // 2, w // 2 + 2, (r0, r1)),
                                           (labels.TRAFFIC_SIGN, w // 3, w // 3 + 8, (r0, r0 + h // 8)),
                                           (labels.TRAFFIC_LIGHT, 3 * w // 4, 3 * w // 4 + 6, (r0, r0 + h // 6))]):
        sem[:, rows[0]:rows[1], c0:c1] = c
        ins[:, rows[0]:rows[1], c0:c1] = i + 1
    sem[:, 0, : w // 10] = labels.IGNORE
    return pixels, range2d.targets(sem, ins, torch.ones(b, h, w, dtype=torch.bool), task)


def _train_seconds(model, opt, weights, b: int, h: int, w: int, repeats: int) -> float:
    """Fastest of ``repeats`` semantic training steps (forward, the dense loss of
    xdmap.learn.mask_loss, backward, AdamW) in s."""
    pixels, (mask_labels, class_labels) = _batch(b, h, w, "semantic")

    def step():
        loss, _ = range2d.loss(model, pixels, mask_labels, class_labels, weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    model.train()
    return best_of(step, repeats)[0]


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    params = Mask2FormerParams()
    model = range2d.build_model(params, "semantic")
    n = sum(p.numel() for p in model.parameters())
    print(f"mask2former default: {params.backbone} hidden_sizes {list(params.hidden_sizes)}, "
          f"{n / 1e6:.2f} M parameters, {params.num_queries} queries, "
          f"{params.train_num_points or 'every labelled'} points, pixel CE weight {params.pixel_ce_weight}, 1 thread")
    opt = torch.optim.AdamW(range2d.param_groups(model, 1e-4, 0.1, 0.05))
    for b, h, w, repeats in ((4, 32, 1024, 5), (2, 128, 1812, 2)):
        t = _train_seconds(model, opt, range2d.loss_weights(params), b, h, w, repeats)
        print(f"  train semantic batch {b} at {h}x{w}: {1 / t:.2f} it/s ({t:.3f} s/step, {b / t:.1f} frames/s)")
    for h, w in ((32, 1024), (128, 1812)):
        pixels = torch.randn(1, 5, h, w)
        # panoptic with score_threshold 0: every query that is not "no object" goes through the
        # segment loop (the untrained model would keep none)
        for task, threshold in (("semantic", 0.5), ("panoptic", 0.0)):
            t, _ = best_of(lambda task=task, threshold=threshold: range2d.predict(model, pixels, task, threshold), 3)
            print(f"  inference {task} at {h}x{w}: {1 / t:.1f} frames/s ({1e3 * t:.0f} ms/frame, batch 1"
                  f"{', all queries kept' if task == 'panoptic' else ''})")
