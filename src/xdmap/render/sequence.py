"""Render one variant's labels for one sequence, and score them against the synthetic truth.

Frames rendered: the sequence's training frames sampled at the variant's rate, plus every
evaluated test frame (DESIGN section 6). Per frame the scan is deskewed to the trigger pose
(motion compensation on) or used as measured (off), and labelled by XD-MAP (the map within
the variant's range) or a baseline (the frame's detections, camera view only; the range does
not apply to them).

labels.npz (results/labels/{variant}/{seq}/):
    frames          [F] int64
    semantic        [F,H,W] uint8   range-image labels (255: ignore, outside the camera view)
    instance        [F,H,W] uint32  element id (XD-MAP) or detection id + 1 (baselines), 0 = none
    semantic_undilated [F,H,W] uint8  XD-MAP without the one-pixel dilation (zeros for baselines)
    point_offsets   [F+1] int64     frame f's points are point_*[offsets[f]:offsets[f+1]]
    point_semantic  [P] uint8, point_instance [P] uint32  per point of the raw scan, in its order
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from tqdm import tqdm

from xdmap import labels
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.motion import PoseTrack, compensate
from xdmap.render.baselines import BaselineParams, camera_view, render_baseline
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import LabelParams, render_xdmap
from xdmap.variants import Variant, sampled_frames

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderParams:
    labels: LabelParams = LabelParams()
    baseline: BaselineParams = BaselineParams()
    panoptic_min_points: int = 1

    @staticmethod
    def from_config(section: dict) -> "RenderParams":
        """From the validated ``labels`` config section."""
        # element_range_m keeps its default here: each variant sets its own tau (render_sequence)
        return RenderParams(
            LabelParams(min_pixels=section["min_pixels"], dilate_px=section["dilate_px"],
                        margin_traffic_light_m=section["margin_traffic_light_m"],
                        margin_pole_m=section["margin_pole_m"], sign_depth_m=section["sign_depth_m"]),
            BaselineParams(section["baseline_depth_percentile"], section["b1_depth_margin_m"]),
            section["panoptic_min_points"])


def frames_to_render(split: pd.DataFrame, sequence: str, variant: Variant, frame_rate_hz: float) -> list[int]:
    part = split[split["sequence"] == sequence]
    train = sampled_frames(part.loc[part["split"] == "train", "frame"], frame_rate_hz, variant.rate_hz)
    return sorted(set(train) | set(part.loc[part["evaluate"], "frame"].astype(int)))


def _scan_in_reference(drive: RawDrive, frame: int, t: float, track: PoseTrack, mc: bool) -> np.ndarray:
    scan = drive.scan(frame)
    if mc:
        return compensate(scan.xyz, scan.t, t, track, drive.meta.T_vehicle_lidar)
    return scan.xyz.astype(np.float64)


def render_sequence(drive: RawDrive, variant: Variant, table: pd.DataFrame, detections: pd.DataFrame,
                    track: PoseTrack, split: pd.DataFrame, params: RenderParams = RenderParams()) -> dict[str, np.ndarray]:
    meta = drive.meta
    frames = frames_to_render(split, meta.sequence, variant, meta.frame_rate_hz)
    t_of = dict(zip(drive.frames["frame"].astype(int), drive.frames["t"].astype(float)))
    T_camera_lidar = se3.compose(se3.inverse(meta.T_vehicle_camera), meta.T_vehicle_lidar)
    label_params = replace(params.labels, element_range_m=float(variant.range_m))
    undilated = replace(label_params, dilate_px=0)
    sem, inst, sem0, psem, pinst, offsets = [], [], [], [], [], [0]
    by_frame = {int(f): rows for f, rows in detections.groupby("frame")} if len(detections) else {}
    for frame in tqdm(frames, desc=f"labels {variant.name} {meta.sequence}", unit="frame", mininterval=5.0):
        t = t_of[frame]
        xyz = _scan_in_reference(drive, frame, t, track, variant.motion_compensation)
        if variant.method == "xdmap":
            T_world_lidar = track.at(np.array([t]))[0] @ meta.T_vehicle_lidar
            out = render_xdmap(xyz, T_world_lidar, table, meta.lidar, label_params)
            sem0.append(render_xdmap(np.zeros((0, 3)), T_world_lidar, table, meta.lidar, undilated).semantic)
        else:
            proj = project_points(xyz, meta.lidar)
            rows = by_frame.get(frame, detections.iloc[:0])
            out = render_baseline(variant.method, xyz, proj.index, rows, meta.lidar, meta.camera, T_camera_lidar,
                                  params.baseline)
            sem0.append(np.zeros(meta.lidar.shape, np.uint8))
        sem.append(out.semantic)
        inst.append(out.instance)
        psem.append(out.point_semantic)
        pinst.append(out.point_instance)
        offsets.append(offsets[-1] + len(out.point_semantic))
    H, W = meta.lidar.shape
    log.info("%s %s: %d frames rendered (%d training frames at %g Hz and the evaluated test frames)",
             variant.name, meta.sequence, len(frames), len(frames) - int(split.loc[split["sequence"] == meta.sequence,
                                                                                  "evaluate"].sum()), variant.rate_hz)
    stack = (lambda xs, dtype: np.stack(xs).astype(dtype) if xs else np.zeros((0, H, W), dtype))
    return {"frames": np.array(frames, np.int64), "semantic": stack(sem, np.uint8), "instance": stack(inst, np.uint32),
            "semantic_undilated": stack(sem0, np.uint8), "point_offsets": np.array(offsets, np.int64),
            "point_semantic": np.concatenate(psem).astype(np.uint8) if psem else np.zeros(0, np.uint8),
            "point_instance": np.concatenate(pinst).astype(np.uint32) if pinst else np.zeros(0, np.uint32)}


def label_quality(drive: RawDrive, variant: Variant, rendered: dict[str, np.ndarray], track: PoseTrack,
                  panoptic_min_points: int = 1) -> dict:
    """Confusion matrices and panoptic counts of a variant's labels against the truth, over the
    rendered frames: 2D over pixels that hold a return (all around, and inside the camera view
    only), 2D without the dilation (XD-MAP), panoptic 2D, and 3D over points; and 2D and 3D
    within the variant's range tau of the sensor (XD-MAP labels nothing farther, by design)."""
    meta = drive.meta
    T_camera_lidar = se3.compose(se3.inverse(meta.T_vehicle_camera), meta.T_vehicle_lidar)
    t_of = dict(zip(drive.frames["frame"].astype(int), drive.frames["t"].astype(float)))
    cm2d, cm2d_fov, cm2d_undilated, cm3d = ConfusionMatrix(), ConfusionMatrix(), ConfusionMatrix(), ConfusionMatrix()
    cm2d_range, cm3d_range = ConfusionMatrix(), ConfusionMatrix()
    pq = PanopticQuality(min_points=panoptic_min_points)
    off = rendered["point_offsets"]
    for k, frame in enumerate(rendered["frames"].astype(int)):
        truth = drive.truth_points(frame)
        xyz = _scan_in_reference(drive, frame, t_of[frame], track, variant.motion_compensation)
        proj = project_points(xyz, meta.lidar)
        valid = proj.valid
        winner = proj.index[valid]
        ref_sem, ref_inst = truth["semantic"][winner], truth["instance"][winner]
        sem, inst = rendered["semantic"][k][valid], rendered["instance"][k][valid]
        cm2d.accumulate(sem, ref_sem)
        view, _ = camera_view(xyz, proj.index, meta.lidar, meta.camera, T_camera_lidar)
        in_view = view[valid]
        cm2d_fov.accumulate(sem[in_view], ref_sem[in_view])
        if variant.method == "xdmap":
            cm2d_undilated.accumulate(rendered["semantic_undilated"][k][valid], ref_sem)
        pq.accumulate(sem, inst, ref_sem, ref_inst)
        near = proj.range[valid] <= variant.range_m
        cm2d_range.accumulate(sem[near], ref_sem[near])
        point_sem = rendered["point_semantic"][off[k]:off[k + 1]]
        cm3d.accumulate(point_sem, truth["semantic"])
        point_near = np.linalg.norm(xyz, axis=1) <= variant.range_m
        cm3d_range.accumulate(point_sem[point_near], truth["semantic"][point_near])
    return {"cm2d": cm2d, "cm2d_fov": cm2d_fov, "cm2d_undilated": cm2d_undilated if variant.method == "xdmap" else None,
            "cm3d": cm3d, "cm2d_range": cm2d_range, "cm3d_range": cm3d_range, "pq": pq}


def quality_row(variant: str, sequence: str, q: dict) -> dict:
    """One table row: IoU per class, mIoU, pixel recall per class, PQ/SQ/RQ (2D); IoU, mIoU (3D)."""
    row = {"variant": variant, "sequence": sequence}
    for name, cm in (("2d", q["cm2d"]), ("2d_fov", q["cm2d_fov"]), ("2d_undilated", q["cm2d_undilated"]),
                     ("3d", q["cm3d"]), ("2d_range", q["cm2d_range"]), ("3d_range", q["cm3d_range"])):
        iou = cm.iou() if cm is not None else np.full(4, np.nan)
        for c in labels.OBJECT_CLASSES:
            row[f"iou{name}_{labels.class_name(c)}"] = 100 * iou[c]
        row[f"miou{name}"] = 100 * cm.miou() if cm is not None else np.nan
    for name in ("2d", "2d_range"):
        recall = q[f"cm{name}"].recall()
        for c in labels.OBJECT_CLASSES:
            row[f"recall{name}_{labels.class_name(c)}"] = 100 * recall[c]
    for k, v in q["pq"].mean().items():
        row[f"{k}_th"] = 100 * v
    return row


CONFUSIONS = ("cm2d", "cm2d_fov", "cm2d_undilated", "cm3d", "cm2d_range", "cm3d_range")


def quality_to_json(q: dict) -> dict:
    """The counts behind a quality result, so that sequences can be pooled by summing them."""
    out = {}
    for name in CONFUSIONS:
        cm = q[name]
        out[name] = None if cm is None else {"counts": cm.counts.tolist(), "missed": cm.missed.tolist()}
    pq = q["pq"]
    out["pq"] = {"min_points": pq.min_points, **{k: {str(c): float(v) for c, v in getattr(pq, k).items()}
                                                 for k in ("tp", "fp", "fn", "iou_sum")}}
    return out


def quality_from_json(records: list[dict]) -> dict:
    """Sum the counts of several quality_to_json records."""
    q = {}
    for name in CONFUSIONS:
        parts = [r[name] for r in records if r[name] is not None]
        if not parts:
            q[name] = None
            continue
        q[name] = ConfusionMatrix(counts=np.sum([p["counts"] for p in parts], axis=0).astype(np.int64),
                                  missed=np.sum([p["missed"] for p in parts], axis=0).astype(np.int64))
    pq = PanopticQuality(min_points=records[0]["pq"]["min_points"])
    for k in ("tp", "fp", "fn", "iou_sum"):
        for c in pq.classes:
            getattr(pq, k)[c] = sum(r["pq"][k][str(c)] for r in records)
    q["pq"] = pq
    return q


def instance_sizes(rendered: dict[str, np.ndarray], ranges: list[np.ndarray]) -> pd.DataFrame:
    """Per (frame, instance) of a rendering: its height and width in the range image (px) and its
    distance (20th percentile of the range of its pixels that hold a return, m: the dilated rim
    also holds background behind the object); ranges: the frames' range images."""
    rows = []
    for k, frame in enumerate(rendered["frames"].astype(int)):
        inst, rng = rendered["instance"][k], ranges[k]
        for ident in np.unique(inst[inst > 0]):
            rr, cc = np.nonzero(inst == ident)
            hit = rng[rr, cc]
            if not (hit > 0).any():
                continue
            width = len(np.unique(cc))  # columns, seam-safe
            rows.append({"frame": frame, "instance": int(ident), "distance_m": float(np.percentile(hit[hit > 0], 20)),
                         "height_px": int(np.ptp(rr) + 1), "width_px": int(width)})
    return pd.DataFrame(rows, columns=["frame", "instance", "distance_m", "height_px", "width_px"])


def range_images(drive: RawDrive, frames: np.ndarray, track: PoseTrack, mc: bool) -> list[np.ndarray]:
    t_of = dict(zip(drive.frames["frame"].astype(int), drive.frames["t"].astype(float)))
    return [project_points(_scan_in_reference(drive, int(f), t_of[int(f)], track, mc), drive.meta.lidar).range
            for f in frames]


def sequence_inputs(drive: RawDrive, frames: list[int], track: PoseTrack, mc: bool) -> dict[str, np.ndarray]:
    """Network inputs of the given frames: channels [F,5,H,W] float16 (range, x, y, z, intensity;
    see range_image.network_inputs), valid [F,H,W] bool; deskewed (mc) or as measured."""
    from xdmap.render.range_image import network_inputs

    t_of = dict(zip(drive.frames["frame"].astype(int), drive.frames["t"].astype(float)))
    H, W = drive.meta.lidar.shape
    chans, valid = [], []
    for frame in frames:
        xyz = _scan_in_reference(drive, frame, t_of[frame], track, mc)
        c, v = network_inputs(xyz, drive.scan(frame).intensity, drive.meta.lidar)
        chans.append(c.astype(np.float16))
        valid.append(v)
    return {"frames": np.array(frames, np.int64),
            "channels": np.stack(chans) if chans else np.zeros((0, 5, H, W), np.float16),
            "valid": np.stack(valid) if valid else np.zeros((0, H, W), bool)}
