"""Label exports in the formats the ecosystem reads.

SemanticKITTI (semantic-kitti-api, Cylinder3D loaders), under ``semantickitti/``:
    velodyne/{frame:06d}.bin   float32 [N,4] x, y, z, intensity: the scan as measured, LiDAR frame
    labels/{frame:06d}.label   uint32 [N]: semantic in the lower 16 bits, instance in the upper 16
    xdmap.yaml                 labels, color_map (BGR, as semantic-kitti.yaml), learning_map(_inv),
                               learning_ignore
COCO panoptic (range-image labels), under ``coco_panoptic/``:
    panoptic/{frame:06d}.png   segment id per pixel as R + 256 G + 256^2 B; 0 = void (ignore)
    panoptic.json              images, annotations (segments_info: id, category_id, area, bbox,
                               iscrowd), categories (background as stuff, the three as things)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from xdmap import io, labels
from xdmap.detect.imported import id_to_rgb
from xdmap.drive import RawDrive


def semantickitti_yaml() -> dict:
    names = {c: labels.class_name(c) for c in labels.CLASSES}
    return {
        "labels": names,
        "color_map": {c: list(labels.CLASSES[c][1][::-1]) for c in labels.CLASSES},  # BGR
        "learning_map": {c: (c if c != labels.IGNORE else 0) for c in labels.CLASSES},
        "learning_map_inv": {c: c for c in labels.CLASSES if c != labels.IGNORE},
        "learning_ignore": {c: c == labels.IGNORE for c in labels.CLASSES},
        "note": "background 0 is trained; ignore (255, outside a baseline's camera view) maps to 0 and is ignored",
    }


def pack_label(semantic: np.ndarray, instance: np.ndarray) -> np.ndarray:
    if np.any(instance > 0xFFFF):
        raise ValueError("instance ids above 65535 do not fit the SemanticKITTI upper 16 bits")
    return (instance.astype(np.uint32) << 16) | semantic.astype(np.uint32)


def export_semantickitti(out: Path, drive: RawDrive, rendered: dict[str, np.ndarray]) -> None:
    off = rendered["point_offsets"]
    for k, frame in enumerate(rendered["frames"].astype(int)):
        scan = drive.scan(frame)
        points = np.concatenate([scan.xyz, scan.intensity[:, None]], axis=1).astype(np.float32)
        with io.atomic_path(out / "velodyne" / f"{frame:06d}.bin") as tmp:
            points.tofile(tmp)
        label = pack_label(rendered["point_semantic"][off[k]:off[k + 1]], rendered["point_instance"][off[k]:off[k + 1]])
        with io.atomic_path(out / "labels" / f"{frame:06d}.label") as tmp:
            label.tofile(tmp)
    io.save_yaml(out / "xdmap.yaml", semantickitti_yaml())


def panoptic_segments(semantic: np.ndarray, instance: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    """[H,W] int64 segment ids (0 = void) and their segments_info: background as one stuff
    segment, each (class, instance) of the three classes as a thing segment."""
    ids = np.zeros(semantic.shape, np.int64)
    info = []
    next_id = 1
    background = semantic == labels.BACKGROUND
    if background.any():
        ids[background] = next_id
        info.append((next_id, labels.BACKGROUND, background))
        next_id += 1
    for c in labels.OBJECT_CLASSES:
        for inst in np.unique(instance[semantic == c]):
            m = (semantic == c) & (instance == inst)
            ids[m] = next_id
            info.append((next_id, c, m))
            next_id += 1
    segments = []
    for ident, c, m in info:
        rows, cols = np.nonzero(m)
        segments.append({"id": int(ident), "category_id": int(c), "area": int(m.sum()), "iscrowd": 0,
                         "bbox": [int(cols.min()), int(rows.min()), int(np.ptp(cols) + 1), int(np.ptp(rows) + 1)]})
    return ids, segments


def export_coco_panoptic(out: Path, rendered: dict[str, np.ndarray]) -> None:
    images, annotations = [], []
    H, W = rendered["semantic"].shape[1:] if rendered["semantic"].ndim == 3 else (0, 0)
    for k, frame in enumerate(rendered["frames"].astype(int)):
        ids, segments = panoptic_segments(rendered["semantic"][k], rendered["instance"][k])
        name = f"{frame:06d}.png"
        io.save_png(out / "panoptic" / name, id_to_rgb(ids))
        images.append({"id": int(frame), "file_name": name, "height": int(H), "width": int(W)})
        annotations.append({"image_id": int(frame), "file_name": name, "segments_info": segments})
    categories = [{"id": c, "name": labels.class_name(c), "isthing": int(c in labels.OBJECT_CLASSES)}
                  for c in (labels.BACKGROUND, *labels.OBJECT_CLASSES)]
    (out / "panoptic").mkdir(parents=True, exist_ok=True)
    with io.atomic_path(out / "panoptic.json") as tmp:
        tmp.write_text(json.dumps({"images": images, "annotations": annotations, "categories": categories}))


def export_labels(out_dir: str | Path, drive: RawDrive, rendered: dict[str, np.ndarray]) -> None:
    """Both exports into a fresh folder, atomically (nothing half-written on failure)."""
    with io.atomic_dir(out_dir) as tmp:
        export_semantickitti(tmp / "semantickitti", drive, rendered)
        export_coco_panoptic(tmp / "coco_panoptic", rendered)


def load_semantickitti_label(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(semantic [N] uint16, instance [N] uint16) of a .label file, as semantic-kitti-api reads it."""
    raw = np.fromfile(path, dtype=np.uint32)
    return (raw & 0xFFFF).astype(np.uint16), (raw >> 16).astype(np.uint16)


def load_semantickitti_yaml(path: str | Path) -> dict:
    return yaml.safe_load(Path(path).read_text())
