"""Detectors: mask encoding, the simulated error model, Mask2Former from a saved checkpoint,
COCO panoptic import, and the errors for bad masks and unmappable classes."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pycocotools import mask as coco_mask

from xdmap import artifacts, io, labels
from xdmap.config import load_schema
from xdmap.detect import masks
from xdmap.detect.base import Detection, DetectionError, check_detection, detect_drive
from xdmap.detect.factory import DETECTORS, make_detector
from xdmap.detect.imported import ImportedDetector
from xdmap.detect.masks import mask_of
from xdmap.formats.coco_panoptic import id_to_rgb
from xdmap.detect.mask2former import Mask2FormerDetector, map_labels
from xdmap.detect.simulated import ErrorModel, SimulatedDetector
from xdmap.drive import RawDrive

H, W = 60, 120


def test_rle_round_trip_is_coco_compatible():
    mask = np.zeros((H, W), bool)
    mask[10:30, 5:9] = True
    mask[40:45, 100:118] = True
    counts = masks.encode(mask)
    assert np.array_equal(masks.decode(counts, H, W), mask)
    rle = {"size": [H, W], "counts": counts.encode()}
    assert coco_mask.area(rle) == mask.sum()  # what pycocotools itself reads back
    assert masks.bbox(mask) == (5.0, 10.0, 113.0, 35.0)
    assert list(coco_mask.toBbox(rle)) == list(masks.bbox(mask))
    parts = masks.contours(mask)
    assert len(parts) == 2 and all(p.dtype == np.int32 for p in parts)
    first = min(parts, key=lambda p: p[:, 1].min())
    assert first[:, 0].min() == 5 and first[:, 0].max() == 8 and first[:, 1].max() == 29


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**32 - 1), st.sampled_from([0.02, 0.3, 0.9]))
def test_masks_from_their_box_equal_pycocotools_and_opencv_on_the_whole_image(h, w, seed, density):
    """encode, bbox and contours work on the mask's bounding box; the results equal those of
    pycocotools and OpenCV on the whole image, for masks on the image's edges too."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((h, w), bool)
    y0, x0 = rng.integers(0, h), rng.integers(0, w)
    y1, x1 = rng.integers(y0, h) + 1, rng.integers(x0, w) + 1
    mask[y0:y1, x0:x1] = rng.random((y1 - y0, x1 - x0)) < density
    whole = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))["counts"].decode("ascii")
    assert masks.encode(mask) == whole
    found, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    ours = masks.contours(mask)
    assert len(ours) == len(found) and all(np.array_equal(a, b.reshape(-1, 2)) for a, b in zip(ours, found))
    if mask.any():
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        assert masks.bbox(mask) == (cols[0], rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1)
    full = np.ones((h, w), bool)
    assert masks.encode(full) == coco_mask.encode(np.asfortranarray(full.astype(np.uint8)))["counts"].decode("ascii")


def test_a_mask_outside_the_image_is_refused():
    good = np.zeros((H, W), bool)
    good[1, 1] = True
    check_detection(Detection(labels.POLE, 0.9, good), (H, W), "here")
    with pytest.raises(DetectionError, match="here: field 'mask'.*shape \\(60, 120\\).*outside the image"):
        check_detection(Detection(labels.POLE, 0.9, np.ones((H + 5, W), bool)), (H, W), "here")
    with pytest.raises(DetectionError, match="empty mask"):
        check_detection(Detection(labels.POLE, 0.9, np.zeros((H, W), bool)), (H, W), "here")
    with pytest.raises(DetectionError, match="field 'class'"):
        check_detection(Detection(7, 0.9, good), (H, W), "here")
    with pytest.raises(DetectionError, match="field 'score'"):
        check_detection(Detection(labels.POLE, 1.5, good), (H, W), "here")


def _scene():
    """Per frame: a big pole (id 3, 600 px), a tiny pole (id 4, 4 px), a sign (id 5) at the left border,
    a tree trunk (id 6) and a mast arm (id 7) belonging to the big pole."""
    ids = np.zeros((H, W), np.uint16)
    ids[5:55, 20:32] = 3
    ids[30:32, 60:62] = 4
    ids[20:35, 0:10] = 5
    ids[10:50, 80:86] = 6
    ids[5:9, 32:50] = 7
    objects = pd.DataFrame({"id": [3, 4, 5, 6, 7], "kind": ["pole", "pole", "sign", "tree_trunk", "mast_arm"],
                            "label": [labels.POLE, labels.POLE, labels.TRAFFIC_SIGN, labels.BACKGROUND, labels.POLE],
                            "instance": [3, 4, 5, 6, 3]})
    return objects, ids


def test_simulated_detector_without_errors_returns_the_true_instances():
    objects, ids = _scene()
    errors = ErrorModel(miss_rate=0, half_area_px=0, border_px=0, border_miss_rate=0, boundary_px=0,
                        confusion_rate=0, false_positive_rate=0, min_area_px=1)
    found = SimulatedDetector(objects, lambda frame: ids, "fake", errors, seed=0).detect(0, np.zeros((H, W, 3), np.uint8))
    by_area = sorted(found, key=lambda d: -d.mask.sum())
    assert [d.label for d in by_area] == [labels.POLE, labels.TRAFFIC_SIGN, labels.POLE]
    assert np.array_equal(by_area[0].mask, np.isin(ids, [3, 7]))  # the pole with its mast arm, one instance
    assert np.array_equal(by_area[1].mask, ids == 5) and np.array_equal(by_area[2].mask, ids == 4)


def test_simulated_error_rates_follow_the_config():
    objects, ids = _scene()
    errors = ErrorModel(miss_rate=0.1, half_area_px=30, border_px=2, border_miss_rate=0.5, boundary_px=0.7,
                        confusion_rate=0.1, false_positive_rate=0.2, min_area_px=1)
    det = SimulatedDetector(objects, lambda frame: ids, "fake", errors, seed=1)
    results = [det.detect(f, np.zeros((H, W, 3), np.uint8)) for f in range(400)]
    big = np.isin(ids, [3, 7])

    def found(pred):
        return np.mean([any(pred(d) for d in r) for r in results])

    def overlaps(region):
        return lambda d: (d.mask & region).sum() > 0.5 * d.mask.sum()

    # the big pole (624 px): missed ~10 %; the tiny one (4 px): P = 0.9 * 16 / (16 + 900) ~ 1.6 %
    assert found(overlaps(big)) == pytest.approx(0.9, abs=0.05)
    assert found(overlaps(ids == 4)) < 0.06
    # the sign touches the border: half are missed on top of the 10 %, and the rest lose 2 columns
    assert found(overlaps(ids == 5)) == pytest.approx(0.9 * 0.5, abs=0.08)
    signs = [d for r in results for d in r if overlaps(ids == 5)(d)]
    assert all(not d.mask[:, :2].any() for d in signs)
    # the trunk turns up as a pole in ~20 % of the images, with a lower score
    trunks = [d for r in results for d in r if overlaps(ids == 6)(d)]
    assert len(trunks) / 400 == pytest.approx(0.2, abs=0.05) and all(d.label == labels.POLE for d in trunks)
    assert max(d.score for d in trunks) < 0.75 <= max(d.score for r in results for d in r)
    # class confusion ~10 % of the true detections
    poles = [d for r in results for d in r if overlaps(big)(d)]
    assert np.mean([d.label != labels.POLE for d in poles]) == pytest.approx(0.1, abs=0.05)
    # the boundary moves, by about a pixel
    iou = [(d.mask & big).sum() / (d.mask | big).sum() for d in poles]
    assert 0.7 < np.mean(iou) < 0.98
    # deterministic per seed and frame
    again = SimulatedDetector(objects, lambda frame: ids, "fake", errors, seed=1).detect(7, np.zeros((H, W, 3), np.uint8))
    assert [d.score for d in again] == [d.score for d in results[7]]


def test_an_object_on_each_edge_of_the_image_is_truncated_there_and_nowhere_else():
    """The detector works on each object's bounding box: an object on the top, bottom, left or
    right edge is found at that edge (and truncated by border_px), one a pixel inside is not."""
    ids = np.zeros((H, W), np.uint16)
    ids[0:6, 40:50], ids[H - 6:H, 40:50], ids[20:30, 0:6], ids[20:30, W - 6:W] = 3, 4, 5, 6
    ids[1:7, 60:70] = 7  # one row below the top edge
    objects = pd.DataFrame({"id": [3, 4, 5, 6, 7], "kind": ["sign"] * 5, "label": [labels.TRAFFIC_SIGN] * 5,
                            "instance": [3, 4, 5, 6, 7]})
    errors = ErrorModel(miss_rate=0, half_area_px=0, border_px=2, border_miss_rate=0, boundary_px=0,
                        confusion_rate=0, false_positive_rate=0, min_area_px=1)
    found = SimulatedDetector(objects, lambda frame: ids, "fake", errors, seed=0).detect(0, np.zeros((H, W, 3), np.uint8))
    inner = np.zeros((H, W), bool)
    inner[2:H - 2, 2:W - 2] = True
    assert len(found) == 5
    for k, d in zip((3, 4, 5, 6, 7), found):  # in increasing instance order
        assert np.array_equal(d.mask, (ids == k) & (inner if k != 7 else True)), k


def _tiny_checkpoint(path, id2label):
    import torch
    from transformers import (Mask2FormerConfig, Mask2FormerForUniversalSegmentation, Mask2FormerImageProcessor,
                              SwinConfig)

    backbone = SwinConfig(embed_dim=16, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], window_size=4, image_size=64,
                          out_features=["stage1", "stage2", "stage3", "stage4"])
    config = Mask2FormerConfig(backbone_config=backbone, id2label=id2label,
                               label2id={v: k for k, v in id2label.items()}, num_queries=8, hidden_dim=32,
                               mask_feature_size=32, feature_size=32, encoder_layers=1, decoder_layers=2,
                               num_attention_heads=2, encoder_feedforward_dim=32, dim_feedforward=32,
                               use_pretrained_backbone=False)
    torch.manual_seed(0)
    Mask2FormerForUniversalSegmentation(config).save_pretrained(path)
    Mask2FormerImageProcessor(size={"height": 64, "width": 128}).save_pretrained(path)
    return path


MAPILLARY_LIKE = {0: "Pole", 1: "Traffic Light", 2: "Traffic Sign (Front)", 3: "Traffic Sign (Back)", 4: "Car"}


def test_mask2former_runs_from_a_saved_checkpoint(tmp_path):
    path = _tiny_checkpoint(tmp_path / "m2f", MAPILLARY_LIKE)
    section = {"kind": "mask2former", "mask2former": {"checkpoint": str(path), "device": "cpu", "score_threshold": 0.0,
                                                      "mask_threshold": 0.5, "class_map": None}}
    detector = make_detector(section, None, 0)
    assert isinstance(detector, Mask2FormerDetector)
    assert detector.mapping == {0: labels.POLE, 1: labels.TRAFFIC_LIGHT, 2: labels.TRAFFIC_SIGN, 3: labels.TRAFFIC_SIGN}
    image = np.random.default_rng(0).integers(0, 255, (72, 192, 3), dtype=np.uint8)
    found = detector.detect(0, image)
    assert found, "a random model with threshold 0 still proposes segments"
    for det in found:
        check_detection(det, (72, 192), "mask2former")
    # the same weights give the same detections
    again = make_detector(section, None, 0).detect(0, image)
    assert [d.score for d in again] == [d.score for d in found]


def test_a_checkpoint_whose_classes_cannot_be_mapped_is_an_error(tmp_path):
    path = _tiny_checkpoint(tmp_path / "coco", {0: "person", 1: "car", 2: "dog"})
    with pytest.raises(DetectionError, match="no label maps to pole.*checkpoint labels: car, dog, person"):
        Mask2FormerDetector(path, {"pole": "pole"})
    with pytest.raises(DetectionError, match="unknown class"):
        map_labels(MAPILLARY_LIKE, {"Pole": "lamp"}, "x")
    with pytest.raises(DetectionError, match="config.json"):
        Mask2FormerDetector(tmp_path / "nothing", {"pole": "pole"})


def _panoptic(tmp_path, shape=(H, W)):
    ids = np.zeros(shape, np.int64)
    ids[10:40, 10:14] = 1001
    ids[5:15, 50:60] = 2002
    ids[30:50, 90:95] = 3003
    (tmp_path / "png").mkdir()
    io.save_png(tmp_path / "png" / "000004.png", id_to_rgb(ids))
    data = {"images": [{"id": 4, "file_name": "000004.jpg", "height": shape[0], "width": shape[1]}],
            "annotations": [{"image_id": 4, "file_name": "000004.png", "segments_info": [
                {"id": 1001, "category_id": 1, "score": 0.8}, {"id": 2002, "category_id": 2},
                {"id": 3003, "category_id": 9}]}],
            "categories": [{"id": 1, "name": "Pole", "isthing": 1}, {"id": 2, "name": "traffic-sign", "isthing": 1},
                           {"id": 9, "name": "road", "isthing": 0}]}
    (tmp_path / "panoptic.json").write_text(json.dumps(data))
    return ids


def test_imported_coco_panoptic_masks(tmp_path):
    ids = _panoptic(tmp_path)
    det = ImportedDetector(tmp_path / "panoptic.json", tmp_path / "png", {"pole": "pole", "traffic sign": "traffic_sign"},
                           (H, W))
    found = det.detect(4, np.zeros((H, W, 3), np.uint8))
    assert [(d.label, d.score) for d in found] == [(labels.POLE, 0.8), (labels.TRAFFIC_SIGN, 1.0)]
    assert np.array_equal(found[0].mask, ids == 1001) and np.array_equal(found[1].mask, ids == 2002)
    assert det.counts["unmapped_category"] == 1 and det.counts["unmapped_category:road"] == 1
    assert det.detect(5, np.zeros((H, W, 3), np.uint8)) == []  # no annotation: no detections


def test_imported_masks_of_another_size_or_unmappable_categories_are_errors(tmp_path):
    _panoptic(tmp_path, shape=(H + 2, W))
    det = ImportedDetector(tmp_path / "panoptic.json", tmp_path / "png", {"pole": "pole"}, (H, W))
    with pytest.raises(DetectionError, match="000004.png: field 'image'.*outside the image"):
        det.detect(4, np.zeros((H, W, 3), np.uint8))
    with pytest.raises(DetectionError, match="field 'categories': no category maps.*Pole, road, traffic-sign"):
        ImportedDetector(tmp_path / "panoptic.json", tmp_path / "png", {"lamp": "pole"}, (H, W))
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(DetectionError, match="broken.json: expected a COCO panoptic JSON"):
        ImportedDetector(tmp_path / "broken.json", tmp_path / "png", {"pole": "pole"}, (H, W))


@pytest.mark.parametrize("edit, field, found", [
    (lambda seg: seg.update(category_id=7), "annotations[0].segments_info[1].category_id",
     "expected an id that 'categories' defines (1, 2, 9), found 7 (file '000004.png')"),
    (lambda seg: seg.pop("category_id"), "annotations[0].segments_info[1].category_id", "expected an integer, found None"),
    (lambda seg: seg.update(id="2002"), "annotations[0].segments_info[1].id", "expected an integer, found '2002'"),
])
def test_imported_segments_with_an_undefined_category_or_no_ids_stop_the_import(tmp_path, edit, field, found):
    _panoptic(tmp_path)
    data = json.loads((tmp_path / "panoptic.json").read_text())
    edit(data["annotations"][0]["segments_info"][1])
    (tmp_path / "panoptic.json").write_text(json.dumps(data))
    with pytest.raises(DetectionError) as info:
        ImportedDetector(tmp_path / "panoptic.json", tmp_path / "png", {"pole": "pole"}, (H, W))
    assert str(info.value) == f"{tmp_path / 'panoptic.json'}: field '{field}': {found}"


def test_detections_table_of_a_simulated_drive_round_trips(ci_drive, ci_config, tmp_path):
    drive = RawDrive.open(ci_drive)
    detector = make_detector(ci_config["detector"], drive, ci_config["seed"])
    table = detect_drive(detector, drive)
    assert len(table) > 20 and set(table["class"]) <= set(labels.OBJECT_CLASSES)
    assert list(table["detection"]) == list(range(len(table)))
    path = tmp_path / "detections.parquet"
    artifacts.DETECTIONS.save(path, table, sequence="ci_a")
    loaded = artifacts.DETECTIONS.load(path, sequence="ci_a")
    pd.testing.assert_frame_equal(loaded, table)
    row = loaded.iloc[len(loaded) // 2]
    mask = mask_of(row)
    assert mask.shape == (72, 192) and mask.sum() == row["area"]
    assert (row["bbox_w"], row["bbox_h"]) == masks.bbox(mask)[2:]
    xy = np.concatenate([np.asarray(c).reshape(-1, 2) for c in row["contours"]])
    assert mask[xy[:, 1], xy[:, 0]].all()  # contour pixels are mask pixels
    # most detections sit on a true object of their class
    ids = drive.camera_ids(int(row["frame"]))
    assert np.isin(ids[mask], drive.truth_objects()["id"]).mean() > 0.5
    with pytest.raises(artifacts.ArtifactError, match="field 'score': expected the detections columns"):
        artifacts.DETECTIONS.save(path, table.drop(columns=["score"]), sequence="ci_a")


def test_the_factory_knows_exactly_the_kinds_of_the_schema():
    kinds = load_schema()["$defs"]["detector"]["properties"]["kind"]["enum"]
    assert sorted(DETECTORS) == sorted(kinds)
    with pytest.raises(ValueError, match="unknown detector 'yolo'"):
        make_detector({"kind": "yolo"}, None, 0)
