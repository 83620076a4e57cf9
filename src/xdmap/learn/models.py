"""The three tasks and their models behind one interface: build from a config section, a batch
loss on training samples, and predictions on one frame.

| task        | model                                    | sample      | prediction                  |
|-------------|------------------------------------------|-------------|-----------------------------|
| semantic2d  | Mask2Former, one mask per class          | RangeSample | [H,W] class                 |
| panoptic2d  | Mask2Former, one mask per thing instance | RangeSample | [H,W] class and instance id |
| semantic3d  | Cylinder3D                               | PointSample | [N] class per point         |
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from xdmap import labels
from xdmap.artifacts import ArtifactError
from xdmap.learn import checkpoint
from xdmap.learn.data import (INTENSITY, RANGE, X, Y, Z, AugmentParams, Normalisation, PointSample, RangeSample,
                              augment_points, augment_range, crop_range)
from xdmap.learn.diagnostics import PredictionDiagnostics
from xdmap.variants import TASKS

if TYPE_CHECKING:
    from transformers import Mask2FormerForUniversalSegmentation

    from xdmap.learn.cylinder3d import Cylinder3D, CylinderGrid
    from xdmap.learn.mask_loss import LossWeights

TASKS_2D = ("semantic2d", "panoptic2d")


def check_task(task: str) -> str:
    if task not in TASKS:
        raise ValueError(f"task: expected one of {TASKS}, found {task!r}")
    return task


@dataclass(frozen=True)
class InferenceParams:
    """Mask2Former's panoptic inference (training.inference): a query is kept when its top class
    is an object class with probability > score_threshold; its segment is dropped when the pixels
    it wins are < overlap_threshold x its own mask's (Mask2Former's object_mask_threshold 0.8 and
    overlap_threshold 0.8)."""

    score_threshold: float = 0.5
    overlap_threshold: float = 0.8

    @staticmethod
    def from_config(section: dict) -> "InferenceParams":
        """From the validated ``training.inference`` section (the schema fills its defaults)."""
        return InferenceParams(float(section["score_threshold"]), float(section["overlap_threshold"]))


def resolve_device(name: str) -> str:
    """training.device: auto (cuda when available, else cpu), cpu, or cuda (an error without CUDA)."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("training.device: 'cuda' asked for, but torch finds no CUDA device")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"training.device: expected auto, cpu or cuda, found {name!r}")
    return name


@dataclass(eq=False)
class RangeModel:
    """Mask2Former on normalised 5-channel range images (xdmap.learn.range2d); ``weights``: its
    loss's (xdmap.learn.mask_loss.LossWeights)."""

    task: str
    net: "Mask2FormerForUniversalSegmentation"
    norm: Normalisation
    weights: "LossWeights"
    device: str = "cpu"
    tile_columns: int = 0  # inference tile by tile at this width (range2d.predict); 0: whole frames

    @property
    def kind(self) -> str:
        """xdmap.learn.range2d's name of the task: semantic or panoptic."""
        return self.task.removesuffix("2d")

    @staticmethod
    def build(task: str, section: dict, norm: Normalisation, device: str = "cpu") -> "RangeModel":
        from xdmap.learn import range2d

        params = range2d.Mask2FormerParams.from_config(section)
        return RangeModel(task, range2d.build_model(params, task.removesuffix("2d")).to(device), norm,
                          range2d.loss_weights(params), device, params.tile_columns)

    def param_groups(self, lr: float, backbone_multiplier: float, weight_decay: float) -> list[dict]:
        from xdmap.learn import range2d

        return range2d.param_groups(self.net, lr, backbone_multiplier, weight_decay)

    def batch_loss(self, samples: list[RangeSample], rng: np.random.Generator, augment: AugmentParams,
                   crop_columns: int = 0):
        """The loss on augmented samples, each cropped to ``crop_columns`` columns around a
        labelled pixel (:func:`xdmap.learn.data.crop_range`; 0: whole frames)."""
        import torch

        from xdmap.learn import range2d

        batch = [augment_range(s, rng, augment) for s in samples]
        if crop_columns:
            batch = [crop_range(s, rng, crop_columns) for s in batch]
        x = torch.from_numpy(np.stack([self.norm.apply(s.channels, s.valid) for s in batch])).to(self.device)
        sem = torch.from_numpy(np.stack([s.semantic for s in batch]).astype(np.int64))
        inst = torch.from_numpy(np.stack([s.instance for s in batch]))
        valid = torch.from_numpy(np.stack([s.valid for s in batch]))
        masks, classes = range2d.targets(sem, inst, valid, self.kind)
        total, _ = range2d.loss(self.net, x, [m.to(self.device) for m in masks], [c.to(self.device) for c in classes],
                                self.weights)
        return total

    def predict(self, channels: np.ndarray, valid: np.ndarray, inference: InferenceParams | None = None,
                diagnostics: "PredictionDiagnostics | None" = None) -> tuple[np.ndarray, np.ndarray]:
        """(semantic [H,W] uint8, instance [H,W] int32) of one frame's raw channels [5,H,W]; no-return
        pixels are predicted like any other (the metrics skip them). ``diagnostics`` collects the
        query scores and predicted pixels."""
        import torch

        from xdmap.learn import range2d

        inference = inference or InferenceParams()
        x = torch.from_numpy(self.norm.apply(channels, valid)[None]).to(self.device)
        sem, inst = range2d.predict(self.net, x, self.kind, inference.score_threshold, inference.overlap_threshold,
                                    None if diagnostics is None else diagnostics.add_queries, self.tile_columns)
        if diagnostics is not None:
            diagnostics.add_pixels(sem[0][valid])
        return sem[0], inst[0]


def point_features(grid, xyz: np.ndarray, intensity: np.ndarray, norm: Normalisation) -> np.ndarray:
    """Cylinder3D's 9 point features (xdmap.learn.cylinder3d.CylinderGrid.features) with rho, z, x,
    y and intensity standardised by the training statistics of range, z, x, y and intensity."""
    f = np.asarray(grid.features(xyz, intensity), np.float32).copy()
    for col, ch in ((3, RANGE), (5, Z), (6, X), (7, Y), (8, INTENSITY)):
        f[:, col] = (f[:, col] - norm.mean[ch]) / norm.std[ch]
    return f


@dataclass(eq=False)
class PointModel:
    """Cylinder3D on the points of a scan (xdmap.learn.cylinder3d)."""

    net: "Cylinder3D"
    grid: "CylinderGrid"
    norm: Normalisation
    device: str = "cpu"
    task: str = "semantic3d"

    @staticmethod
    def build(section: dict, norm: Normalisation, device: str = "cpu") -> "PointModel":
        from xdmap.learn import cylinder3d

        net = cylinder3d.model_from_config(section).to(device)
        return PointModel(net, net.params.grid, norm, device)

    def param_groups(self, lr: float, backbone_multiplier: float, weight_decay: float) -> list[dict]:
        return [{"params": [p for p in self.net.parameters() if p.requires_grad], "lr": lr}]

    def _tensors(self, samples: list[PointSample]):
        import torch

        feats, vox, batch = [], [], []
        for b, s in enumerate(samples):
            feats.append(point_features(self.grid, s.xyz, s.intensity, self.norm))
            vox.append(np.asarray(self.grid.voxelize(s.xyz), np.int64))
            batch.append(np.full(len(s.xyz), b, np.int64))
        t = [torch.from_numpy(np.concatenate(a)).to(self.device) for a in (feats, vox, batch)]
        return t[0], t[1], t[2], len(samples)

    def batch_loss(self, samples: list[PointSample], rng: np.random.Generator, augment: AugmentParams):
        import torch

        from xdmap.learn import cylinder3d

        batch = [augment_points(s, rng, augment) for s in samples]
        logits = self.net(*self._tensors(batch))
        target = torch.from_numpy(np.concatenate([s.semantic for s in batch]).astype(np.int64)).to(self.device)
        return cylinder3d.loss(logits, target, ignore=labels.IGNORE)

    def predict(self, xyz: np.ndarray, intensity: np.ndarray) -> np.ndarray:
        """[N] uint8 class of every point of a scan."""
        import torch

        self.net.eval()
        with torch.no_grad():
            logits = self.net(*self._tensors([PointSample(np.asarray(xyz, np.float32),
                                                          np.asarray(intensity, np.float32),
                                                          np.zeros(len(xyz), np.uint8))]))
        return logits.argmax(dim=1).cpu().numpy().astype(np.uint8)


Model = RangeModel | PointModel
"""A trained or trainable model of any task."""

BUILDERS: dict[str, Callable[[dict, Normalisation, str], Model]] = {
    "semantic2d": lambda section, norm, device: RangeModel.build("semantic2d", section, norm, device),
    "panoptic2d": lambda section, norm, device: RangeModel.build("panoptic2d", section, norm, device),
    "semantic3d": lambda section, norm, device: PointModel.build(section, norm, device),
}
"""task -> the builder of its model from (model config section, normalisation, device)."""


def build(task: str, section: dict, norm: Normalisation, device: str = "cpu") -> Model:
    """A fresh model of ``task`` (weights initialised from torch's current seed)."""
    return BUILDERS[check_task(task)](section, norm, device)


def load(path: str | Path, device: str = "cpu", **expect: str) -> tuple[dict, Model]:
    """(identity {task, variant, seed}, the model in eval mode) of a model.pt: the checkpoint's
    record, the model built from its config section, then its weights loaded."""
    record = checkpoint.read_model(path, device, **expect)
    try:
        model = build(record.task, record.section, record.normalisation, device)
    except (KeyError, TypeError, ValueError) as err:
        raise ArtifactError(path, "model", f"a model section that builds a {record.task} model", repr(err)[:300]) from err
    return record.identity, checkpoint.load_weights(path, model, record)
