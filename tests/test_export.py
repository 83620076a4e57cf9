"""Exports load with their formats' conventions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from xdmap import io, labels
from xdmap.detect.imported import rgb_to_id
from xdmap.drive import RawDrive
from xdmap.render.export import export_labels, load_semantickitti_label, load_semantickitti_yaml, pack_label


def _rendered(drive):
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
    return {"frames": frames, "semantic": sem, "instance": inst, "semantic_undilated": sem,
            "point_offsets": np.array([0, n[0], n[0] + n[1]]), "point_semantic": psem, "point_instance": pinst}


def test_semantickitti_and_coco_panoptic_round_trip(ci_drive, tmp_path):
    drive = RawDrive.open(ci_drive)
    rendered = _rendered(drive)
    export_labels(tmp_path / "out", drive, rendered)
    sk = tmp_path / "out" / "semantickitti"
    f1 = int(rendered["frames"][1])
    scan = np.fromfile(sk / "velodyne" / f"{f1:06d}.bin", dtype=np.float32).reshape(-1, 4)
    raw = drive.scan(f1)
    assert np.allclose(scan[:, :3], raw.xyz) and np.allclose(scan[:, 3], raw.intensity)
    sem, inst = load_semantickitti_label(sk / "labels" / f"{f1:06d}.label")
    assert len(sem) == len(raw) and sem[1] == labels.TRAFFIC_LIGHT and inst[1] == 300 and sem.sum() == 2
    meta = load_semantickitti_yaml(sk / "xdmap.yaml")
    assert meta["labels"][1] == "pole" and meta["learning_ignore"][255] is True and meta["learning_map"][255] == 0
    coco = tmp_path / "out" / "coco_panoptic"
    data = json.loads((coco / "panoptic.json").read_text())
    assert [c["name"] for c in data["categories"]] == ["background", "pole", "traffic_light", "traffic_sign"]
    ann = data["annotations"][0]
    ids = rgb_to_id(io.load_png(coco / "panoptic" / ann["file_name"]))
    for seg in ann["segments_info"]:
        assert (ids == seg["id"]).sum() == seg["area"]
    things = {s["category_id"]: s for s in ann["segments_info"] if s["category_id"] != 0}
    assert things[labels.POLE]["area"] == 6 and things[labels.POLE]["bbox"] == [10, 2, 2, 3]
    ids1 = rgb_to_id(io.load_png(coco / "panoptic" / data["annotations"][1]["file_name"]))
    assert (ids1[:, :5] == 0).all()  # ignore is void


def test_instances_must_fit_16_bits():
    with pytest.raises(ValueError, match="65535"):
        pack_label(np.zeros(1, np.uint8), np.array([70000], np.uint32))
