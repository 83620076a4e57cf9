"""The training loop shared by every model: a fixed number of steps, AdamW, a schedule, periodic
checkpoints that a killed job resumes from, and a loss curve.

Determinism: every step draws its batch and its augmentations from random streams named by
(seed, step) (:func:`xdmap.seeding.rng`) and reseeds torch from them, so step k does the same
work whether the job ran from the start or resumed; with one thread on CPU the final weights are
bit-identical (a test kills a job and compares). Resume state (model, optimiser, schedule, loss
history) is written atomically every ``checkpoint_every`` steps to a file beside the model
folder and removed when training ends.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from xdmap import io, seeding
from xdmap.learn import checkpoint

if TYPE_CHECKING:
    import torch

log = logging.getLogger(__name__)

SCHEDULES = ("onecycle", "poly", "constant")


@dataclass(frozen=True)
class TrainParams:
    """steps: optimiser steps (fixed across variants); batch_size: samples per step; lr: base
    learning rate; backbone_multiplier: factor on the backbone's lr (Mask2Former); weight_decay:
    AdamW's; schedule: onecycle (cosine, peak at warmup_steps), poly (power 0.9 after a linear
    warmup, Mask2Former's) or constant; checkpoint_every: steps between resume checkpoints."""

    steps: int = 200
    batch_size: int = 4
    lr: float = 1e-3
    backbone_multiplier: float = 1.0
    weight_decay: float = 0.05
    schedule: str = "onecycle"
    warmup_steps: int = 20
    checkpoint_every: int = 50
    log_every: int = 10
    epochs: float | None = None

    def __post_init__(self):
        if self.schedule not in SCHEDULES:
            raise ValueError(f"training schedule: expected one of {SCHEDULES}, found {self.schedule!r}")
        if self.steps < 1 or self.batch_size < 1 or self.checkpoint_every < 1:
            raise ValueError(f"training: steps, batch_size and checkpoint_every must be >= 1, found {self}")

    @staticmethod
    def from_config(section: dict) -> "TrainParams":
        keys = {f for f in TrainParams.__dataclass_fields__}
        return TrainParams(**{k: v for k, v in section.items() if k in keys})

    def for_frames(self, n_full_rate: int) -> "TrainParams":
        """With ``epochs`` set, the steps that make that many passes over the training frames at
        the full frame rate (the same count for every variant of a config, so a lower rate still
        means fewer distinct samples, not fewer steps); else unchanged."""
        if self.epochs is None:
            return self
        return dataclasses.replace(self, steps=max(1, math.ceil(self.epochs * n_full_rate / self.batch_size)))


def lr_factor(step: int, params: TrainParams) -> float:
    """Multiplier of the base lr at a step (0-based)."""
    n, w = params.steps, min(params.warmup_steps, params.steps - 1)
    if params.schedule == "constant":
        return 1.0
    if params.schedule == "poly":
        if step < w:
            return (step + 1) / (w + 1)
        return (1.0 - (step - w) / max(n - w, 1)) ** 0.9
    # onecycle: linear warm-up from 4 % to the peak, then cosine down to ~0
    if step < w:
        return 0.04 + 0.96 * step / max(w, 1)
    return 0.5 * (1.0 + math.cos(math.pi * (step - w) / max(n - w, 1))) + 1e-4


def step_rng(seed: int, what: str, step: int) -> np.random.Generator:
    return seeding.rng(seed, what, step)


def fit(model, groups: list[dict], batch_loss: Callable[[int], "torch.Tensor"], params: TrainParams, seed: int,
        state: Path, device: str = "cpu", fingerprint: str = "") -> list[dict]:
    """Train ``model`` for params.steps steps of ``batch_loss(step)`` (a scalar loss tensor on a
    batch that the callable draws from the step's streams); resume from ``state`` if it exists
    and was written by the same run (steps, seed and ``fingerprint``, a digest of what else the
    run depends on); a state of another run is logged and replaced. Returns the loss history
    [{step, loss, lr, seconds}]."""
    import torch

    opt = torch.optim.AdamW(groups, lr=params.lr, weight_decay=params.weight_decay)
    base = [g["lr"] for g in opt.param_groups]
    start, history = 0, []
    saved = checkpoint.load_torch(state, device, "a training resume state (resume.pt)") if state.is_file() else None
    mine = {"steps": params.steps, "seed": seed, "fingerprint": fingerprint}
    if saved is not None and {k: saved.get(k) for k in mine} != mine:
        log.warning("%s: resume state of another run (steps %s, seed %s, fingerprint %s; this run %s): starting over",
                    state, saved.get("steps"), saved.get("seed"), saved.get("fingerprint"), mine)
        saved = None
    if saved is not None:
        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        start, history = int(saved["step"]), list(saved["history"])
        log.info("resumed from %s at step %d of %d", state, start, params.steps)
    model.train()
    t0 = time.perf_counter()
    for step in range(start, params.steps):
        factor = lr_factor(step, params)
        for g, lr in zip(opt.param_groups, base):
            g["lr"] = lr * factor
        torch.manual_seed(int(step_rng(seed, "torch", step).integers(2**62)))
        loss = batch_loss(step)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"training diverged at step {step + 1}: loss {value}")
        history.append({"step": step + 1, "loss": value, "lr": base[0] * factor,
                        "seconds": round(time.perf_counter() - t0, 3)})
        if (step + 1) % params.log_every == 0 or step + 1 == params.steps:
            recent = [h["loss"] for h in history[-params.log_every:]]
            log.info("step %d/%d loss %.4f (mean of last %d) lr %.2e, %.2f s/step", step + 1, params.steps,
                     float(np.mean(recent)), len(recent), base[0] * factor,
                     (time.perf_counter() - t0) / (step + 1 - start))
        if (step + 1) % params.checkpoint_every == 0 and step + 1 < params.steps:
            with io.atomic_path(state) as tmp:
                torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step + 1,
                            "history": history, **mine}, tmp)
    return history


def loss_curve_figure(history: list[dict], title: str):
    """The loss per step and its running mean over 10 % of the steps."""
    from matplotlib.figure import Figure

    steps = np.array([h["step"] for h in history])
    loss = np.array([h["loss"] for h in history])
    k = max(len(loss) // 10, 1)
    smooth = np.convolve(loss, np.ones(k) / k, mode="valid")
    fig = Figure(figsize=(6, 3.2))
    ax = fig.add_subplot()
    ax.plot(steps, loss, lw=0.6, alpha=0.5, label="loss")
    ax.plot(steps[k - 1:], smooth, lw=1.5, label=f"mean of {k}")
    ax.set_xlabel("step")
    ax.set_ylabel("training loss")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
