"""The detector interface, its registry and the detections table.

detections.parquet, one row per instance mask:
    frame      int64    frame of the image
    detection  int64    id, unique within the sequence (0, 1, ... in frame order)
    class      uint8    1 pole, 2 traffic light, 3 traffic sign (xdmap.labels)
    score      float32  confidence in [0, 1]
    height, width int32 image size the mask belongs to (px)
    rle        string   COCO compressed RLE counts of the mask (pycocotools)
    bbox_x, bbox_y, bbox_w, bbox_h  float64  COCO box (px)
    area       int64    mask pixels
    contours   list<list<int32>>  outer boundary of each connected part, flat x0, y0, x1, y1, ...
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from xdmap import io, labels
from xdmap.detect import masks
from xdmap.drive import RawDrive

log = logging.getLogger(__name__)

SCHEMA = pa.schema([
    ("frame", pa.int64()), ("detection", pa.int64()), ("class", pa.uint8()), ("score", pa.float32()),
    ("height", pa.int32()), ("width", pa.int32()), ("rle", pa.string()),
    ("bbox_x", pa.float64()), ("bbox_y", pa.float64()), ("bbox_w", pa.float64()), ("bbox_h", pa.float64()),
    ("area", pa.int64()), ("contours", pa.list_(pa.list_(pa.int32()))),
])


class DetectionError(ValueError):
    """A detector produced, or an import holds, a detection that breaks the table's contract."""


@dataclass(frozen=True, eq=False)
class Detection:
    """One instance: class (1..3), score in [0, 1], mask [H,W] bool of the image it was found in."""

    label: int
    score: float
    mask: np.ndarray


class Detector(Protocol):
    """Finds instances in one camera image. ``name`` is recorded in the logs."""

    name: str

    def detect(self, frame: int, image: np.ndarray) -> list[Detection]: ...


DetectorFactory = Callable[[dict, RawDrive, int], Detector]
REGISTRY: dict[str, DetectorFactory] = {}


def register(name: str) -> Callable[[DetectorFactory], DetectorFactory]:
    def add(factory: DetectorFactory) -> DetectorFactory:
        REGISTRY[name] = factory
        return factory
    return add


def make_detector(section: dict, drive: RawDrive, seed: int) -> Detector:
    """The detector named by the validated ``detector`` config section, for one drive."""
    # the implementations register themselves on import; importing here keeps the registry explicit
    from xdmap.detect import imported, mask2former, simulated  # noqa: F401

    kind = section["kind"]
    if kind not in REGISTRY:
        raise ValueError(f"config: detector.kind: unknown detector '{kind}' (expected one of: {', '.join(REGISTRY)})")
    return REGISTRY[kind](section, drive, seed)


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
    """Run the detector on every image of the drive; rows as the module docstring."""
    shape = (drive.meta.camera.height, drive.meta.camera.width)
    rows = []
    for frame in tqdm(drive.frames["frame"], desc=f"detect {drive.meta.sequence}", unit="image", mininterval=5.0):
        image = drive.image(int(frame))
        for k, det in enumerate(detector.detect(int(frame), image)):
            check_detection(det, shape, f"{detector.name} detector, frame {int(frame)}, detection {k}")
            rows.append(_row(int(frame), len(rows), det))
    table = pd.DataFrame(rows, columns=SCHEMA.names)
    counts = {labels.class_name(c): int((table["class"] == c).sum()) for c in labels.OBJECT_CLASSES}
    log.info("%s: %s detector found %d instances in %d images: %s", drive.meta.sequence, detector.name,
             len(table), len(drive.frames), counts)
    return table


def _row(frame: int, ident: int, det: Detection) -> dict:
    x, y, w, h = masks.bbox(det.mask)
    return {"frame": frame, "detection": ident, "class": int(det.label), "score": float(det.score),
            "height": det.mask.shape[0], "width": det.mask.shape[1], "rle": masks.encode(det.mask),
            "bbox_x": x, "bbox_y": y, "bbox_w": w, "bbox_h": h, "area": int(det.mask.sum()),
            "contours": [c.reshape(-1).tolist() for c in masks.contours(det.mask)]}


def save_detections(path: str | Path, table: pd.DataFrame) -> None:
    with io.atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_pandas(table, schema=SCHEMA, preserve_index=False), tmp)


def load_detections(path: str | Path) -> pd.DataFrame:
    """Read detections.parquet and check it has the table's columns and types."""
    path = Path(path)
    schema = pq.read_schema(path)
    missing = [f.name for f in SCHEMA if f.name not in schema.names]
    if missing:
        raise DetectionError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(SCHEMA.names)})")
    return pq.read_table(path, schema=SCHEMA).to_pandas()


def mask_of(row: pd.Series) -> np.ndarray:
    """[H,W] bool mask of one detections row."""
    return masks.decode(row["rle"], row["height"], row["width"])
