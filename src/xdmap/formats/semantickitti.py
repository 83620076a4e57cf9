"""SemanticKITTI, as semantic-kitti-api and Cylinder3D's loaders read it.

    velodyne/{frame:06d}.bin   float32 [N,4] x, y, z, intensity: the scan, LiDAR frame
    labels/{frame:06d}.label   uint32 [N]: semantic (raw id) in the lower 16 bits, instance upper 16
    xdmap.yaml                 the label map, keyed as semantic-kitti-api reads it:
        labels, color_map (BGR), content   keyed by raw id (the ids in the .label files)
        learning_map                       raw id -> learned id, for every raw id in the files
        learning_map_inv                   learned id -> raw id, one entry per learned class
        learning_ignore                    keyed by *learned* id; learned 0 is the ignored one

The raw ids are ours (xdmap.labels: 0 background, 1 pole, 2 traffic light, 3 traffic sign,
255 ignore). Under the SemanticKITTI convention learned class 0 is "unlabeled" and ignored,
so ignore (255, outside a baseline's camera view) learns as 0 and stays out of every loss and
IoU, while background is a trained class (learned 1) like the three objects (2, 3, 4).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np
import yaml

from xdmap import io, labels

# raw id -> learned id: ignore first (learned 0), then background and the three classes in order
LEARNING_MAP = {labels.IGNORE: 0, **{c: k + 1 for k, c in enumerate((labels.BACKGROUND, *labels.OBJECT_CLASSES))}}


def pack_label(semantic: np.ndarray, instance: np.ndarray) -> np.ndarray:
    """[N] uint32 labels: instance << 16 | semantic; instance ids must fit 16 bits."""
    instance = np.asarray(instance)
    if instance.size and int(instance.max()) > 0xFFFF:
        raise ValueError(f"instance id {int(instance.max())} does not fit the 16 bits of a SemanticKITTI label "
                         "(expected <= 65535)")
    return (instance.astype(np.uint32) << 16) | np.asarray(semantic).astype(np.uint32)


def unpack_label(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(semantic [N] uint16, instance [N] uint16) of packed labels."""
    raw = np.asarray(raw, np.uint32)
    return (raw & 0xFFFF).astype(np.uint16), (raw >> 16).astype(np.uint16)


def class_counts(point_semantic: Iterable[np.ndarray]) -> np.ndarray:
    """[256] int64 points per raw class, counted frame by frame over ``point_semantic`` (one [N]
    array per frame, as a stream: no frame is kept)."""
    counts = np.zeros(256, np.int64)
    for part in point_semantic:
        counts += np.bincount(np.asarray(part, np.int64), minlength=256)[:256]
    return counts


def label_map(counts: np.ndarray) -> dict:
    """The yaml's contents; ``content`` is each raw class's share of the points, from the [256]
    points per raw class (:func:`class_counts`)."""
    total = max(int(counts.sum()), 1)
    return {
        "name": "xdmap",
        "labels": {c: labels.class_name(c) for c in labels.CLASSES},
        "color_map": {c: list(labels.CLASSES[c][1][::-1]) for c in labels.CLASSES},  # BGR
        "content": {c: float(counts[c] / total) for c in labels.CLASSES},
        "learning_map": dict(LEARNING_MAP),
        "learning_map_inv": {learned: raw for raw, learned in sorted(LEARNING_MAP.items(), key=lambda kv: kv[1])},
        "learning_ignore": {learned: learned == 0 for learned in sorted(LEARNING_MAP.values())},
    }


def write_frame(out: Path, frame: int, points: np.ndarray, semantic: np.ndarray, instance: np.ndarray) -> None:
    """One frame: points [N,4] float32 (x, y, z, intensity) and its labels, atomically."""
    with io.atomic_path(out / "velodyne" / f"{frame:06d}.bin") as tmp:
        np.ascontiguousarray(points, dtype="<f4").tofile(tmp)
    with io.atomic_path(out / "labels" / f"{frame:06d}.label") as tmp:
        pack_label(semantic, instance).astype("<u4").tofile(tmp)


def write_label_map(out: Path, counts: np.ndarray) -> None:
    """xdmap.yaml from the points per raw class (:func:`class_counts`)."""
    io.save_yaml(out / "xdmap.yaml", label_map(counts))


def read_label(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(semantic [N] uint16, instance [N] uint16) of a .label file."""
    return unpack_label(np.fromfile(path, dtype="<u4"))


def read_label_map(path: str | Path) -> dict:
    return yaml.safe_load(Path(path).read_text())
