"""A simulated instance-segmentation network for synthetic drives (architecture section 4).

It starts from the true camera instance ids and makes the errors a real network makes, at
rates from the config:
  - misses that grow as objects get small: P(detect) = (1 - miss_rate) a^2 / (a^2 + a_half^2)
    for a visible area of a pixels (half_area_px = a_half);
  - truncation at the image border: an object touching the border is missed with
    border_miss_rate, and otherwise loses the pixels within border_px of the edge;
  - boundary noise: the mask edge moves by a per-instance offset plus a smooth per-pixel
    wobble, both of 1-sigma boundary_px;
  - class confusion: with confusion_rate the class is another of the three;
  - false positives on look-alikes (tree trunks, bollards as poles) with false_positive_rate.
Scores are higher for true detections than for false ones. The detector reads the truth
only through drive.camera_ids, as a stand-in for a trained network's output.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
from scipy import ndimage

from xdmap import labels, seeding
from xdmap.detect.base import Detection
from xdmap.drive import RawDrive

log = logging.getLogger(__name__)

# look-alike kind -> the class a careless network gives it
LOOK_ALIKES = {"tree_trunk": labels.POLE, "bollard": labels.POLE}


@dataclass(frozen=True)
class ErrorModel:
    miss_rate: float = 0.03
    half_area_px: float = 30.0
    border_px: int = 3
    border_miss_rate: float = 0.3
    boundary_px: float = 0.7
    confusion_rate: float = 0.02
    false_positive_rate: float = 0.05
    min_area_px: int = 4


class SimulatedDetector:
    name = "simulated"

    def __init__(self, objects: pd.DataFrame, camera_ids: Callable[[int], np.ndarray], sequence: str,
                 errors: ErrorModel, seed: int):
        """objects: the truth object table (id, kind, label, instance); camera_ids(frame): [H,W] object ids."""
        self.camera_ids, self.sequence, self.errors, self.seed = camera_ids, sequence, errors, seed
        n = int(objects["id"].max()) + 1
        self.cls = np.zeros(n, np.uint8)
        self.cls[objects["id"].to_numpy()] = objects["label"].to_numpy()
        self.look_alike = np.zeros(n, np.uint8)
        for kind, label in LOOK_ALIKES.items():
            self.look_alike[objects.loc[objects["kind"] == kind, "id"].to_numpy()] = label
        # what one mask covers: the parts of one physical object of our classes (a mast and its arm);
        # any other object alone (a tree trunk without its crown)
        self.instance = np.arange(n, dtype=np.int64)
        is_class = objects["label"].to_numpy() != labels.BACKGROUND
        self.instance[objects["id"].to_numpy()[is_class]] = objects["instance"].to_numpy()[is_class]
        self.counts = {"true": 0, "missed_small": 0, "missed_border": 0, "confused": 0, "false_positive": 0,
                      "too_small_after_noise": 0}

    def detect(self, frame: int, image: np.ndarray) -> list[Detection]:
        e = self.errors
        rng = seeding.rng(self.seed, "detector", self.sequence, frame)
        ids = self.camera_ids(frame).astype(np.int64)
        H, W = ids.shape
        out = []
        # each physical object's pixels, in increasing instance order, within its bounding box
        # (object ids and instances start at 1; 0 is the sky): one pass over the image, and
        # the per-object work on the box only
        inst = self.instance[ids]
        for key, box in enumerate(ndimage.find_objects(inst)):
            if box is None:
                continue
            crop = inst[box] == key + 1
            obj = ids[box][crop][0]  # the first pixel in raster order, as in the whole image
            label, false_positive = int(self.cls[obj]), False
            if label == labels.BACKGROUND:
                if self.look_alike[obj] == 0 or rng.random() >= e.false_positive_rate:
                    continue
                label, false_positive = int(self.look_alike[obj]), True
            area = int(crop.sum())
            if not false_positive and rng.random() >= (1 - e.miss_rate) * area**2 / (area**2 + e.half_area_px**2):
                self.counts["missed_small"] += 1
                continue
            at_border = _touches_border(crop, box, (H, W))
            if at_border and rng.random() < e.border_miss_rate:
                self.counts["missed_border"] += 1
                continue
            mask = np.zeros((H, W), bool)
            mask[box] = crop
            mask = _wobble(mask, e.boundary_px, rng, box)
            if at_border:
                mask = _truncate(mask, e.border_px)
            if mask.sum() < e.min_area_px:
                self.counts["too_small_after_noise"] += 1
                continue
            if not false_positive and rng.random() < e.confusion_rate:
                label = int(rng.choice([c for c in labels.OBJECT_CLASSES if c != label]))
                self.counts["confused"] += 1
            self.counts["false_positive" if false_positive else "true"] += 1
            score = rng.uniform(0.3, 0.75) if false_positive else rng.uniform(0.6, 1.0)
            out.append(Detection(label, float(score), mask))
        return out


def _touches_border(crop: np.ndarray, box: tuple[slice, slice], shape: tuple[int, int]) -> bool:
    """Whether a mask, given as its crop to its bounding box, has a pixel on the image's edge."""
    rows, cols = box
    return bool((rows.start == 0 and crop[0].any()) or (rows.stop == shape[0] and crop[-1].any())
                or (cols.start == 0 and crop[:, 0].any()) or (cols.stop == shape[1] and crop[:, -1].any()))


def _truncate(mask: np.ndarray, px: int) -> np.ndarray:
    if px <= 0:
        return mask
    out = mask.copy()
    out[:px], out[-px:], out[:, :px], out[:, -px:] = False, False, False, False
    return out


def _wobble(mask: np.ndarray, sigma_px: float, rng: np.random.Generator, box: tuple[slice, slice]) -> np.ndarray:
    """Move the mask boundary by a random offset plus a smooth wobble (both 1-sigma sigma_px);
    box: the mask's tight bounding box (rows, columns)."""
    if sigma_px <= 0 or not mask.any():
        return mask
    pad = int(np.ceil(4 * sigma_px)) + 2
    y0, y1 = max(box[0].start - pad, 0), min(box[0].stop + pad, mask.shape[0])
    x0, x1 = max(box[1].start - pad, 0), min(box[1].stop + pad, mask.shape[1])
    crop = mask[y0:y1, x0:x1].astype(np.uint8)
    inside = cv2.distanceTransform(crop, cv2.DIST_L2, 3)
    outside = cv2.distanceTransform(1 - crop, cv2.DIST_L2, 3)
    signed = np.where(crop > 0, inside - 0.5, 0.5 - outside)  # > 0 inside, 0 on the pixel edge
    field = cv2.GaussianBlur(rng.standard_normal(crop.shape).astype(np.float32), (0, 0), 2.0)
    field *= sigma_px / max(float(field.std()), 1e-6)
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = signed + rng.normal(0.0, sigma_px) + field > 0
    return out


def from_config(section: dict, drive: RawDrive, seed: int) -> SimulatedDetector:
    """From the validated ``detector`` config section, for one synthetic drive."""
    if not drive.has_truth:
        raise ValueError(f"{drive.path}: the simulated detector needs a synthetic drive with truth/ "
                         "(use detector.kind mask2former or imported for real drives)")
    return SimulatedDetector(drive.truth_objects(), drive.camera_ids, drive.meta.sequence,
                             ErrorModel(**section["simulated"]), seed)
