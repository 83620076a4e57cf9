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


def write(out: Path, frames: np.ndarray, semantic: np.ndarray, instance: np.ndarray) -> None:
    """PNGs and panoptic.json of range-image labels: frames [F], semantic [F,H,W], instance [F,H,W]."""
    images, annotations = [], []
    H, W = semantic.shape[1:]
    (out / "panoptic").mkdir(parents=True, exist_ok=True)
    for k, frame in enumerate(np.asarray(frames).astype(int)):
        ids, info = segments(semantic[k], instance[k])
        name = f"{frame:06d}.png"
        io.save_png(out / "panoptic" / name, id_to_rgb(ids))
        images.append({"id": int(frame), "file_name": name, "height": int(H), "width": int(W)})
        annotations.append({"image_id": int(frame), "file_name": name, "segments_info": info})
    with io.atomic_path(out / "panoptic.json") as tmp:
        tmp.write_text(json.dumps({"images": images, "annotations": annotations, "categories": categories()}))
