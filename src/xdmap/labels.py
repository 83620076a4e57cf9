"""Label taxonomy as data: semantic classes, and the kinds of simulated objects mapped onto them."""

from __future__ import annotations

import numpy as np

BACKGROUND, POLE, TRAFFIC_LIGHT, TRAFFIC_SIGN, IGNORE = 0, 1, 2, 3, 255

# id -> (name, RGB colour for figures)
CLASSES: dict[int, tuple[str, tuple[int, int, int]]] = {
    BACKGROUND: ("background", (0, 0, 0)),
    POLE: ("pole", (255, 200, 0)),
    TRAFFIC_LIGHT: ("traffic_light", (255, 40, 40)),
    TRAFFIC_SIGN: ("traffic_sign", (40, 120, 255)),
    IGNORE: ("ignore", (128, 128, 128)),
}
OBJECT_CLASSES = (POLE, TRAFFIC_LIGHT, TRAFFIC_SIGN)

# kind -> (semantic class, LiDAR reflectivity in [0, 1], camera RGB albedo)
KINDS: dict[str, tuple[int, float, tuple[int, int, int]]] = {
    "road": (BACKGROUND, 0.10, (70, 70, 75)),
    "sidewalk": (BACKGROUND, 0.25, (150, 145, 140)),
    "pole": (POLE, 0.35, (120, 125, 130)),
    "mast_arm": (POLE, 0.35, (120, 125, 130)),
    "traffic_light": (TRAFFIC_LIGHT, 0.30, (30, 30, 30)),
    "sign": (TRAFFIC_SIGN, 0.90, (230, 230, 230)),
    "tree_trunk": (BACKGROUND, 0.20, (90, 60, 40)),
    "tree_crown": (BACKGROUND, 0.30, (50, 110, 40)),
    "bollard": (BACKGROUND, 0.40, (160, 160, 60)),
    "building": (BACKGROUND, 0.45, (190, 170, 150)),
    "parked_car": (BACKGROUND, 0.50, (150, 30, 30)),
    "moving_car": (BACKGROUND, 0.50, (30, 60, 150)),
}
KIND_NAMES = tuple(KINDS)


def class_name(label: int) -> str:
    return CLASSES[label][0]


CLASS_IDS = {class_name(c): c for c in OBJECT_CLASSES}
"""name -> id of the three object classes (the targets of a detector's class_map)."""


def kind_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per kind index (order of KIND_NAMES): semantic [K] uint8, reflectivity [K] float32, albedo [K,3] uint8."""
    semantic = np.array([v[0] for v in KINDS.values()], dtype=np.uint8)
    reflectivity = np.array([v[1] for v in KINDS.values()], dtype=np.float32)
    albedo = np.array([v[2] for v in KINDS.values()], dtype=np.uint8)
    return semantic, reflectivity, albedo
