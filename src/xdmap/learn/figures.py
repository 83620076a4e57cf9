"""Prediction figures in the style of the paper's: one evaluated test frame as a range image, the
XD-MAP pseudo label, the XD-MAP-trained prediction, the B2 pseudo label, the B2-trained prediction
and the truth; and a bird's-eye view of the 3D predictions against the truth."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from xdmap import labels, plotting
from xdmap.drive import RawDrive
from xdmap.learn import predictions
from xdmap.learn.data import evaluated_frames
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.inputs import NetworkInputs
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import project_points


def figure_frame(drive: RawDrive, frames: np.ndarray) -> int:
    """The evaluated frame with the most true object points (the first among equals)."""
    counts = [int(np.isin(drive.truth_points(int(f))["semantic"], labels.OBJECT_CLASSES).sum()) for f in frames]
    return int(frames[int(np.argmax(counts))])


def prediction_figures(drive: RawDrive, track: PoseTrack, split, inputs: NetworkInputs,
                       pseudo: list[SequenceLabels], predicted_2d: dict[str, str], predicted_3d: str | None
                       ) -> tuple[Figure, Figure]:
    """(range-image panels, bird's-eye view). pseudo: the labels of the variants shown (XD-MAP
    first); predicted_2d: {variant: folder of its seed-0 semantic predictions of this sequence};
    predicted_3d: the folder of the XD-MAP 3D predictions of this sequence, or None."""
    frames = evaluated_frames(split)
    if len(frames) == 0:
        raise ValueError(f"{drive.meta.sequence}: no evaluated frame to show")
    frame = figure_frame(drive, frames)
    xyz = scan_at_reference(drive, frame, track, inputs.motion_compensation)
    proj = project_points(xyz, drive.meta.lidar)
    truth = drive.truth_points(frame)
    truth_image = np.where(proj.valid, truth["semantic"][proj.index], labels.BACKGROUND).astype(np.uint8)
    rows = {}
    for lab in pseudo:
        rows[f"{lab.variant}: pseudo label"] = lab.semantic[lab.index(frame)]
        if lab.variant in predicted_2d:
            sem, _ = predictions.read_2d(predicted_2d[lab.variant], {frame})[frame]
            rows[f"trained on {lab.variant}: prediction"] = np.where(proj.valid, sem, labels.BACKGROUND)
    rows["truth"] = truth_image
    panels = plotting.label_overlays(np.where(proj.valid, proj.range, -1.0), rows, frame)
    layers = {"truth": truth["semantic"]}
    if predicted_3d is not None:
        layers["3D prediction (trained on XD-MAP)"] = predictions.read_3d(predicted_3d)[frame]
    return panels, bev(xyz, layers, f"{drive.meta.sequence} frame {frame}")


def bev(xyz: np.ndarray, layers: dict[str, np.ndarray], title: str, extent_m: float = 50.0) -> Figure:
    """Bird's-eye view of a scan's points (LiDAR frame), one panel per layer of per-point classes."""
    fig = Figure(figsize=(5 * len(layers), 5), dpi=110)
    near = (np.abs(xyz[:, 0]) < extent_m) & (np.abs(xyz[:, 1]) < extent_m)
    for k, (name, sem) in enumerate(layers.items()):
        ax = fig.add_subplot(1, len(layers), k + 1)
        obj = near & np.isin(sem, labels.OBJECT_CLASSES)
        ax.scatter(xyz[near & ~obj, 0], xyz[near & ~obj, 1], s=0.2, c=[[0.75, 0.75, 0.75]], linewidths=0)
        ax.scatter(xyz[obj, 0], xyz[obj, 1], s=2.0, c=[plotting.class_colour(int(c)) for c in sem[obj]], linewidths=0)
        ax.set_aspect("equal")
        ax.set_xlim(-extent_m, extent_m)
        ax.set_ylim(-extent_m, extent_m)
        ax.set_title(f"{title}: {name}", fontsize=8)
        ax.set_xlabel("x (m)")
    fig.tight_layout()
    return fig
