"""COCO panoptic (panopticapi): a PNG of segment ids per image plus one JSON.

    panoptic/{frame:06d}.png   segment id per pixel encoded as id = R + 256 G + 256^2 B; 0 = void
    panoptic.json              images, annotations (segments_info: id, category_id, area, bbox,
                               iscrowd), categories (background as stuff, the three as things)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from xdmap import io, labels


def rgb_to_id(rgb: np.ndarray) -> np.ndarray:
    """[H,W] int64 segment ids of an [H,W,3] RGB image."""
    rgb = np.asarray(rgb).astype(np.int64)
    return rgb[..., 0] + 256 * rgb[..., 1] + 256 * 256 * rgb[..., 2]


def id_to_rgb(ids: np.ndarray) -> np.ndarray:
    """[H,W,3] uint8 RGB of [H,W] segment ids (inverse of rgb_to_id)."""
    ids = np.asarray(ids, dtype=np.int64)
    return np.stack([ids % 256, ids // 256 % 256, ids // 65536 % 256], axis=-1).astype(np.uint8)


def categories() -> list[dict]:
    return [{"id": c, "name": labels.class_name(c), "isthing": int(c in labels.OBJECT_CLASSES)}
            for c in (labels.BACKGROUND, *labels.OBJECT_CLASSES)]


def segments(semantic: np.ndarray, instance: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    """[H,W] int64 segment ids (0 = void: ignore) and their segments_info: background as one stuff
    segment, each (class, instance) of the three classes as a thing segment."""
    ids = np.zeros(semantic.shape, np.int64)
    found = []
    background = semantic == labels.BACKGROUND
    if background.any():
        found.append((labels.BACKGROUND, background))
    for c in labels.OBJECT_CLASSES:
        for inst in np.unique(instance[semantic == c]):
            found.append((c, (semantic == c) & (instance == inst)))
    info = []
    for ident, (c, m) in enumerate(found, start=1):
        ids[m] = ident
        rows, cols = np.nonzero(m)
        info.append({"id": ident, "category_id": int(c), "area": int(m.sum()), "iscrowd": 0,
                     "bbox": [int(cols.min()), int(rows.min()), int(np.ptp(cols) + 1), int(np.ptp(rows) + 1)]})
    return ids, info


class PanopticWriter:
    """COCO panoptic written image by image: :meth:`add` saves a frame's PNG at once and keeps
    only its segments_info; :meth:`close` writes panoptic.json."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        (self.out / "panoptic").mkdir(parents=True, exist_ok=True)

    def add(self, frame: int, semantic: np.ndarray, instance: np.ndarray) -> None:
        ids, info = segments(semantic, instance)
        name = f"{int(frame):06d}.png"
        io.save_png(self.out / "panoptic" / name, id_to_rgb(ids))
        H, W = semantic.shape
        self.images.append({"id": int(frame), "file_name": name, "height": int(H), "width": int(W)})
        self.annotations.append({"image_id": int(frame), "file_name": name, "segments_info": info})

    def close(self) -> None:
        with io.atomic_path(self.out / "panoptic.json") as tmp:
            tmp.write_text(json.dumps({"images": self.images, "annotations": self.annotations,
                                       "categories": categories()}))


def write(out: Path, frames: np.ndarray, semantic, instance) -> None:
    """PNGs and panoptic.json of range-image labels: frames [F]; semantic and instance indexed by
    frame position ([F,H,W] arrays, or stacks read a frame at a time)."""
    writer = PanopticWriter(out)
    for k, frame in enumerate(np.asarray(frames).astype(int)):
        writer.add(frame, semantic[k], instance[k])
    writer.close()
