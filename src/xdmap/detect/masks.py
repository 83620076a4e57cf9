"""Instance masks: COCO RLE (pycocotools, the format the COCO ecosystem reads), boxes, contours."""

from __future__ import annotations

import cv2
import numpy as np
from pycocotools import mask as coco_mask


def encode(mask: np.ndarray) -> str:
    """COCO compressed RLE counts of a [H,W] bool mask (column-major runs, as pycocotools)."""
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    return rle["counts"].decode("ascii")


def decode(counts: str, height: int, width: int) -> np.ndarray:
    """[H,W] bool mask from COCO compressed RLE counts."""
    return coco_mask.decode({"size": [int(height), int(width)], "counts": counts.encode("ascii")}).astype(bool)


def bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    """COCO box (x, y, width, height) in pixels of a non-empty mask: the pixel edges it covers."""
    rows, cols = np.any(mask, axis=1), np.any(mask, axis=0)
    y0, y1 = np.flatnonzero(rows)[[0, -1]]
    x0, x1 = np.flatnonzero(cols)[[0, -1]]
    return float(x0), float(y0), float(x1 - x0 + 1), float(y1 - y0 + 1)


def contours(mask: np.ndarray) -> list[np.ndarray]:
    """Outer boundary pixels of each connected part, [M,2] int32 (x, y) each, OpenCV order."""
    found, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return [c.reshape(-1, 2).astype(np.int32) for c in found]
