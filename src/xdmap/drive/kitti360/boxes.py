"""The 3D boxes (data_3d_bboxes XML): the static poles, traffic lights and signs as the true
objects of truth/objects.parquet."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.drive.kitti360.layout import Kitti360Error, WHOLE_FILE
from xdmap.drive.kitti360.text import numbers, short

log = logging.getLogger(__name__)


# KITTI id (the XML's semanticId) -> (our kind, KITTI-360 label name, its labels.py id for the global id)
BOX_CLASSES = {21: ("pole", "pole", 17), 22: ("pole", "smallpole", 37), 23: ("traffic_light", "traffic light", 19),
               24: ("sign", "traffic sign", 20)}
BOX_INTEGERS = ("semanticId", "instanceId", "timestamp", "start_frame", "end_frame")


def _element(node: ET.Element, name: str, rel: str, where: str) -> ET.Element:
    child = node.find(name)
    if child is None:
        raise Kitti360Error(rel, f"{where}.{name}", f"an element <{name}>", "none")
    return child


def _int(node: ET.Element, name: str, rel: str, where: str) -> int:
    text = (_element(node, name, rel, where).text or "").strip()
    try:
        return int(text)
    except ValueError:
        raise Kitti360Error(rel, f"{where}.{name}", "an integer", short(text)) from None


def _matrix(node: ET.Element, name: str, rel: str, where: str) -> np.ndarray:
    """An opencv-matrix element (rows, cols, dt, data) as a float64 array."""
    m = _element(node, name, rel, where)
    rows, cols = _int(m, "rows", rel, f"{where}.{name}"), _int(m, "cols", rel, f"{where}.{name}")
    tokens = (_element(m, "data", rel, f"{where}.{name}").text or "").split()
    return numbers(tokens, rows * cols, rel, f"{where}.{name}.data").reshape(rows, cols)


def read_boxes(root: Path, rel: str) -> list[dict]:
    """Every annotated object (an element with a <transform>) of the XML: tag, semanticId, instanceId,
    timestamp, start_frame, end_frame, world vertices [V,3] and the transform's rotation axes [3,3]."""
    try:
        tree = ET.parse(root / rel)
    except (ET.ParseError, OSError) as e:
        raise Kitti360Error(rel, WHOLE_FILE, "a well-formed XML document", f"{type(e).__name__}: {e}") from e
    top = tree.getroot()
    if top.tag != "opencv_storage":
        raise Kitti360Error(rel, WHOLE_FILE, "an <opencv_storage> root element", f"<{top.tag}>")
    boxes = []
    for k, node in enumerate(top):
        if node.find("transform") is None:
            continue
        where = f"{node.tag} (element {k})"
        box = {name: _int(node, name, rel, where) for name in BOX_INTEGERS}
        transform = _matrix(node, "transform", rel, where)
        if transform.shape not in ((3, 4), (4, 4)):
            raise Kitti360Error(rel, f"{where}.transform", "a 3x4 or 4x4 matrix", f"{transform.shape}")
        vertices = _matrix(node, "vertices", rel, where)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 4:
            raise Kitti360Error(rel, f"{where}.vertices", "a V x 3 matrix, V >= 4", f"{vertices.shape}")
        box.update(tag=node.tag, vertices=vertices @ transform[:3, :3].T + transform[:3, 3],
                   axes=transform[:3, :3].copy(), where=where)
        boxes.append(box)
    return boxes


def box_object(box: dict, route_xy: np.ndarray) -> dict:
    """One truth-object row (format.ANNOTATED_OBJECT_COLUMNS, without id) from a box of BOX_CLASSES."""
    kind, _, label_id = BOX_CLASSES[box["semanticId"]]
    v = box["vertices"]
    centre = v.mean(axis=0)
    axes = box["axes"] / np.maximum(np.linalg.norm(box["axes"], axis=0), 1e-12)
    vertical = int(np.argmax(np.abs(axes[2])))
    horizontal = [i for i in range(3) if i != vertical]
    extents = []
    for i in horizontal:
        d = axes[:2, i] / max(np.linalg.norm(axes[:2, i]), 1e-12)
        extents.append((float(np.ptp(v[:, :2] @ d)), d))
    height = float(np.ptp(v[:, 2]))
    row = {"kind": kind, "label": labels.KINDS[kind][0], "instance": label_id * 1000 + box["instanceId"],
           "radius": np.nan, "height": height, "width": np.nan, "length": np.nan, "yaw": np.nan}
    if kind == "sign":
        (thin, normal), (wide, _) = sorted(extents, key=lambda e: e[0])
        nearest = route_xy[np.argmin(np.linalg.norm(route_xy - centre[:2], axis=1))]
        if normal @ (nearest - centre[:2]) < 0:
            normal = -normal
        row.update(shape="plate", x=centre[0], y=centre[1], z=centre[2], width=wide,
                   yaw=float(np.arctan2(normal[1], normal[0])))
    else:
        row.update(shape="cylinder", x=centre[0], y=centre[1], z=float(v[:, 2].min()),
                   radius=(extents[0][0] + extents[1][0]) / 4.0)
    return row


def truth_objects(boxes: list[dict], frames: tuple[int, int], route_xy: np.ndarray) -> pd.DataFrame:
    """Annotated objects of our classes (see the package doc, xdmap.drive.kitti360); what is left out is counted in the log."""
    rows, skipped = [], {"dynamic": 0, "other class": 0, "window outside the frames": 0}
    for box in boxes:
        if box["semanticId"] not in BOX_CLASSES:
            skipped["other class"] += 1
        elif box["timestamp"] != -1:
            skipped["dynamic"] += 1
        elif box["end_frame"] < frames[0] or box["start_frame"] > frames[1]:
            skipped["window outside the frames"] += 1
        else:
            rows.append(box_object(box, route_xy))
    table = pd.DataFrame(rows, columns=["kind", "label", "instance", "shape", "x", "y", "z", "radius", "height",
                                        "width", "length", "yaw"])
    table.insert(0, "id", np.arange(1, len(table) + 1, dtype=np.int64))
    table = table.astype({"label": np.uint8, "instance": np.int64, "kind": object, "shape": object,
                          **{c: np.float64 for c in ("x", "y", "z", "radius", "height", "width", "length", "yaw")}})
    log.info("3D boxes: %d objects kept (%s), left out: %s", len(table), table["kind"].value_counts().to_dict(),
             skipped)
    return table
