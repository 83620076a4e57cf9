"""The label figures (rule label_figures): range-image overlays of one frame, XD-MAP beside the
baselines (the paper's Fig. 4), and XD-MAP instance size against distance (its Fig. 8)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from xdmap import figures, plotting
from xdmap.drive import RawDrive
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import project_points
from xdmap.variants import Variant


def instance_sizes(rendered: SequenceLabels, ranges: list[np.ndarray]) -> pd.DataFrame:
    """Per (frame, instance) of a rendering: its height and width in the range image (px) and its
    distance (20th percentile of the range of its pixels that hold a return, m: the dilated rim
    also holds background behind the object); ranges: the frames' range images."""
    rows = []
    for k, frame in enumerate(rendered.frames.astype(int)):
        inst, rng = rendered.instance[k], ranges[k]
        for ident in np.unique(inst[inst > 0]):
            rr, cc = np.nonzero(inst == ident)
            hit = rng[rr, cc]
            if not (hit > 0).any():
                continue
            rows.append({"frame": frame, "instance": int(ident), "distance_m": float(np.percentile(hit[hit > 0], 20)),
                         "height_px": int(np.ptp(rr) + 1), "width_px": int(len(np.unique(cc)))})  # columns: seam-safe
    return pd.DataFrame(rows, columns=["frame", "instance", "distance_m", "height_px", "width_px"])


def overlay_frame(rendered: SequenceLabels) -> int | None:
    """The frame shown in the overlays: the one with the most instances (None: nothing rendered)."""
    if len(rendered.frames) == 0:
        return None
    counts = [len(np.unique(i[i > 0])) for i in rendered.instance]
    return int(rendered.frames[int(np.argmax(counts))])


def label_figures(drive: RawDrive, track: PoseTrack, variants: list[SequenceLabels]) -> tuple[Figure, Figure]:
    """(overlays, size vs distance) of one sequence from one XD-MAP variant's labels and any
    others, shown below it (in their order) where they rendered the overlay frame."""
    xdmaps = [v for v in variants if Variant.parse(v.variant).method == "xdmap"]
    if len(xdmaps) != 1:
        raise ValueError(f"label figures: expected one XD-MAP variant, found {[v.variant for v in xdmaps]}")
    xdmap = xdmaps[0]
    variants = [xdmap] + [v for v in variants if v is not xdmap]
    ranges = [project_points(scan_at_reference(drive, int(f), track, True), drive.meta.lidar).range
              for f in xdmap.frames]
    sizes = figures.size_vs_distance(instance_sizes(xdmap, ranges))
    frame = overlay_frame(xdmap)
    if frame is None:
        return plotting.label_overlays(np.zeros((1, 1)), {}, -1), sizes
    shown = {v.variant: v.semantic[v.index(frame)] for v in variants if frame in v.frames}
    return plotting.label_overlays(ranges[xdmap.index(frame)], shown, frame), sizes
