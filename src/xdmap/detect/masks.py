"""Instance masks: COCO RLE (pycocotools, the format the COCO ecosystem reads), boxes, contours."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
from pycocotools import mask as coco_mask


def encode(mask: np.ndarray) -> str:
    """COCO compressed RLE counts of a [H,W] bool mask (column-major runs, as pycocotools'
    ``encode``), from the runs inside the mask's bounding box: a small mask of a large image
    costs its box, not the image."""
    mask = np.asarray(mask, bool)
    H, W = mask.shape
    box = _box(mask)
    if box is None:
        counts = [H * W]
    else:
        y0, y1, x0, x1 = box
        cols, rows = np.nonzero(mask[y0:y1, x0:x1].T)  # column-major order
        index = (cols + x0) * H + (rows + y0)  # increasing
        breaks = np.flatnonzero(np.diff(index) != 1) + 1
        starts = index[np.r_[0, breaks]]
        ends = index[np.r_[breaks - 1, len(index) - 1]] + 1
        runs = np.empty(2 * len(starts), np.int64)
        runs[0::2] = starts - np.r_[0, ends[:-1]]  # zeros before each run of ones
        runs[1::2] = ends - starts
        counts = runs.tolist() + ([H * W - int(ends[-1])] if ends[-1] < H * W else [])
    rle = coco_mask.frPyObjects({"counts": counts, "size": [H, W]}, H, W)
    return rle["counts"].decode("ascii")


def _box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1), end exclusive, of a mask's true pixels; None if it has none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    y0, y1 = int(rows[0]), int(rows[-1]) + 1
    cols = np.flatnonzero(mask[y0:y1].any(axis=0))
    return y0, y1, int(cols[0]), int(cols[-1]) + 1


def decode(counts: str, height: int, width: int) -> np.ndarray:
    """[H,W] bool mask from COCO compressed RLE counts."""
    return coco_mask.decode({"size": [int(height), int(width)], "counts": counts.encode("ascii")}).astype(bool)


def mask_of(row: pd.Series) -> np.ndarray:
    """[H,W] bool mask of one detections row (its rle, height and width)."""
    return decode(row["rle"], row["height"], row["width"])


def bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    """COCO box (x, y, width, height) in pixels of a non-empty mask: the pixel edges it covers."""
    box = _box(np.asarray(mask, bool))
    if box is None:
        raise ValueError("bbox of an empty mask")
    y0, y1, x0, x1 = box
    return float(x0), float(y0), float(x1 - x0), float(y1 - y0)


def contours(mask: np.ndarray) -> list[np.ndarray]:
    """Outer boundary pixels of each connected part, [M,2] int32 (x, y) each, OpenCV order;
    traced in the mask's bounding box grown by a pixel (the same contours as in the whole image)."""
    mask = np.asarray(mask, bool)
    box = _box(mask)
    if box is None:
        return []
    y0, y1, x0, x1 = box
    y0, x0 = max(y0 - 1, 0), max(x0 - 1, 0)
    y1, x1 = min(y1 + 1, mask.shape[0]), min(x1 + 1, mask.shape[1])
    crop = np.ascontiguousarray(mask[y0:y1, x0:x1], np.uint8)
    found, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(x0, y0))
    return [c.reshape(-1, 2).astype(np.int32) for c in found]


def edge_points(mask: np.ndarray, drop_border: bool = True) -> np.ndarray:
    """[M,2] float64 (col, row) points on the mask's outline: the midpoints of every pixel edge
    between a mask pixel and a non-mask 4-neighbour (integers are pixel centres, so an edge
    lies half a pixel from the centre). With drop_border, edges on the image border are left
    out: there the mask is cut by the image, not by the object's silhouette. Found in the
    mask's bounding box grown by a pixel, in the order of a row-major pass over the image."""
    m = np.asarray(mask, bool)
    box = _box(m)
    if box is None:
        return np.zeros((0, 2), np.float64)
    (y0, y1, x0, x1), (H, W) = box, m.shape
    y0, x0, y1, x1 = max(y0 - 1, 0), max(x0 - 1, 0), min(y1 + 1, H), min(x1 + 1, W)
    crop = m[y0:y1, x0:x1]
    padded = np.pad(crop, 1, constant_values=False)  # beyond the grown box: no mask pixel, in or out of the image
    out = []
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        neighbour = padded[1 + dr: 1 + dr + crop.shape[0], 1 + dc: 1 + dc + crop.shape[1]]
        rows, cols = np.nonzero(crop & ~neighbour)
        rows, cols = rows + y0, cols + x0
        if drop_border:
            keep = (rows + dr >= 0) & (rows + dr < H) & (cols + dc >= 0) & (cols + dc < W)
            rows, cols = rows[keep], cols[keep]
        out.append(np.stack([cols + 0.5 * dc, rows + 0.5 * dr], axis=1))
    return np.concatenate(out).astype(np.float64)


def box_of(mask: np.ndarray, grow: int = 0) -> tuple[slice, slice] | None:
    """(rows, columns) slices of a mask's bounding box grown by ``grow`` pixels within the image;
    None for an empty mask."""
    box = _box(np.asarray(mask, bool))
    if box is None:
        return None
    (y0, y1, x0, x1), (H, W) = box, np.shape(mask)
    return slice(max(y0 - grow, 0), min(y1 + grow, H)), slice(max(x0 - grow, 0), min(x1 + grow, W))
