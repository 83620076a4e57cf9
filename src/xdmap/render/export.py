"""Label exports (rule export_labels): one variant's labels of one sequence as SemanticKITTI
(points; xdmap.formats.semantickitti) and COCO panoptic (range images;
xdmap.formats.coco_panoptic), under ``semantickitti/`` and ``coco_panoptic/`` of a fresh folder
that replaces the old one only when complete."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xdmap import io
from xdmap.drive import RawDrive
from xdmap.formats import coco_panoptic, semantickitti
from xdmap.render.labelset import SequenceLabels


def export_labels(out_dir: str | Path, drive: RawDrive, rendered: SequenceLabels) -> None:
    """Both exports into a fresh folder, atomically (nothing half-written on failure). The
    SemanticKITTI scans are the raw sweeps as measured, in the LiDAR frame."""
    with io.atomic_dir(out_dir) as tmp:
        sk = tmp / "semantickitti"
        counts = np.zeros(256, np.int64)
        for k, frame in enumerate(rendered.frames.astype(int)):
            scan = drive.scan(frame)
            semantic, instance = rendered.points(k)
            semantickitti.write_frame(sk, frame, np.concatenate([scan.xyz, scan.intensity[:, None]], axis=1),
                                      semantic, instance)
            counts += semantickitti.class_counts([semantic])
        semantickitti.write_label_map(sk, counts)
        coco_panoptic.write(tmp / "coco_panoptic", rendered.frames, rendered.semantic, rendered.instance)
