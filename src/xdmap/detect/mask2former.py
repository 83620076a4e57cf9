"""Mask2Former (Hugging Face transformers) from a local checkpoint directory, on CPU or CUDA.

The checkpoint is what a user downloaded, e.g. a Mapillary Vistas panoptic model saved with
``save_pretrained`` (config.json, model weights, preprocessor_config.json). Nothing is
fetched at run time (local_files_only). Its label names are mapped onto our three classes by
``class_map`` (normalised names: case, spaces and punctuation ignored); by default the
Mapillary Vistas names of poles, traffic lights and traffic-sign fronts and backs.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from xdmap import labels
from xdmap.detect import classnames
from xdmap.detect.base import Detection, DetectionError

log = logging.getLogger(__name__)

# Mapillary Vistas v1.2 / v2.0 names (both the "object--support--pole" ids and the readable
# names of the Hugging Face checkpoints) -> our class
MAPILLARY_CLASS_MAP = {
    "object--support--pole": "pole", "object--support--utility-pole": "pole",
    "pole": "pole", "utility pole": "pole",
    "object--traffic-light": "traffic_light", "traffic light": "traffic_light",
    "object--traffic-light--general-upright": "traffic_light", "object--traffic-light--general-horizontal": "traffic_light",
    "object--traffic-sign--front": "traffic_sign", "object--traffic-sign--back": "traffic_sign",
    "traffic sign (front)": "traffic_sign", "traffic sign (back)": "traffic_sign",
    "traffic sign": "traffic_sign", "traffic sign frame": "traffic_sign",
}


def map_labels(id2label: dict[int, str], class_map: dict[str, str], checkpoint: str) -> dict[int, int]:
    """Checkpoint label id -> our class id; raises DetectionError if none of our classes is found."""
    mapping = classnames.map_names(id2label, classnames.resolve(class_map, "detector.mask2former.class_map"))
    found = {labels.class_name(c) for c in mapping.values()}
    if not mapping:
        names = ", ".join(sorted(map(str, id2label.values()))[:40])
        raise DetectionError(f"{checkpoint}: field 'id2label': no label maps to pole, traffic_light or traffic_sign "
                             f"through detector.mask2former.class_map (checkpoint labels: {names})")
    missing = sorted(set(labels.CLASS_IDS) - found)
    if missing:
        log.warning("%s: no checkpoint label maps to %s; those classes will never be detected", checkpoint, missing)
    log.info("%s: %d checkpoint labels map to our classes: %s", checkpoint, len(mapping),
             {id2label[i]: labels.class_name(c) for i, c in mapping.items()})
    return mapping


class Mask2FormerDetector:
    name = "mask2former"

    def __init__(self, checkpoint: str | Path, class_map: dict[str, str], device: str = "cpu",
                 score_threshold: float = 0.5, mask_threshold: float = 0.5):
        import torch
        from transformers import AutoImageProcessor, Mask2FormerForUniversalSegmentation

        path = Path(checkpoint)
        if not (path / "config.json").is_file():
            raise DetectionError(f"{path}: expected a checkpoint directory with config.json (save_pretrained output)")
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise DetectionError(f"detector.mask2former.device: '{device}' asked for, but CUDA is not available")
        self.processor = AutoImageProcessor.from_pretrained(path, local_files_only=True)
        self.model = Mask2FormerForUniversalSegmentation.from_pretrained(path, local_files_only=True).to(device).eval()
        self.mapping = map_labels(self.model.config.id2label, class_map, str(path))
        self.device, self.score_threshold, self.mask_threshold = device, score_threshold, mask_threshold
        self.torch = torch
        self.counts = {"unmapped_label": 0, "no_pixels": 0}

    def detect(self, frame: int, image: np.ndarray) -> list[Detection]:
        inputs = self.processor(images=image, return_tensors="pt").to(self.device)
        with self.torch.no_grad():
            outputs = self.model(**inputs)
        result = self.processor.post_process_instance_segmentation(
            outputs, threshold=self.score_threshold, mask_threshold=self.mask_threshold,
            target_sizes=[image.shape[:2]])[0]
        segmentation = result["segmentation"].cpu().numpy()
        out = []
        for info in result["segments_info"]:
            label = self.mapping.get(int(info["label_id"]))
            if label is None:
                self.counts["unmapped_label"] += 1
                continue
            mask = segmentation == info["id"]
            if not mask.any():
                self.counts["no_pixels"] += 1
                continue
            out.append(Detection(label, float(np.clip(info["score"], 0.0, 1.0)), mask))
        return out


def from_config(section: dict) -> Mask2FormerDetector:
    """From the validated ``detector`` config section."""
    cfg = section["mask2former"]
    if cfg["checkpoint"] is None:
        raise DetectionError("config: detector.mask2former.checkpoint: expected the path of a local checkpoint "
                             "directory, found none")
    class_map = cfg["class_map"] if cfg["class_map"] is not None else MAPILLARY_CLASS_MAP
    return Mask2FormerDetector(cfg["checkpoint"], class_map, cfg["device"], cfg["score_threshold"], cfg["mask_threshold"])
