"""Render one variant's labels for one sequence (rule render_labels).

Frames rendered: the sequence's training frames sampled at the variant's rate, plus every
evaluated test frame (architecture section 6, :func:`xdmap.split.frames_used`). Per frame the scan
is deskewed to the trigger pose (motion compensation on) or used as measured (off), and
labelled by XD-MAP (the map within the variant's range tau) or a baseline (the frame's
detections, camera view only; the range does not apply to them). The result is an
:class:`xdmap.render.labelset.SequenceLabels` (labels.npz), written a frame at a time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pandas as pd
from tqdm import tqdm

from xdmap import artifacts
from xdmap.drive import RawDrive
from xdmap.mapping.empty import refuse_empty
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.parallel import even_part
from xdmap.render.baselines import BaselineParams, render_baseline
from xdmap.render.labelset import FrameLabels, SequenceLabels, load_labels
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import LabelParams, render_xdmap
from xdmap.split import frames_used
from xdmap.variants import Variant

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderParams:
    labels: LabelParams = LabelParams()
    baseline: BaselineParams = BaselineParams()
    allow_empty_map: bool = False

    @staticmethod
    def from_config(section: dict) -> "RenderParams":
        """From the rule's label parameters (xdmap.workflow.label_params: the validated ``labels``
        section and mapping.allow_empty; tau comes with each variant)."""
        return RenderParams(
            LabelParams(min_area_deg2=section["min_area_deg2"], dilate_deg=section["dilate_deg"],
                        margin_traffic_light_m=section["margin_traffic_light_m"],
                        margin_pole_m=section["margin_pole_m"], sign_depth_m=section["sign_depth_m"]),
            BaselineParams(section["baseline_depth_percentile"], section["b1_depth_margin_m"]),
            section["allow_empty_map"])


def label_frames(drive: RawDrive, variant: Variant, split: pd.DataFrame, part: tuple[int, int] | None = None
                 ) -> np.ndarray:
    """The frames a variant's labels cover (:func:`xdmap.split.frames_used`), or part ``(i, n)``
    (0-based) of them: the i-th of n even shares, in order."""
    frames = np.asarray(frames_used(split, drive.meta.frame_rate_hz, variant.rate_hz), np.int64)
    return frames if part is None else even_part(frames, *part)


def render_frames(drive: RawDrive, variant: Variant, table: pd.DataFrame, detections: pd.DataFrame,
                  track: PoseTrack, split: pd.DataFrame, params: RenderParams = RenderParams(),
                  part: tuple[int, int] | None = None) -> Iterator[tuple[int, FrameLabels]]:
    """(frame, labels) of every frame the variant uses (or of part ``(i, n)`` of them), in order, one
    at a time (a writer streams them: write_labels); table: the map (artifacts.MAP),
    split: this sequence's. Each frame's labels depend on that frame alone."""
    meta = drive.meta
    if variant.method == "xdmap":
        refuse_empty(table, f"{meta.sequence}: labels {variant.name}: map", params.allow_empty_map)
    frames = label_frames(drive, variant, split, part)
    zeros = np.zeros(meta.lidar.shape, np.uint8)
    by_frame = {int(f): rows for f, rows in detections.groupby("frame")} if len(detections) else {}
    for frame in tqdm(frames, desc=f"labels {variant.name} {meta.sequence}", unit="frame", mininterval=5.0):
        xyz = scan_at_reference(drive, frame, track, variant.motion_compensation)
        if variant.method == "xdmap":
            T_world_lidar = track.at(np.array([drive.trigger_time(frame)]))[0] @ meta.T_vehicle_lidar
            out = render_xdmap(xyz, T_world_lidar, table, meta.lidar, variant.range_m, params.labels)
            undilated = out.semantic_undilated
        else:
            proj = project_points(xyz, meta.lidar)
            rows = by_frame.get(frame, detections.iloc[:0])
            out = render_baseline(variant.method, xyz, proj.index, rows, meta.lidar, meta.camera, meta.T_camera_lidar,
                                  params.baseline)
            undilated = zeros
        yield frame, FrameLabels(np.asarray(out.semantic, np.uint8), np.asarray(out.instance, np.uint32), undilated,
                                 np.asarray(out.point_semantic, np.uint8), np.asarray(out.point_instance, np.uint32))
    n_eval = int(split["evaluate"].sum())
    if part is None:
        log.info("%s %s: %d frames rendered (%d training frames at %g Hz and %d evaluated test frames)",
                 variant.name, meta.sequence, len(frames), len(frames) - n_eval, variant.rate_hz, n_eval)
    else:
        log.info("%s %s: part %d of %d, %d frames rendered", variant.name, meta.sequence, part[0] + 1, part[1],
                 len(frames))


def joined_parts(drive: RawDrive, variant: Variant, split: pd.DataFrame, parts: list[str | Path]
                 ) -> Iterator[tuple[int, FrameLabels]]:
    """(frame, labels) of the variant's frames, in order, read from the labels.npz of its parts
    (rule render_labels_part) a frame at a time: written by write_labels, the bytes of one
    whole render. Parts of another variant, sequence or image shape, or that do not hold each of the
    variant's frames once, are an ArtifactError naming the part."""
    loaded = [load_labels(p, variant=variant.name, sequence=drive.meta.sequence) for p in parts]
    expected = label_frames(drive, variant, split)
    held = np.concatenate([lab.frames for lab in loaded]) if loaded else np.zeros(0, np.int64)
    for path, lab in zip(parts, loaded):
        if lab.image_shape != tuple(drive.meta.lidar.shape):
            raise artifacts.ArtifactError(path, "image_shape", f"the drive's {tuple(drive.meta.lidar.shape)}",
                                          str(lab.image_shape))
    if sorted(held.tolist()) != expected.tolist():  # (a frame held twice makes it longer)
        missing = sorted(set(expected.tolist()) - set(held.tolist()))[:5]
        extra = sorted(set(held.tolist()) - set(expected.tolist()))[:5]
        raise artifacts.ArtifactError(parts[0] if parts else "(no parts)", "frames",
                                      f"each of the variant's {len(expected)} frames in one of {len(parts)} parts",
                                      f"{len(held)} frames; missing {missing}, unexpected {extra}")
    where = {int(f): (k, j) for k, lab in enumerate(loaded) for j, f in enumerate(lab.frames)}
    for frame in expected.tolist():
        k, j = where[frame]
        yield frame, loaded[k].frame_labels(j)


def render_sequence(drive: RawDrive, variant: Variant, table: pd.DataFrame, detections: pd.DataFrame,
                    track: PoseTrack, split: pd.DataFrame, params: RenderParams = RenderParams()) -> SequenceLabels:
    """:func:`render_frames` held in memory, for small sequences (the resolution study's)."""
    return SequenceLabels.from_frames(variant.name, drive.meta.sequence, drive.meta.lidar.shape,
                                      render_frames(drive, variant, table, detections, track, split, params))
