"""Saved predictions of the evaluated test frames, in the formats other tools read:
results/predictions/{task}/{variant}/seed{k}/{seq}/

- 2D (semantic and panoptic): COCO panoptic, ``panoptic.json`` + ``panoptic/{frame:06d}.png``
  (xdmap.formats.coco_panoptic; semantic predictions hold one segment per class present);
- 3D: SemanticKITTI, ``labels/{frame:06d}.label`` per scan, in the order of the raw scan's points,
  with the learning map ``xdmap.yaml`` (xdmap.formats.semantickitti).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from xdmap import io
from xdmap.formats import coco_panoptic, semantickitti
from xdmap.learn.run import Prediction


@contextlib.contextmanager
def writing(folder: str | Path, task: str) -> Iterator[Callable[[int, Prediction], None]]:
    """Yield ``add(seed, prediction)``, which saves one frame's prediction at once (a PNG or a
    .label file) and keeps only what the closing files need (segments_info, class counts); the
    folder replaces ``folder`` when the block ends without error (nothing half-written)."""
    with io.atomic_dir(folder) as tmp:
        panoptic: dict[tuple[int, str], coco_panoptic.PanopticWriter] = {}
        counts: dict[tuple[int, str], np.ndarray] = {}

        def add(seed: int, p: Prediction) -> None:
            out = Path(tmp) / f"seed{seed}" / p.sequence
            if task == "semantic3d":
                with io.atomic_path(out / "labels" / f"{p.frame:06d}.label") as f:
                    semantickitti.pack_label(p.semantic, np.zeros_like(p.semantic, np.uint32)).astype("<u4").tofile(f)
                key = (seed, p.sequence)
                counts[key] = counts.get(key, 0) + semantickitti.class_counts([p.semantic])
            else:
                key = (seed, p.sequence)
                if key not in panoptic:  # one writer per (seed, sequence), made on its first frame
                    panoptic[key] = coco_panoptic.PanopticWriter(out)
                if p.instance is None:
                    raise ValueError(f"{task}: a 2D prediction of {p.sequence} frame {p.frame} without instances")
                panoptic[key].add(p.frame, p.semantic, p.instance)

        yield add
        for writer in panoptic.values():
            writer.close()
        for (seed, seq), c in counts.items():
            semantickitti.write_label_map(Path(tmp) / f"seed{seed}" / seq, c)


def read_2d(folder: str | Path, frames=None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{frame: (semantic [H,W] uint8 with 255 where void, instance [H,W] int64)} of one sequence's
    COCO panoptic predictions (all, or only ``frames``), read as panopticapi reads them (segment id
    = R + 256 G + 256^2 B)."""
    folder = Path(folder)
    doc = json.loads((folder / "panoptic.json").read_text())
    out = {}
    for ann in doc["annotations"]:
        if frames is not None and int(ann["image_id"]) not in frames:
            continue
        ids = coco_panoptic.rgb_to_id(io.load_png(folder / "panoptic" / ann["file_name"]))
        sem = np.full(ids.shape, 255, np.uint8)
        inst = np.zeros(ids.shape, np.int64)
        for seg in ann["segments_info"]:
            m = ids == seg["id"]
            sem[m] = seg["category_id"]
            inst[m] = seg["id"] if seg["category_id"] != 0 else 0
        out[int(ann["image_id"])] = (sem, inst)
    return out


def read_3d(folder: str | Path) -> dict[int, np.ndarray]:
    """{frame: semantic [N] uint16} of one sequence's SemanticKITTI .label predictions."""
    return {int(p.stem): semantickitti.read_label(p)[0] for p in sorted(Path(folder, "labels").glob("*.label"))}
