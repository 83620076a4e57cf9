"""Instance masks: COCO RLE (pycocotools, the format the COCO ecosystem reads), boxes, contours."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
from pycocotools import mask as coco_mask


def encode(mask: np.ndarray) -> str:
    """COCO compressed RLE counts of a [H,W] bool mask (column-major runs, as pycocotools)."""
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    return rle["counts"].decode("ascii")


def decode(counts: str, height: int, width: int) -> np.ndarray:
    """[H,W] bool mask from COCO compressed RLE counts."""
    return coco_mask.decode({"size": [int(height), int(width)], "counts": counts.encode("ascii")}).astype(bool)


def mask_of(row: pd.Series) -> np.ndarray:
    """[H,W] bool mask of one detections row (its rle, height and width)."""
    return decode(row["rle"], row["height"], row["width"])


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


def edge_points(mask: np.ndarray, drop_border: bool = True) -> np.ndarray:
    """[M,2] float64 (col, row) points on the mask's outline: the midpoints of every pixel edge
    between a mask pixel and a non-mask 4-neighbour (integers are pixel centres, so an edge
    lies half a pixel from the centre). With drop_border, edges on the image border are left
    out: there the mask is cut by the image, not by the object's silhouette."""
    m = np.asarray(mask, bool)
    padded = np.pad(m, 1, constant_values=False)
    out = []
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        neighbour = padded[1 + dr: 1 + dr + m.shape[0], 1 + dc: 1 + dc + m.shape[1]]
        rows, cols = np.nonzero(m & ~neighbour)
        if drop_border:
            keep = (rows + dr >= 0) & (rows + dr < m.shape[0]) & (cols + dc >= 0) & (cols + dc < m.shape[1])
            rows, cols = rows[keep], cols[keep]
        out.append(np.stack([cols + 0.5 * dc, rows + 0.5 * dr], axis=1))
    return np.concatenate(out).astype(np.float64)
