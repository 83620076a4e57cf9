"""Training data of one variant (architecture section 7): the network inputs and the variant's labels on
its training frames, the input normalisation, and the augmentations.

- Training frames are the frames the variant's labels hold (its training frames at its sampling
  rate, plus the evaluated test frames) that the split marks train. A lower rate means fewer
  distinct samples; the number of steps is fixed elsewhere (:mod:`xdmap.learn.train`).
- 2D samples are range images: the 5 input channels (range, x, y, z, intensity) of
  :mod:`xdmap.render.range_image`, deskewed or not as the variant says (the inputs of the
  variant's ``mc`` folder), with the variant's range-image labels. Pixels without a return take
  no part in a loss: their label becomes ignore (255), as the metrics score only returns.
- 3D samples are the raw points of a scan, deskewed by the same :func:`xdmap.motion.scan_at_reference`
  that made the network inputs, with the variant's per-point labels.
- Normalisation: per-channel mean and standard deviation over the valid pixels of the training
  frames, saved with the model; 3D uses the same statistics for its range, x, y, z, intensity.
- Augmentations (no RGB ones; there is no colour): a random yaw rotation, as a column roll that
  wraps at the seam with the same rotation applied to the x, y channels (and to the points); a
  mirror y -> -y, which is a column flip (column c <-> W-1-c, see
  :meth:`SphericalLidar.column_azimuth`); and point dropout. 2D training may crop each sample to
  a band of columns around a labelled pixel (:func:`crop_range`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.drive import RawDrive
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.inputs import NetworkInputs
from xdmap.render.labelset import SequenceLabels
from xdmap.split import TRAIN

log = logging.getLogger(__name__)

RANGE, X, Y, Z, INTENSITY = range(5)


class TrainingDataError(ValueError):
    """The training data of a variant is empty or its parts disagree."""


def training_frames(rendered: SequenceLabels, split: pd.DataFrame) -> np.ndarray:
    """[F] int64 frames of a sequence that a variant trains on: rendered and split 'train'."""
    train = set(split.loc[split["split"] == TRAIN, "frame"].astype(int))
    return np.array([f for f in rendered.frames.astype(int) if f in train], np.int64)


def evaluated_frames(split: pd.DataFrame) -> np.ndarray:
    """[F] int64 evaluated test frames of a sequence (every eval_every-th test frame)."""
    return np.sort(split.loc[split["evaluate"].astype(bool), "frame"].to_numpy(np.int64))


# ------------------------------------------------------------------------------------ normalisation

@dataclass(frozen=True)
class Normalisation:
    """Per-channel statistics of the inputs (range, x, y, z, intensity) over valid training pixels."""

    mean: tuple[float, ...]
    std: tuple[float, ...]

    def apply(self, channels: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """[..., 5, H, W] float32 normalised channels, 0 where no return (valid [..., H, W])."""
        mean = np.asarray(self.mean, np.float32).reshape(-1, 1, 1)
        std = np.asarray(self.std, np.float32).reshape(-1, 1, 1)
        out = (np.asarray(channels, np.float32) - mean) / std
        return np.where(np.expand_dims(valid, -3), out, 0.0).astype(np.float32)

    def to_dict(self) -> dict:
        return {"channels": ["range", "x", "y", "z", "intensity"], "mean": list(self.mean), "std": list(self.std)}

    @staticmethod
    def from_dict(d: dict) -> "Normalisation":
        return Normalisation(tuple(float(v) for v in d["mean"]), tuple(float(v) for v in d["std"]))


def channel_statistics(parts: list[tuple[NetworkInputs, np.ndarray]]) -> Normalisation:
    """Mean and std per channel over the valid pixels of the given (inputs, frames) pairs,
    accumulated in float64 frame by frame in a fixed order (deterministic)."""
    n, s, ss = 0, np.zeros(5), np.zeros(5)
    for inputs, frames in parts:
        for k in positions(inputs.frames, frames, inputs.sequence):
            v = inputs.valid[k]
            x = inputs.channels[k][:, v].astype(np.float64)
            n += x.shape[1]
            s += x.sum(axis=1)
            ss += (x * x).sum(axis=1)
    if n == 0:
        raise TrainingDataError("normalisation: no valid pixel in the training frames")
    mean = s / n
    std = np.sqrt(np.maximum(ss / n - mean * mean, 0.0))
    return Normalisation(tuple(mean.tolist()), tuple(np.where(std > 1e-6, std, 1.0).tolist()))


def positions(have: np.ndarray, want, what: str) -> np.ndarray:
    """[len(want)] int64 positions of the frames ``want`` among ``have``; an error names the missing."""
    index = {int(f): k for k, f in enumerate(have)}
    missing = [int(f) for f in want if int(f) not in index]
    if missing:
        raise TrainingDataError(f"{what}: frames {missing[:5]} are not in the inputs or labels ({len(missing)} missing)")
    return np.array([index[int(f)] for f in want], np.int64)


# ------------------------------------------------------------------------------------ augmentation

@dataclass(frozen=True)
class AugmentParams:
    """yaw: random rotation about z; mirror: y -> -y with probability 1/2; point_dropout: share of
    returns (points) removed."""

    yaw: bool = True
    mirror: bool = True
    point_dropout: float = 0.1

    @staticmethod
    def from_config(section: dict) -> "AugmentParams":
        return AugmentParams(bool(section["yaw"]), bool(section["mirror"]), float(section["point_dropout"]))


def _rotate_xy(x: np.ndarray, y: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(angle), np.sin(angle)
    return c * x - s * y, s * x + c * y


@dataclass(frozen=True, eq=False)
class RangeSample:
    """channels [5,H,W] float32 (raw units), valid [H,W] bool, semantic [H,W] uint8 (255 ignore,
    also where no return), instance [H,W] int64 (0 none)."""

    channels: np.ndarray
    valid: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray


def augment_range(sample: RangeSample, rng: np.random.Generator, params: AugmentParams) -> RangeSample:
    """The augmentations above on a range image. A roll by s columns turns the scene by
    -2*pi*s/W about z (column azimuth pi - 2*pi*(c + 0.5)/W), so x, y turn with it."""
    ch, valid, sem, inst = sample.channels.copy(), sample.valid.copy(), sample.semantic.copy(), sample.instance.copy()
    W = ch.shape[-1]
    if params.yaw:
        shift = int(rng.integers(W))
        ch, valid, sem, inst = (np.roll(a, shift, axis=-1) for a in (ch, valid, sem, inst))
        ch[X], ch[Y] = _rotate_xy(ch[X], ch[Y], -2.0 * np.pi * shift / W)
    if params.mirror and rng.random() < 0.5:
        ch, valid, sem, inst = (np.ascontiguousarray(a[..., ::-1]) for a in (ch, valid, sem, inst))
        ch[Y] = -ch[Y]
    if params.point_dropout > 0:
        drop = valid & (rng.random(valid.shape) < params.point_dropout)
        ch[:, drop] = 0.0
        valid = valid & ~drop
        sem = np.where(drop, labels.IGNORE, sem).astype(np.uint8)
        inst = np.where(drop, 0, inst)
    ch[:, ~valid] = 0.0
    return RangeSample(ch.astype(np.float32), valid, sem, inst)


def crop_range(sample: RangeSample, rng: np.random.Generator, columns: int) -> RangeSample:
    """``columns`` columns of a range image (wrapping at the seam), centred on one labelled pixel:
    a class drawn uniformly among the classes the frame's labels hold (background included),
    then one of its pixels uniformly; a frame without a labelled pixel is cropped at a uniform
    column. One rule for every label set: where the labels are is a property of each set, and
    the draw is the same (issue 22). ``columns`` >= the width keeps the whole frame."""
    W = sample.semantic.shape[-1]
    if columns >= W:
        return sample
    labelled = sample.semantic != labels.IGNORE
    classes = np.unique(sample.semantic[labelled])
    if len(classes):
        c = classes[int(rng.integers(len(classes)))]
        cols = np.nonzero(sample.semantic == c)[1]
        centre = int(cols[int(rng.integers(len(cols)))])
    else:
        centre = int(rng.integers(W))
    take = (centre - columns // 2 + np.arange(columns)) % W
    return RangeSample(np.ascontiguousarray(sample.channels[..., take]), np.ascontiguousarray(sample.valid[:, take]),
                       np.ascontiguousarray(sample.semantic[:, take]), np.ascontiguousarray(sample.instance[:, take]))


@dataclass(frozen=True, eq=False)
class PointSample:
    """xyz [N,3] float32 (m, LiDAR frame), intensity [N] float32, semantic [N] uint8 (255 ignore)."""

    xyz: np.ndarray
    intensity: np.ndarray
    semantic: np.ndarray


def augment_points(sample: PointSample, rng: np.random.Generator, params: AugmentParams) -> PointSample:
    """The same augmentations on points: a yaw rotation, a mirror y -> -y, and point dropout."""
    xyz, inten, sem = sample.xyz.astype(np.float32).copy(), sample.intensity, sample.semantic
    if params.yaw:
        xyz[:, 0], xyz[:, 1] = _rotate_xy(xyz[:, 0], xyz[:, 1], float(rng.uniform(-np.pi, np.pi)))
    if params.mirror and rng.random() < 0.5:
        xyz[:, 1] = -xyz[:, 1]
    if params.point_dropout > 0:
        keep = rng.random(len(xyz)) >= params.point_dropout
        xyz, inten, sem = xyz[keep], inten[keep], sem[keep]
    return PointSample(xyz, np.asarray(inten, np.float32), np.asarray(sem, np.uint8))


# ------------------------------------------------------------------------------------ the datasets

class RangeSet:
    """The range-image samples of a variant: (inputs, labels, frames) per sequence, in order."""

    def __init__(self, parts: list[tuple[NetworkInputs, SequenceLabels, np.ndarray]]):
        self.items: list[tuple[int, int, int]] = []  # (part, input position, label position)
        self.parts = parts
        for p, (inputs, rendered, frames) in enumerate(parts):
            if inputs.channels.shape[2:] != rendered.semantic.shape[1:]:
                raise TrainingDataError(f"{inputs.sequence}: inputs are {inputs.channels.shape[2:]} and labels "
                                        f"{rendered.semantic.shape[1:]} (expected the same image size)")
            a = positions(inputs.frames, frames, f"inputs {inputs.sequence}")
            b = positions(rendered.frames, frames, f"labels {rendered.variant} {rendered.sequence}")
            self.items += [(p, int(i), int(j)) for i, j in zip(a, b)]

    def __len__(self) -> int:
        return len(self.items)

    def frame_key(self, k: int) -> tuple[str, int]:
        p, i, _ = self.items[k]
        inputs = self.parts[p][0]
        return inputs.sequence, int(inputs.frames[i])

    def class_pixels(self, n_classes: int) -> np.ndarray:
        """[n_classes] int64 labelled pixels (with a return, not ignore) of each class over every
        sample, counted frame by frame."""
        counts = np.zeros(n_classes, np.int64)
        for p, i, j in self.items:
            inputs, rendered, _ = self.parts[p]
            sem = rendered.semantic[j][inputs.valid[i]]
            counts += np.bincount(sem[sem != labels.IGNORE].astype(np.int64), minlength=n_classes)[:n_classes]
        return counts

    def sample(self, k: int) -> RangeSample:
        p, i, j = self.items[k]
        inputs, rendered, _ = self.parts[p]
        valid = inputs.valid[i]
        sem = np.where(valid, rendered.semantic[j], labels.IGNORE).astype(np.uint8)
        inst = np.where(valid, rendered.instance[j], 0).astype(np.int64)
        return RangeSample(inputs.channels[i].astype(np.float32), valid.copy(), sem, inst)


class PointSet:
    """The point samples of a variant: scans deskewed (or not) as the variant says, with its labels."""

    def __init__(self, parts: list[tuple[RawDrive, PoseTrack, SequenceLabels, np.ndarray]], motion_compensation: bool):
        self.parts, self.mc = parts, motion_compensation
        self.items: list[tuple[int, int, int]] = []  # (part, frame, label position)
        for p, (drive, _, rendered, frames) in enumerate(parts):
            pos = positions(rendered.frames, frames, f"labels {rendered.variant} {rendered.sequence}")
            self.items += [(p, int(f), int(j)) for f, j in zip(frames, pos)]

    def __len__(self) -> int:
        return len(self.items)

    def frame_key(self, k: int) -> tuple[str, int]:
        p, f, _ = self.items[k]
        return self.parts[p][0].meta.sequence, f

    def sample(self, k: int) -> PointSample:
        p, frame, j = self.items[k]
        drive, track, rendered, _ = self.parts[p]
        scan = drive.scan(frame)
        xyz = scan_at_reference(drive, frame, track, self.mc, scan)
        sem, _ = rendered.points(j)
        if len(sem) != len(xyz):
            raise TrainingDataError(f"labels {rendered.variant} {rendered.sequence} frame {frame}: {len(sem)} point "
                                    f"labels for a scan of {len(xyz)} points")
        return PointSample(np.asarray(xyz, np.float32), np.asarray(scan.intensity, np.float32), sem.copy())
