"""The map rendered back into the camera (the paper's Fig. 2, bottom row), scored against the truth.

Each element within max_range_m in front of the camera is drawn as an instance mask: a
cylinder as the convex hull of its projected surface samples, a plate as its projected
outline; far elements first, so that nearer ones overwrite them. For every true instance
visible in a frame (at least min_pixels), the IoU of the map's mask of its matched element
is compared with the IoU of the detector's own mask in that frame (single shot); instances
whose element lies beyond max_range_m are not scored (the map does not draw them).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from xdmap import artifacts
from xdmap.detect.masks import mask_of
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.primitives import CYLINDER, centres, cylinder_surface, plate_corners
from xdmap.motion import PoseTrack


SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS


@dataclass(frozen=True)
class ReprojectionParams:
    max_range_m: float = 60.0
    min_pixels: int = 10
    every: int = 5  # frames scored: every n-th

    @staticmethod
    def from_config(section: dict) -> "ReprojectionParams":
        """From the validated ``evaluation`` config section."""
        return ReprojectionParams(section["reprojection_range_m"], section["reprojection_min_pixels"],
                                  section["reprojection_every"])


def matched_elements(errors: pd.DataFrame) -> dict[int, int]:
    """True instance -> the map element matched to it in the local frame (map_quality's errors)."""
    local = errors[errors["frame"] == "local"]
    return dict(zip(local["truth_instance"].astype(int), local["element"].astype(int)))


def render_map(table: pd.DataFrame, camera: PinholeCamera, T_world_camera: np.ndarray,
               max_range_m: float) -> np.ndarray:
    """[H,W] int64 element id per pixel (0: none)."""
    out = np.zeros((camera.height, camera.width), np.int64)
    T_cw = se3.inverse(T_world_camera)
    shapes = []
    for _, row in table.iterrows():
        world = cylinder_surface(row, n=16, rings=2) if row["shape"] == CYLINDER else plate_corners(row)
        p = se3.apply(T_cw, world)
        if np.any(p[:, 2] < 0.3) or np.linalg.norm(p.mean(0)) > max_range_m:
            continue  # behind, crossing the image plane, or too far
        uv, _ = camera.project(p)
        shapes.append((float(np.linalg.norm(p.mean(0))), int(row["element"]), uv, row["shape"] == CYLINDER))
    for _, element, uv, convex in sorted(shapes, key=lambda s: -s[0]):
        # sub-pixel vertices (8 fractional bits): a thin far pole is one or two pixels wide, and
        # rounding its outline to whole pixels would shift it by up to half of that
        pts = np.rint(np.clip(uv, -1e4, 1e4) * SUBPIXEL).astype(np.int32)
        if convex:
            pts = cv2.convexHull(pts)
        layer = np.zeros(out.shape, np.uint8)
        cv2.fillPoly(layer, [pts.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=SUBPIXEL_BITS)
        out[layer > 0] = element
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


def reprojection_scores(drive: RawDrive, table: pd.DataFrame, detections: pd.DataFrame, track: PoseTrack,
                        element_of_instance: dict[int, int], params: ReprojectionParams = ReprojectionParams()
                        ) -> pd.DataFrame:
    """One row per (scored frame, visible true instance), as artifacts.REPROJECTION: IoU of the
    map's mask and of the detector's mask (NaN when the detector did not report it in that frame)."""
    objects = drive.truth_objects()
    n = int(objects["id"].max()) + 1
    instance = np.zeros(n, np.int64)
    is_class = objects["label"].to_numpy() != 0
    instance[objects["id"].to_numpy()[is_class]] = objects["instance"].to_numpy()[is_class]
    det_element = {d: int(el) for el, ds in zip(table["element"], table["detections"]) for d in ds}
    centre = dict(zip(table["element"].astype(int), centres(table)))
    rows = []
    frames = drive.frames.iloc[:: params.every]
    for frame in frames["frame"].astype(int):
        T_wc = track.at(np.array([drive.trigger_time(frame)]))[0] @ drive.meta.T_vehicle_camera
        rendered = render_map(table, drive.meta.camera, T_wc, params.max_range_m)
        truth = instance[drive.camera_ids(frame).astype(np.int64)]
        dets = detections[detections["frame"] == frame]
        det_masks = {det_element.get(int(d["detection"])): mask_of(d) for _, d in dets.iterrows()}
        for inst, count in zip(*np.unique(truth[truth > 0], return_counts=True)):
            if count < params.min_pixels or int(inst) not in element_of_instance:
                continue
            element = element_of_instance[int(inst)]
            if np.linalg.norm(centre[element] - T_wc[:3, 3]) > params.max_range_m:
                continue  # not drawn: beyond the rendering range
            true_mask = truth == inst
            det_mask = det_masks.get(element)
            rows.append({"frame": frame, "truth_instance": int(inst), "element": element, "pixels": int(count),
                         "iou_map": _iou(rendered == element, true_mask),
                         "iou_detector": _iou(det_mask, true_mask) if det_mask is not None else np.nan})
    columns = [c for c in artifacts.REPROJECTION.names if c != "sequence"]
    return artifacts.REPROJECTION.conform(pd.DataFrame(rows, columns=columns).assign(sequence=drive.meta.sequence))


def reprojection_table(scores: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Per sequence ({sequence: reprojection_scores}, in that order) and 'all': instances scored,
    mean IoU of the map's masks and of the detector's (a frame where the detector missed the
    instance counts as 0), and on the pairs the detector also found: mean IoU of the map and of
    the detector, and how often the map wins."""
    rows = []
    for seq, part in [*scores.items(), ("all", pd.concat(list(scores.values()), ignore_index=True))]:
        both = part.dropna(subset=["iou_detector"])
        rows.append({"sequence": seq, "instances": len(part), "iou_map": part["iou_map"].mean(),
                     "iou_detector_misses_as_0": part["iou_detector"].fillna(0.0).mean(),
                     "pairs_with_detection": len(both), "iou_map_on_pairs": both["iou_map"].mean(),
                     "iou_detector_on_pairs": both["iou_detector"].mean(),
                     "map_better": float((both["iou_map"] > both["iou_detector"]).mean()) if len(both) else np.nan})
    return pd.DataFrame(rows)
