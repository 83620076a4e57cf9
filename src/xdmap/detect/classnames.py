"""Mapping a detector's own label names (a checkpoint's id2label, an import's categories) onto
our three classes through a config ``class_map`` of name -> pole | traffic_light | traffic_sign.
Names are compared normalised: case, spaces and punctuation ignored."""

from __future__ import annotations

import re

from xdmap import labels
from xdmap.detect.base import DetectionError


def normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", str(name).lower())


def resolve(class_map: dict[str, str], key_path: str) -> dict[str, int]:
    """normalised name -> class id; raises DetectionError naming ``key_path`` for an unknown class."""
    unknown = sorted({v for v in class_map.values() if v not in labels.CLASS_IDS})
    if unknown:
        raise DetectionError(f"{key_path}: unknown class(es) {unknown} (expected one of: {', '.join(labels.CLASS_IDS)})")
    return {normalise(name): labels.CLASS_IDS[target] for name, target in class_map.items()}


def map_names(names: dict[int, str], resolved: dict[str, int]) -> dict[int, int]:
    """Own label id -> class id for the names that ``resolved`` knows (the others are not ours)."""
    return {int(i): resolved[normalise(name)] for i, name in names.items() if normalise(name) in resolved}
