"""A variant's pseudo labels of one sequence in memory and on disk (labels.npz): per rendered
frame the range-image labels and the labels of every point of the raw scan. Written a frame at a
time by the renderers (:func:`write_labels`) and read a frame at a time by the trainers, the
quality and the exports (:func:`load_labels`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from xdmap.artifacts import ArtifactError
from xdmap.artifacts.frames import FrameStack, open_frames, write_frames


@dataclass(frozen=True, eq=False)
class FrameLabels:
    """One rendered frame's labels: semantic [H,W] uint8, instance [H,W] uint32,
    semantic_undilated [H,W] uint8, and per point of the raw scan, in its order,
    point_semantic [N] uint8 and point_instance [N] uint32."""

    semantic: np.ndarray
    instance: np.ndarray
    semantic_undilated: np.ndarray
    point_semantic: np.ndarray
    point_instance: np.ndarray


@dataclass(frozen=True, eq=False)
class SequenceLabels:
    """One variant's labels of one sequence (labels.npz), F rendered frames of H x W:

    frames              [F] int64
    semantic            [F][H,W] uint8   range-image labels (255: ignore, outside the camera view)
    instance            [F][H,W] uint32  element id (XD-MAP) or detection id + 1 (baselines), 0 = none
    semantic_undilated  [F][H,W] uint8   XD-MAP without the dilation (zeros for baselines)
    point_offsets       [F+1] int64      frame k has point_offsets[k+1] - point_offsets[k] points
    point_semantic      [F][N_k] uint8, point_instance [F][N_k] uint32: per point of the raw scan, in its order

    Indexed by frame position: a stacked array or list in memory, a :class:`FrameStack` when
    loaded (each frame read when asked for).
    """

    variant: str
    sequence: str
    frames: np.ndarray
    semantic: Any
    instance: Any
    semantic_undilated: Any
    point_offsets: np.ndarray
    point_semantic: Any
    point_instance: Any

    def __post_init__(self):
        F = len(self.frames)
        shapes = {tuple(self.semantic.shape), tuple(self.instance.shape), tuple(self.semantic_undilated.shape)}
        if len(shapes) != 1 or self.semantic.shape[0] != F or len(self.point_offsets) != F + 1:
            raise ValueError(f"labels {self.variant} {self.sequence}: arrays disagree: {F} frames, images "
                             f"{sorted(shapes)}, {len(self.point_offsets)} offsets (expected F, [F,H,W] and F + 1)")
        if len(self.point_semantic) != F or len(self.point_instance) != F:
            raise ValueError(f"labels {self.variant} {self.sequence}: {len(self.point_semantic)} and "
                             f"{len(self.point_instance)} frames of point labels for {F} frames")
        if not isinstance(self.point_semantic, FrameStack):  # in memory: check every frame now
            counts = [len(p) for p in self.point_semantic]
            if counts != [len(p) for p in self.point_instance] or counts != np.diff(self.point_offsets).tolist():
                raise ValueError(f"labels {self.variant} {self.sequence}: point labels per frame disagree with the "
                                 f"offsets ({np.diff(self.point_offsets).tolist()[:5]}...)")

    @property
    def image_shape(self) -> tuple[int, int]:
        return tuple(self.semantic.shape[1:])

    @property
    def point_counts(self) -> np.ndarray:
        return np.diff(self.point_offsets)

    def points(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(semantic [N], instance [N]) of the k-th rendered frame's points."""
        return self.point_semantic[k], self.point_instance[k]

    def frame_labels(self, k: int) -> FrameLabels:
        return FrameLabels(self.semantic[k], self.instance[k], self.semantic_undilated[k], *self.points(k))

    def index(self, frame: int) -> int:
        """Position of a frame among the rendered ones."""
        hits = np.flatnonzero(self.frames == frame)
        if len(hits) == 0:
            raise KeyError(f"labels {self.variant} {self.sequence}: frame {frame} was not rendered")
        return int(hits[0])

    @staticmethod
    def from_frames(variant: str, sequence: str, image_shape: tuple[int, int],
                    rendered: Iterable[tuple[int, FrameLabels]]) -> "SequenceLabels":
        """In memory, from (frame, labels) pairs in order (small sequences; files stream: write_labels)."""
        frames, parts = [], []
        for frame, labels in rendered:
            frames.append(int(frame))
            parts.append(labels)
        H, W = image_shape

        def stack(name: str, dtype: str) -> np.ndarray:
            return np.array([getattr(p, name) for p in parts], dtype).reshape(len(parts), H, W)

        return SequenceLabels(variant, sequence, np.array(frames, np.int64), stack("semantic", "uint8"),
                              stack("instance", "uint32"), stack("semantic_undilated", "uint8"),
                              np.cumsum([0] + [len(p.point_semantic) for p in parts]).astype(np.int64),
                              [np.asarray(p.point_semantic, np.uint8) for p in parts],
                              [np.asarray(p.point_instance, np.uint32) for p in parts])


def _label_spec(image_shape: tuple[int, int]) -> dict[str, tuple[str, tuple[int, ...] | None]]:
    return {"semantic": ("uint8", image_shape), "instance": ("uint32", image_shape),
            "semantic_undilated": ("uint8", image_shape), "point_semantic": ("uint8", None),
            "point_instance": ("uint32", None)}


def write_labels(path: str | Path, variant: str, sequence: str, image_shape: tuple[int, int],
                 rendered: Iterable[tuple[int, FrameLabels]]) -> int:
    """labels.npz from (frame, labels) pairs, streamed: one frame in memory at a time. Each array
    must have the dtype and shape of :class:`SequenceLabels` (ValueError naming it otherwise,
    and no file is left). Returns the frame count."""
    shape = tuple(int(v) for v in image_shape)
    identity = {"artifact": "labels", "variant": variant, "sequence": sequence, "image_shape": list(shape)}
    names = [field.name for field in dataclasses.fields(FrameLabels)]
    return write_frames(path, identity, ((f, {n: getattr(lab, n) for n in names}) for f, lab in rendered),
                         _label_spec(shape), lengths="point_semantic")


def save_labels(path: str | Path, labels: SequenceLabels) -> None:
    write_labels(path, labels.variant, labels.sequence, labels.image_shape,
                 ((f, labels.frame_labels(k)) for k, f in enumerate(labels.frames)))


def load_labels(path: str | Path, **expect: str) -> SequenceLabels:
    """The labels with their frame and point counts checked; each frame is read when indexed."""
    keys, _, archive, small = open_frames(path, "labels", ("variant", "sequence"), expect,
                                           {"frames": ("int64", 1), "point_offsets": ("int64", 1)})
    F, offsets = len(small["frames"]), small["point_offsets"]
    if len(offsets) != F + 1 or offsets[0] != 0 or (np.diff(offsets) < 0).any():
        raise ArtifactError(path, "point_offsets", f"{F + 1} non-decreasing offsets from 0", f"{len(offsets)} offsets")
    stacks = {name: FrameStack(archive, name, dtype, F, frame_shape=shape,
                               lengths=np.diff(offsets) if shape is None else None)
              for name, (dtype, shape) in _label_spec(keys["image_shape"]).items()}
    try:
        return SequenceLabels(keys["variant"], keys["sequence"], small["frames"], point_offsets=offsets, **stacks)
    except ValueError as err:
        raise ArtifactError(path, "arrays", "consistent frame and point counts", str(err)) from err
