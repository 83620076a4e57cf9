"""Per-frame NPZ archives: a writer that streams frame by frame and a reader (:class:`FrameStack`)
that inflates only the frames it is asked for, each checked for its dtype and shape.

labels.npz and inputs.npz (xdmap.render.labelset, xdmap.render.inputs) hold one member per
frame and array ("semantic/000012": the 13th frame's semantic image) beside the sequence-level
arrays, so that neither a writer nor a reader holds the sequence."""

from __future__ import annotations

import json
import operator
import zipfile
import zlib
from pathlib import Path
from typing import Iterable, cast

import numpy as np

from xdmap import io
from xdmap.artifacts.core import ArtifactError, check_keys, regular_file

_NPZ_META = "_artifact"

_UNREADABLE = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)  # what a damaged archive raises


def _member(name: str, k: int) -> str:
    return f"{name}/{k:06d}"


class FrameStack:
    """One per-frame array of an archive, read a frame at a time: ``stack[k]`` is the k-th
    frame's array, checked for its dtype and its shape (``frame_shape``) or length (``lengths``,
    for points). Iterates in frame order; ``shape`` is (frames, *frame_shape) as for a stacked array."""

    def __init__(self, archive: io.NpzMembers, name: str, dtype: str, count: int,
                 frame_shape: tuple[int, ...] | None = None, lengths: np.ndarray | None = None):
        self.archive, self.name, self.dtype, self.count = archive, name, np.dtype(dtype), count
        if (frame_shape is None) == (lengths is None):
            raise ValueError(f"{name}: a frame shape or per-frame lengths, exactly one")
        self.frame_shape, self.lengths = frame_shape, lengths
        for k in range(count):
            if _member(name, k) not in archive.names:
                raise ArtifactError(archive.path, _member(name, k), f"frame {k}'s {dtype} array", "no such array")

    @property
    def shape(self) -> tuple[int, ...]:
        if self.frame_shape is None:
            raise AttributeError(f"{self.name}: frames of points have no common shape")
        return (self.count, *self.frame_shape)

    def __len__(self) -> int:
        return self.count

    def __iter__(self):
        return (self[k] for k in range(self.count))

    def __getitem__(self, k: int) -> np.ndarray:
        k = operator.index(k)
        if not 0 <= k < self.count:
            raise IndexError(f"{self.archive.path}: frame {k} of {self.count}")
        name = _member(self.name, k)
        want = self.frame_shape if self.frame_shape is not None else (int(cast(np.ndarray, self.lengths)[k]),)
        try:
            a = self.archive.read(name)
        except _UNREADABLE as err:
            raise ArtifactError(self.archive.path, name, f"a readable {self.dtype} array", repr(err)) from err
        if a.dtype != self.dtype or a.shape != tuple(want):
            raise ArtifactError(self.archive.path, name, f"{self.dtype} of shape {tuple(want)}",
                                f"{a.dtype} of shape {a.shape}")
        return a


def frame_array(what: str, name: str, a, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """A frame's array as written: exactly the dtype and shape asked (no silent cast)."""
    a = np.asarray(a)
    if a.dtype != np.dtype(dtype) or a.shape != tuple(shape):
        raise ValueError(f"{what}: {name} is {a.dtype} of shape {a.shape} (expected {dtype} of shape {tuple(shape)})")
    return a


def write_frames(path: str | Path, identity: dict, frames: Iterable[tuple[int, dict[str, np.ndarray]]],
                  spec: dict[str, tuple[str, tuple[int, ...] | None]], lengths: str | None = None) -> int:
    """Stream (frame, {name: array}) pairs into an archive; spec: name -> (dtype, frame shape,
    or None for points, whose lengths agree and are recorded as ``point_offsets`` when
    ``lengths`` names one of them). Returns the frame count."""
    what = f"{identity['artifact']} {path}"
    numbers, offsets = [], [0]
    with io.npz_writer(path) as add:
        for k, (frame, arrays) in enumerate(frames):
            n = None if lengths is None else len(arrays[lengths])
            for name, (dtype, shape) in spec.items():
                add(_member(name, k), frame_array(f"{what} frame {frame}", name, arrays[name], dtype,
                                                   shape if shape is not None else (cast(int, n),)))
            numbers.append(int(frame))
            offsets.append(offsets[-1] + (n or 0))
        add("frames", np.array(numbers, np.int64))
        if lengths is not None:
            add("point_offsets", np.array(offsets, np.int64))
        add(_NPZ_META, np.array([json.dumps(identity, sort_keys=True)]))
    return len(numbers)


def open_frames(path: str | Path, kind: str, keys: tuple[str, ...], expect: dict,
                 small: dict[str, tuple[str, int]]) -> tuple[dict, dict, io.NpzMembers, dict[str, np.ndarray]]:
    """(the identity keys with image_shape, the whole record, the archive, its sequence-level
    arrays) after checking the kind, the identity asked for and each sequence-level array's
    dtype and dimensions."""
    regular_file(path, f"a {kind} archive (.npz)")
    try:
        archive = io.NpzMembers(path)
        record = archive.read(_NPZ_META) if _NPZ_META in archive.names else None
        identity = json.loads(str(record.reshape(-1)[0])) if record is not None else {}
    except (*_UNREADABLE, IndexError) as err:
        raise ArtifactError(path, "file", f"a readable NPZ {kind} archive", repr(err)) from err
    keyed = check_keys(path, kind, keys, identity, expect)
    shape = identity.get("image_shape")
    if not (isinstance(shape, list) and len(shape) == 2 and all(isinstance(v, int) and v > 0 for v in shape)):
        raise ArtifactError(path, "image_shape", "[rows, columns] of positive integers", repr(shape))
    arrays = {}
    for name, (dtype, ndim) in small.items():
        if name not in archive.names:
            raise ArtifactError(path, name, f"a {dtype} array with {ndim} dimension(s)", "no such array")
        try:
            a = archive.read(name)
        except _UNREADABLE as err:
            raise ArtifactError(path, name, f"a readable {dtype} array", repr(err)) from err
        if a.dtype != np.dtype(dtype) or a.ndim != ndim:
            raise ArtifactError(path, name, f"{dtype} with {ndim} dimension(s)", f"{a.dtype} of shape {a.shape}")
        arrays[name] = a
    return {**keyed, "image_shape": tuple(shape)}, identity, archive, arrays
