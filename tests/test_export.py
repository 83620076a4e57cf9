"""Exports read as their formats' own tools read them.

SemanticKITTI is checked against the reading rules of semantic-kitti-api's
evaluate_semantics.py and Cylinder3D's SemKITTI loader, written here from their documented
behaviour (not vendored): the .label lower 16 bits are the raw id, remapped through a lookup
table built from learning_map; nr_classes = len(learning_map_inv); the learned ids whose
learning_ignore is true are ignored in the IoU (their confusion columns zeroed), which needs
them to be valid learned ids; class names are labels[learning_map_inv[learned]]; Cylinder3D
maps every raw label through learning_map[raw] (each raw id must be a key) and ignores learned 0.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from xdmap import io, labels
from xdmap.drive import RawDrive
from xdmap.formats import semantickitti
from xdmap.formats.coco_panoptic import rgb_to_id
from xdmap.render.export import export_labels
from xdmap.render.labelset import SequenceLabels


def _rendered(drive) -> SequenceLabels:
    frames = drive.frames["frame"].to_numpy()[:2]
    n = [len(drive.scan(int(f))) for f in frames]
    H, W = drive.meta.lidar.shape
    sem = np.zeros((2, H, W), np.uint8)
    inst = np.zeros((2, H, W), np.uint32)
    sem[0, 2:5, 10:12], inst[0, 2:5, 10:12] = labels.POLE, 7
    sem[0, 6:8, 20:24], inst[0, 6:8, 20:24] = labels.TRAFFIC_SIGN, 9
    sem[1, :, :5] = labels.IGNORE
    psem = np.zeros(sum(n), np.uint8)
    pinst = np.zeros(sum(n), np.uint32)
    psem[3], pinst[3] = labels.POLE, 7
    psem[n[0] + 1], pinst[n[0] + 1] = labels.TRAFFIC_LIGHT, 300
    psem[n[0] + 10: n[0] + 40] = labels.IGNORE  # outside a baseline's camera view
    return SequenceLabels("b1_r50_f10_mc", "ci_a", frames.astype(np.int64), sem, inst, sem.copy(),
                          np.array([0, n[0], n[0] + n[1]], np.int64), np.split(psem, [n[0]]), np.split(pinst, [n[0]]))


class SemanticKittiApiReader:
    """The api's reading rules (see the module docstring)."""

    def __init__(self, data: dict):
        self.learning_map, self.inv, self.names = data["learning_map"], data["learning_map_inv"], data["labels"]
        self.nr_classes = len(self.inv)
        self.lut = np.zeros(max(self.learning_map) + 100, np.int32)
        self.lut[list(self.learning_map)] = list(self.learning_map.values())
        self.ignore = [int(c) for c, ign in data["learning_ignore"].items() if ign]
        if any(not 0 <= c < self.nr_classes for c in self.ignore):
            raise IndexError(f"ignored class(es) {self.ignore} out of bounds for {self.nr_classes} classes")
        self.include = [c for c in range(self.nr_classes) if c not in self.ignore]

    def read(self, path) -> np.ndarray:
        return self.lut[np.fromfile(path, dtype=np.int32) & 0xFFFF]

    def iou(self, pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
        conf = np.zeros((self.nr_classes, self.nr_classes), np.int64)
        np.add.at(conf, (pred, gt), 1)  # raises IndexError for a learned id outside the classes
        conf[:, self.ignore] = 0
        tp = np.diag(conf)
        return tp / (conf.sum(axis=1) + conf.sum(axis=0) - tp + 1e-15)

    def class_name(self, learned: int) -> str:
        return self.names[self.inv[learned]]


def test_semantickitti_label_map_reads_as_semantic_kitti_api_and_cylinder3d_read_it(ci_drive, tmp_path):
    drive = RawDrive.open(ci_drive)
    rendered = _rendered(drive)
    export_labels(tmp_path / "out", drive, rendered)
    sk = tmp_path / "out" / "semantickitti"
    data = semantickitti.read_label_map(sk / "xdmap.yaml")
    api = SemanticKittiApiReader(data)
    assert api.nr_classes == 5 and api.ignore == [0]  # learned 0 is the ignored one, as in SemanticKITTI
    assert [api.class_name(c) for c in range(5)] == ["ignore", "background", "pole", "traffic_light", "traffic_sign"]
    f1 = int(rendered.frames[1])
    gt = api.read(sk / "labels" / f"{f1:06d}.label")
    raw, _ = semantickitti.read_label(sk / "labels" / f"{f1:06d}.label")
    # ignore stays ignore, background stays a trained class
    assert (gt[raw == labels.IGNORE] == 0).all() and (gt[raw == labels.BACKGROUND] == 1).all()
    assert gt[1] == data["learning_map"][labels.TRAFFIC_LIGHT] == 3
    # a prediction of background everywhere: the ignored points count for nothing, background is scored
    pred = np.ones_like(gt)
    iou = api.iou(pred, gt)
    n_ignore, n_light = int((raw == labels.IGNORE).sum()), int((raw == labels.TRAFFIC_LIGHT).sum())
    assert n_ignore == 30 and n_light == 1
    assert iou[1] == pytest.approx((len(gt) - n_ignore - n_light) / (len(gt) - n_ignore))
    assert iou[3] == 0.0 and iou[0] == 0.0
    # Cylinder3D: every raw label in the files is a key of learning_map, learned ids 1..4 are trained
    assert set(np.unique(raw)) <= set(data["learning_map"])
    trained = sorted({data["learning_map"][k] for k in data["learning_map"]})[1:]
    assert trained == [1, 2, 3, 4]
    assert all(data["learning_map"][data["learning_map_inv"][c]] == c for c in range(5))  # the maps are inverses
    assert set(data["color_map"]) == set(data["labels"]) == set(data["content"]) == set(labels.CLASSES)
    assert data["content"][labels.IGNORE] == pytest.approx(30 / rendered.point_offsets[-1])


def test_the_old_label_map_would_have_broken_the_api():
    # learning_ignore keyed by the raw 255 and ignore learned as background: the bug this format fixes
    old = {"labels": {c: labels.class_name(c) for c in labels.CLASSES},
           "learning_map": {0: 0, 1: 1, 2: 2, 3: 3, 255: 0}, "learning_map_inv": {0: 0, 1: 1, 2: 2, 3: 3},
           "learning_ignore": {0: False, 1: False, 2: False, 3: False, 255: True}}
    with pytest.raises(IndexError, match="255"):
        SemanticKittiApiReader(old)


def test_semantickitti_and_coco_panoptic_round_trip(ci_drive, tmp_path):
    drive = RawDrive.open(ci_drive)
    rendered = _rendered(drive)
    export_labels(tmp_path / "out", drive, rendered)
    sk = tmp_path / "out" / "semantickitti"
    f1 = int(rendered.frames[1])
    scan = np.fromfile(sk / "velodyne" / f"{f1:06d}.bin", dtype=np.float32).reshape(-1, 4)
    raw = drive.scan(f1)
    assert np.allclose(scan[:, :3], raw.xyz) and np.allclose(scan[:, 3], raw.intensity)
    sem, inst = semantickitti.read_label(sk / "labels" / f"{f1:06d}.label")
    assert len(sem) == len(raw) and sem[1] == labels.TRAFFIC_LIGHT and inst[1] == 300
    assert np.array_equal(sem, rendered.points(1)[0])
    coco = tmp_path / "out" / "coco_panoptic"
    data = json.loads((coco / "panoptic.json").read_text())
    assert [c["name"] for c in data["categories"]] == ["background", "pole", "traffic_light", "traffic_sign"]
    assert [c["isthing"] for c in data["categories"]] == [0, 1, 1, 1]
    ann = data["annotations"][0]
    ids = rgb_to_id(io.load_png(coco / "panoptic" / ann["file_name"]))
    assert len({s["id"] for s in ann["segments_info"]}) == len(ann["segments_info"])
    for seg in ann["segments_info"]:
        assert (ids == seg["id"]).sum() == seg["area"]
    assert set(np.unique(ids)) == {s["id"] for s in ann["segments_info"]}  # no pixel without its segment
    things = {s["category_id"]: s for s in ann["segments_info"] if s["category_id"] != 0}
    assert things[labels.POLE]["area"] == 6 and things[labels.POLE]["bbox"] == [10, 2, 2, 3]
    ids1 = rgb_to_id(io.load_png(coco / "panoptic" / data["annotations"][1]["file_name"]))
    assert (ids1[:, :5] == 0).all()  # ignore is void


def test_instances_must_fit_16_bits():
    with pytest.raises(ValueError, match="65535"):
        semantickitti.pack_label(np.zeros(1, np.uint8), np.array([70000], np.uint32))
