"""Where XD-MAP's labels lose the truth (rules label_breakdown and label_breakdown_table; an
evaluation step: it reads truth/).

Per rendered frame of an XD-MAP variant, the frame is rendered again with the hits that were
composed (:func:`xdmap.render.xdmap_labels.render_with_hits`; the labels equal the saved ones,
which is checked), and:

- **By distance**: confusion counts of the 2D labels (dilated and undilated) over the pixels
  that hold a return, and of the 3D labels over points, in bins of the horizontal distance of
  the pixel's return or the point from the sensor (bin_m wide, the last bin open).
- **Per object**: every truth pixel and point of an object class that the labels do not give
  its class is charged to the first reason that holds, in this order (REASONS):

    not mapped     its true object has no map element (map_quality's local match)
    outside tau    its element lies beyond the variant's range tau in this frame
    min area       its element's silhouette is below labels.min_area_deg2
    occluded       2D: its element covers the pixel but a nearer surface won it; 3D: the point
                   lies in its element's volume but another element's surface is nearer
    margin         3D: the point's pixel is its element's, but the point lies outside the
                   element's volume (a depth margin too tight)
    mast arm       it lies on a mast's arm, which no primitive models
    height         a cylinder covers other pixels of the same column: its ends are off
    size or shape  anything else: the element's radius, width, outline or position is off

Counts are kept per (truth instance, class, reason) for pixels and points, with the truth
pixel and point counts, so that shares and per-object lists come out of the sums.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap import artifacts, labels
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.metrics.semantic import N_CLASSES, ConfusionMatrix
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.range_image import project_points
from xdmap.render.xdmap_labels import Hits, LabelParams, render_with_hits, volume_distance
from xdmap.variants import Variant

REASONS = ("not mapped", "outside tau", "min area", "occluded", "margin", "mast arm", "height", "size or shape")
KINDS = ("2d", "2d_undilated", "3d")
_DROPPED = {"beyond tau": "outside tau", "below min_area_deg2": "min area",
            "outside the vertical field of view": "height", "no beam meets it": "size or shape"}


def distance_bin(distance_m: np.ndarray, bin_m: float, bins: int) -> np.ndarray:
    """[N] bin index of horizontal distances: floor(d / bin_m), the last bin open-ended."""
    return np.minimum((np.asarray(distance_m) // bin_m).astype(np.int64), bins - 1)


class _FrameReasons:
    """The tests that the reasons of 2D and 3D losses share, for one frame's hits."""

    def __init__(self, hits: Hits, element_of: dict[int, int], cylinder: set[int], W: int):
        self.hits, self.element_of, self.cylinder, self.W = hits, element_of, cylinder, W
        self.covered = set(zip(hits.element.tolist(), hits.pixel.tolist()))
        self.columns = set(zip(hits.element.tolist(), (hits.pixel % W).tolist()))

    def first(self, instance: int) -> tuple[int, str | None]:
        """(the truth instance's element, -1 when none; "not mapped" or why its element was not
        rendered, None when it was)."""
        e = self.element_of.get(int(instance), -1)
        if e < 0:
            return e, "not mapped"
        return e, _DROPPED[self.hits.dropped[e]] if e in self.hits.dropped else None

    def last(self, e: int, pix: int, arm: bool) -> str:
        """What is left when the element was rendered and no nearer surface took it."""
        if arm:
            return "mast arm"
        return "height" if e in self.cylinder and (e, pix % self.W) in self.columns else "size or shape"


def breakdown(drive: RawDrive, rendered, table: pd.DataFrame, element_of: dict[int, int], track: PoseTrack,
              params: LabelParams, bin_m: float = 10.0, bins: int = 10) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(distance counts: one row per kind, bin, reference class and predicted class with a count;
    losses: one row per truth instance, class and reason with pixels and points lost, and per
    instance its truth pixels and points under reason ""), for one variant's labels of one
    sequence (rendered: its SequenceLabels; element_of: truth instance -> map element)."""
    meta = drive.meta
    variant = Variant.parse(rendered.variant)
    if variant.method != "xdmap":
        raise ValueError(f"label breakdown of {rendered.variant}: only XD-MAP variants have a map to break down")
    objects = drive.truth_objects()
    arm_ids = set(objects.loc[objects["kind"] == "mast_arm", "id"].astype(int).tolist())
    cylinder = set(table.loc[table["shape"] == "cylinder", "element"].astype(int).tolist())
    rows_of = {int(r["element"]): r for r in table.to_dict("records")}
    element_of = {i: e for i, e in element_of.items() if e in rows_of}  # a match to no element of this map
    cms = {(kind, b): ConfusionMatrix() for kind in KINDS for b in range(bins)}
    losses: dict[tuple[int, int, str], list[int]] = {}
    H, W = meta.lidar.shape

    def charge(inst, cls, reason, pixels=0, points=0):
        entry = losses.setdefault((int(inst), int(cls), reason), [0, 0])
        entry[0] += pixels
        entry[1] += points

    for k, frame in enumerate(rendered.frames.astype(int)):
        xyz = scan_at_reference(drive, frame, track, variant.motion_compensation)
        T_world_lidar = track.at(np.array([drive.trigger_time(frame)]))[0] @ meta.T_vehicle_lidar
        out, hits = render_with_hits(xyz, T_world_lidar, table, meta.lidar, variant.range_m, params)
        point_sem, _ = rendered.points(k)
        if not (np.array_equal(out.semantic, rendered.semantic[k]) and np.array_equal(out.point_semantic, point_sem)):
            raise ValueError(f"label breakdown of {rendered.variant} {meta.sequence} frame {frame}: the labels "
                             "rendered again differ from labels.npz (rendered with other parameters or code)")
        truth = drive.truth_points(frame)
        proj = project_points(xyz, meta.lidar)
        valid = proj.valid.ravel()
        flat = np.flatnonzero(valid)
        winner_pt = proj.index.ravel()[flat]
        pix_bin = distance_bin(np.hypot(xyz[winner_pt, 0], xyz[winner_pt, 1]), bin_m, bins)
        pt_bin = distance_bin(np.hypot(xyz[:, 0], xyz[:, 1]), bin_m, bins)
        ref_pix, ref_pt = truth["semantic"][winner_pt], truth["semantic"]
        preds = {"2d": out.semantic.ravel()[flat], "2d_undilated": out.semantic_undilated.ravel()[flat]}
        for b in np.unique(pix_bin):
            sel = pix_bin == b
            for kind, pred in preds.items():
                cms[(kind, int(b))].accumulate(pred[sel], ref_pix[sel])
        for b in np.unique(pt_bin):
            sel = pt_bin == b
            cms[("3d", int(b))].accumulate(point_sem[sel], ref_pt[sel])
        # per object: truth counts, then the reason of every lost pixel and point
        obj = np.isin(ref_pix, labels.OBJECT_CLASSES)
        inst_pix, cls_pix = truth["instance"][winner_pt][obj], ref_pix[obj]
        for (i, c), n in zip(*np.unique(np.stack([inst_pix, cls_pix], 1), axis=0, return_counts=True)):
            charge(i, c, "", pixels=int(n))
        reasons = _FrameReasons(hits, element_of, cylinder, W)
        lost = obj & (preds["2d"] != ref_pix)
        winner = out.instance.ravel()
        arm = np.isin(truth["object"][winner_pt][lost], list(arm_ids))
        for pix, i, c, is_arm in zip(flat[lost].tolist(), truth["instance"][winner_pt][lost], ref_pix[lost], arm):
            e, reason = reasons.first(i)
            if reason is None:
                reason = "occluded" if (e, pix) in reasons.covered and winner[pix] != e else reasons.last(e, pix, is_arm)
            charge(i, c, reason, pixels=1)
        obj_pt = np.flatnonzero(np.isin(ref_pt, labels.OBJECT_CLASSES))
        for (i, c), n in zip(*np.unique(np.stack([truth["instance"][obj_pt], ref_pt[obj_pt]], 1), axis=0,
                                        return_counts=True)):
            charge(i, c, "", points=int(n))
        lost_pt = obj_pt[point_sem[obj_pt] != ref_pt[obj_pt]]
        if len(lost_pt):
            world = se3.apply(T_world_lidar, xyz[lost_pt])
            pix = np.where(proj.row[lost_pt] >= 0, proj.row[lost_pt].astype(np.int64) * W + proj.col[lost_pt], -1)
            for k, q in enumerate(lost_pt.tolist()):
                inst = int(truth["instance"][q])
                e, reason = reasons.first(inst)
                if reason is None:
                    if np.isfinite(volume_distance(rows_of[e], world[k:k + 1], T_world_lidar[:3, 3], params)[0]):
                        reason = "occluded"  # in its volume, but another surface lies nearer the point
                    elif (e, int(pix[k])) in reasons.covered:
                        reason = "margin"
                    else:
                        reason = reasons.last(e, int(pix[k]), int(truth["object"][q]) in arm_ids)
                charge(inst, int(truth["semantic"][q]), reason, points=1)
    dist_rows = [{"kind": kind, "bin": b, "ref": r, "pred": p, "count": int(cm.counts[r, p])}
                 for (kind, b), cm in cms.items() for r in range(N_CLASSES) for p in range(N_CLASSES)
                 if cm.counts[r, p]]
    dist_rows += [{"kind": kind, "bin": b, "ref": r, "pred": -1, "count": int(cm.missed[r])}
                  for (kind, b), cm in cms.items() for r in range(N_CLASSES) if cm.missed[r]]
    loss_rows = [{"truth_instance": i, "class": c, "reason": r, "pixels": v[0], "points": v[1]}
                 for (i, c, r), v in sorted(losses.items())]
    keys = {"variant": rendered.variant, "sequence": meta.sequence}
    return (artifacts.LABEL_DISTANCE.conform(pd.DataFrame(dist_rows, columns=["kind", "bin", "ref", "pred", "count"])
                                             .assign(**keys, bin_m=bin_m)),
            artifacts.LABEL_LOSSES.conform(pd.DataFrame(
                loss_rows, columns=["truth_instance", "class", "reason", "pixels", "points"]).assign(**keys)))


def distance_table(counts: pd.DataFrame) -> pd.DataFrame:
    """Per variant, kind (2d, 2d_undilated, 3d), distance bin and class: IoU, recall and
    precision (%) and the truth count, from distance counts of any number of sequences."""
    rows = []
    for (variant, kind, b), part in counts.groupby(["variant", "kind", "bin"], sort=True):
        cm = ConfusionMatrix()
        valid = part[part["pred"] >= 0]
        np.add.at(cm.counts, (valid["ref"].to_numpy(), valid["pred"].to_numpy()), valid["count"].to_numpy())
        missed = part[part["pred"] < 0]
        np.add.at(cm.missed, missed["ref"].to_numpy(), missed["count"].to_numpy())
        iou, recall = cm.iou(), cm.recall()
        tp = np.diag(cm.counts)
        predicted = cm.counts.sum(axis=0)
        bin_m = float(part["bin_m"].iat[0])
        for c in labels.OBJECT_CLASSES:
            truth = int(cm.counts[c].sum() + cm.missed[c])
            rows.append({"variant": variant, "kind": kind, "from_m": b * bin_m, "class": labels.class_name(c),
                         "truth": truth, "iou": 100 * iou[c], "recall": 100 * recall[c],
                         "precision": 100 * tp[c] / predicted[c] if predicted[c] else np.nan})
    return pd.DataFrame(rows, columns=["variant", "kind", "from_m", "class", "truth", "iou", "recall", "precision"])


def loss_table(losses: pd.DataFrame) -> pd.DataFrame:
    """Per variant, class and reason: truth pixels and points lost, and their share of the class's
    truth pixels and points (%, the recall it costs); the 'labelled' rows give the rest."""
    rows = []
    for (variant, cls), part in losses.groupby(["variant", "class"], sort=True):
        total = part[part["reason"] == ""][["pixels", "points"]].sum()
        lost = part[part["reason"] != ""].groupby("reason")[["pixels", "points"]].sum()
        for reason in REASONS:
            px, pt = (int(lost.loc[reason, "pixels"]), int(lost.loc[reason, "points"])) if reason in lost.index else (0, 0)
            rows.append({"variant": variant, "class": labels.class_name(int(cls)), "reason": reason, "pixels": px,
                         "points": pt, "pixel_share": 100 * px / max(int(total["pixels"]), 1),
                         "point_share": 100 * pt / max(int(total["points"]), 1)})
        px_ok = int(total["pixels"]) - int(lost["pixels"].sum())
        pt_ok = int(total["points"]) - int(lost["points"].sum())
        rows.append({"variant": variant, "class": labels.class_name(int(cls)), "reason": "labelled", "pixels": px_ok,
                     "points": pt_ok, "pixel_share": 100 * px_ok / max(int(total["pixels"]), 1),
                     "point_share": 100 * pt_ok / max(int(total["points"]), 1)})
    return pd.DataFrame(rows, columns=["variant", "class", "reason", "pixels", "points", "pixel_share", "point_share"])


def object_table(losses: pd.DataFrame, top: int = 30) -> pd.DataFrame:
    """The objects that lose the most truth pixels per variant: sequence, truth instance, class,
    truth pixels and points, lost pixels and points, and each reason's pixels."""
    out = []
    for variant, part in losses.groupby("variant", sort=True):
        keys = ["sequence", "truth_instance", "class"]
        total = part[part["reason"] == ""].groupby(keys)[["pixels", "points"]].sum()
        lost = part[part["reason"] != ""]
        by_reason = lost.pivot_table(index=keys, columns="reason", values="pixels", aggfunc="sum", fill_value=0)
        table = total.join(lost.groupby(keys)[["pixels", "points"]].sum().rename(
            columns={"pixels": "lost_pixels", "points": "lost_points"}), how="left").fillna(0)
        table = table.join(by_reason, how="left").fillna(0).reset_index()
        table["class"] = table["class"].map(lambda c: labels.class_name(int(c)))
        table = table.sort_values(["lost_pixels", "sequence", "truth_instance"], ascending=[False, True, True])
        out.append(table.head(top).assign(variant=variant))
    if not out:
        return pd.DataFrame()
    table = pd.concat(out, ignore_index=True)
    front = ["variant", "sequence", "truth_instance", "class", "pixels", "points", "lost_pixels", "lost_points"]
    cols = front + [r for r in REASONS if r in table.columns]
    return table[cols].astype({c: "int64" for c in cols[4:]})
