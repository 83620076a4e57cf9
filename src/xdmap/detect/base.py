"""The detector interface, the check of every detection where it enters, and the run over a
drive that makes the detections table (its columns: xdmap.artifacts.DETECTIONS)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd
from tqdm import tqdm

from xdmap import artifacts, labels
from xdmap.detect import masks
from xdmap.drive import RawDrive

log = logging.getLogger(__name__)


class DetectionError(ValueError):
    """A detector produced, or an import holds, a detection that breaks the table's contract."""


@dataclass(frozen=True, eq=False)
class Detection:
    """One instance: class (1..3), score in [0, 1], mask [H,W] bool of the image it was found in."""

    label: int
    score: float
    mask: np.ndarray


class Detector(Protocol):
    """Finds instances in one camera image. ``name`` is recorded in the logs, and so are
    ``counts``: what the detector made or left out, by reason (logged and counted, never silent)."""

    name: str
    counts: dict[str, int]

    def detect(self, frame: int, image: np.ndarray) -> list[Detection]: ...


def check_detection(det: Detection, shape: tuple[int, int], where: str) -> None:
    """Raise DetectionError naming where and what, unless det fits an image of ``shape`` (H, W)."""
    if det.label not in labels.OBJECT_CLASSES:
        raise DetectionError(f"{where}: field 'class': expected one of {list(labels.OBJECT_CLASSES)}, found {det.label}")
    if not (0.0 <= float(det.score) <= 1.0) or not np.isfinite(det.score):
        raise DetectionError(f"{where}: field 'score': expected a value in [0, 1], found {det.score}")
    if det.mask.shape != shape or det.mask.dtype != bool:
        raise DetectionError(f"{where}: field 'mask': expected a bool mask of the image's shape {shape}, "
                             f"found {det.mask.dtype} of shape {det.mask.shape} (a mask outside the image)")
    if not det.mask.any():
        raise DetectionError(f"{where}: field 'mask': expected at least one pixel, found an empty mask")


def detect_drive(detector: Detector, drive: RawDrive) -> pd.DataFrame:
    """Run the detector on every image of the drive: the detections table (artifacts.DETECTIONS)."""
    shape = (drive.meta.camera.height, drive.meta.camera.width)
    rows = []
    for frame in tqdm(drive.frames["frame"], desc=f"detect {drive.meta.sequence}", unit="image", mininterval=5.0):
        image = drive.image(int(frame))
        for k, det in enumerate(detector.detect(int(frame), image)):
            check_detection(det, shape, f"{detector.name} detector, frame {int(frame)}, detection {k}")
            rows.append(_row(int(frame), len(rows), det))
    table = artifacts.DETECTIONS.conform(pd.DataFrame(rows, columns=artifacts.DETECTIONS.names))
    counts = {labels.class_name(c): int((table["class"] == c).sum()) for c in labels.OBJECT_CLASSES}
    log.info("%s: %s detector found %d instances in %d images: %s; detector counts: %s", drive.meta.sequence,
             detector.name, len(table), len(drive.frames), counts, detector.counts)
    return table


def _row(frame: int, ident: int, det: Detection) -> dict:
    x, y, w, h = masks.bbox(det.mask)
    return {"frame": frame, "detection": ident, "class": int(det.label), "score": float(det.score),
            "height": det.mask.shape[0], "width": det.mask.shape[1], "rle": masks.encode(det.mask),
            "bbox_x": x, "bbox_y": y, "bbox_w": w, "bbox_h": h, "area": int(det.mask.sum()),
            "contours": [c.reshape(-1).tolist() for c in masks.contours(det.mask)]}
