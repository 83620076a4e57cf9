"""Label quality against the synthetic truth (rules label_quality and label_table; evaluation
only: it reads truth/).

Per rendered frame of a variant: 2D over the pixels that hold a return (all around, and inside
the camera view only), 2D without the dilation (XD-MAP), panoptic 2D, and 3D over points; and
2D and 3D within the variant's range tau of the sensor (:func:`within_range`, the same
definition of distance that rendering uses: XD-MAP labels nothing farther, by design).
Sequences are pooled by summing the counts (:meth:`LabelQuality.pooled`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.artifacts import ArtifactError, RecordArtifact
from xdmap.drive import RawDrive
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.baselines import camera_view
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import within_range
from xdmap.variants import Variant


CONFUSIONS = ("cm2d", "cm2d_fov", "cm2d_undilated", "cm2d_fov_undilated", "cm3d", "cm2d_range", "cm3d_range")
"""2D all around, 2D inside the camera view, 2D without the dilation all around and in view
(XD-MAP only), 3D, and 2D and 3D within the variant's range tau."""


@dataclass(eq=False)
class LabelQuality:
    """Confusion matrices (CONFUSIONS; the undilated ones None for baselines) and panoptic counts of
    one variant's labels against the truth. Pooling sums the counts."""

    confusion: dict[str, ConfusionMatrix | None]
    panoptic: PanopticQuality

    @staticmethod
    def pooled(parts: list["LabelQuality"]) -> "LabelQuality":
        confusion = {}
        for name in CONFUSIONS:
            cms = [p.confusion[name] for p in parts if p.confusion[name] is not None]
            confusion[name] = ConfusionMatrix(counts=np.sum([c.counts for c in cms], axis=0),
                                              missed=np.sum([c.missed for c in cms], axis=0)) if cms else None
        pq = PanopticQuality(min_points=parts[0].panoptic.min_points)
        for k in ("tp", "fp", "fn", "iou_sum"):
            for c in pq.classes:
                getattr(pq, k)[c] = sum(getattr(p.panoptic, k)[c] for p in parts)
        return LabelQuality(confusion, pq)


_LABEL_QUALITY = RecordArtifact("label_quality", (*CONFUSIONS, "pq"), keys=("variant", "sequence"))


def save_label_quality(path: str | Path, quality: LabelQuality, variant: str, sequence: str) -> None:
    record = {name: None if cm is None else {"counts": cm.counts.tolist(), "missed": cm.missed.tolist()}
              for name, cm in quality.confusion.items()}
    pq = quality.panoptic
    record["pq"] = {"min_points": pq.min_points, **{k: {str(c): float(v) for c, v in getattr(pq, k).items()}
                                                    for k in ("tp", "fp", "fn", "iou_sum")}}
    _LABEL_QUALITY.save(path, record, variant=variant, sequence=sequence)


def load_label_quality(path: str | Path) -> tuple[dict[str, str], LabelQuality]:
    """(identity {variant, sequence}, the quality)."""
    keys, record = _LABEL_QUALITY.load_keyed(path)
    try:
        confusion = {name: None if record[name] is None else
                     ConfusionMatrix(counts=np.asarray(record[name]["counts"], np.int64),
                                     missed=np.asarray(record[name]["missed"], np.int64)) for name in CONFUSIONS}
        pq = PanopticQuality(min_points=int(record["pq"]["min_points"]))
        for k in ("tp", "fp", "fn", "iou_sum"):
            for c in pq.classes:
                getattr(pq, k)[c] = float(record["pq"][k][str(c)])
    except (KeyError, TypeError, ValueError) as err:
        raise ArtifactError(path, "cm*/pq", "confusion counts and panoptic counts per class", repr(err)) from err
    return keys, LabelQuality(confusion, pq)


def label_quality(drive: RawDrive, rendered: SequenceLabels, track: PoseTrack,
                  panoptic_min_points: int = 1) -> LabelQuality:
    """The confusion matrices and panoptic counts of one variant's labels (see the module doc)."""
    meta = drive.meta
    variant = Variant.parse(rendered.variant)
    cm = {name: ConfusionMatrix() for name in CONFUSIONS}
    pq = PanopticQuality(min_points=panoptic_min_points)
    for k, frame in enumerate(rendered.frames.astype(int)):
        truth = drive.truth_points(frame)
        xyz = scan_at_reference(drive, frame, track, variant.motion_compensation)
        proj = project_points(xyz, meta.lidar)
        valid = proj.valid
        winner = proj.index[valid]
        ref_sem, ref_inst = truth["semantic"][winner], truth["instance"][winner]
        sem, inst = rendered.semantic[k][valid], rendered.instance[k][valid]
        cm["cm2d"].accumulate(sem, ref_sem)
        in_view = camera_view(xyz, proj.index, meta.lidar, meta.camera, meta.T_camera_lidar)[0][valid]
        cm["cm2d_fov"].accumulate(sem[in_view], ref_sem[in_view])
        if variant.method == "xdmap":
            undilated = rendered.semantic_undilated[k][valid]
            cm["cm2d_undilated"].accumulate(undilated, ref_sem)
            cm["cm2d_fov_undilated"].accumulate(undilated[in_view], ref_sem[in_view])
        pq.accumulate(sem, inst, ref_sem, ref_inst)
        near = within_range(xyz[winner], variant.range_m)
        cm["cm2d_range"].accumulate(sem[near], ref_sem[near])
        point_sem, _ = rendered.points(k)
        cm["cm3d"].accumulate(point_sem, truth["semantic"])
        point_near = within_range(xyz, variant.range_m)
        cm["cm3d_range"].accumulate(point_sem[point_near], truth["semantic"][point_near])
    if variant.method != "xdmap":
        cm["cm2d_undilated"] = cm["cm2d_fov_undilated"] = None
    return LabelQuality(cm, pq)


def quality_row(variant: str, sequence: str, q: LabelQuality) -> dict:
    """One table row: IoU per class, mIoU, pixel recall per class, PQ/SQ/RQ (2D); IoU, mIoU (3D)."""
    row = {"variant": variant, "sequence": sequence}
    for name in ("2d", "2d_fov", "2d_undilated", "2d_fov_undilated", "3d", "2d_range", "3d_range"):
        cm = q.confusion[f"cm{name}"]
        iou = cm.iou() if cm is not None else np.full(4, np.nan)
        for c in labels.OBJECT_CLASSES:
            row[f"iou{name}_{labels.class_name(c)}"] = 100 * iou[c]
        row[f"miou{name}"] = 100 * cm.miou() if cm is not None else np.nan
    for name in ("2d", "2d_range"):
        recall = q.confusion[f"cm{name}"].recall()
        for c in labels.OBJECT_CLASSES:
            row[f"recall{name}_{labels.class_name(c)}"] = 100 * recall[c]
    for k, v in q.panoptic.mean().items():
        row[f"{k}_th"] = 100 * v
    return row


def quality_table(records: list[tuple[dict[str, str], LabelQuality]]) -> pd.DataFrame:
    """Rows per (variant, sequence) of ({variant, sequence}, quality) records, each variant's rows
    followed by its pooled 'all' row; variants and sequences in the order of the records."""
    by_variant: dict[str, list[tuple[str, LabelQuality]]] = {}
    for keys, q in records:
        by_variant.setdefault(keys["variant"], []).append((keys["sequence"], q))
    rows = []
    for variant, parts in by_variant.items():
        seqs = [s for s, _ in parts]
        if len(set(seqs)) != len(seqs):
            raise ValueError(f"label quality of {variant}: a sequence twice among {seqs}")
        rows += [quality_row(variant, seq, q) for seq, q in parts]
        rows.append(quality_row(variant, "all", LabelQuality.pooled([q for _, q in parts])))
    return pd.DataFrame(rows)
