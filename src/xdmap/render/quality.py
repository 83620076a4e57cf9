"""Label quality against the synthetic truth (rules label_quality and label_table; evaluation
only: it reads truth/).

Per rendered frame of a variant: 2D over the pixels that hold a return (all around, and inside
the camera view only), 2D without the dilation (XD-MAP), panoptic 2D, and 3D over points; and
2D and 3D within the variant's range tau of the sensor (:func:`within_range`, the same
definition of distance that rendering uses: XD-MAP labels nothing farther, by design).
Sequences are pooled by summing the counts (:meth:`LabelQuality.pooled`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.artifacts import CONFUSIONS, LabelQuality, SequenceLabels
from xdmap.drive import RawDrive
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.baselines import camera_view
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import within_range
from xdmap.variants import Variant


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
