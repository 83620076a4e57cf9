"""Panoptic quality (Kirillov et al.) per thing class: PQ, SQ, RQ, accumulated over frames.

A segment is the set of pixels (or points) with one class and one instance id (> 0). Per class
and frame, a predicted and a reference segment match when their IoU exceeds 0.5 (then the match
is unique); TP are matches, FN unmatched reference segments, FP unmatched predictions.
PQ = sum(IoU of TP) / (TP + FP/2 + FN/2), SQ = sum(IoU) / TP, RQ = TP / (TP + FP/2 + FN/2).
Pixels whose reference is ignore are removed first, from both sides (so they never enter a
union). Segments smaller than min_points, on either side, are left out (semantic-kitti-api's
threshold, here a parameter). A class with no TP, FP or FN has NaN, and means skip it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xdmap import labels


def _segments(sem: np.ndarray, inst: np.ndarray, label: int, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Instance ids and sizes of the segments of a class with at least min_points members."""
    ids, sizes = np.unique(inst[(sem == label) & (inst > 0)], return_counts=True)
    keep = sizes >= min_points
    return ids[keep], sizes[keep]


@dataclass
class PanopticQuality:
    classes: tuple[int, ...] = labels.OBJECT_CLASSES
    min_points: int = 1
    ignore: int = labels.IGNORE
    tp: dict = field(default_factory=dict)
    fp: dict = field(default_factory=dict)
    fn: dict = field(default_factory=dict)
    iou_sum: dict = field(default_factory=dict)

    def __post_init__(self):
        for c in self.classes:
            for d in (self.tp, self.fp, self.fn, self.iou_sum):
                d.setdefault(c, 0)

    def accumulate(self, pred_sem, pred_inst, ref_sem, ref_inst) -> "PanopticQuality":
        arrays = [np.asarray(a).ravel() for a in (pred_sem, pred_inst, ref_sem, ref_inst)]
        if len({a.shape for a in arrays}) != 1:
            raise ValueError(f"panoptic inputs differ in size: {[a.shape for a in arrays]}")
        keep = arrays[2] != self.ignore
        ps, pi, rs, ri = (a[keep] for a in arrays)
        pi, ri = pi.astype(np.int64), ri.astype(np.int64)
        for c in self.classes:
            ref_ids, ref_sizes = _segments(rs, ri, c, self.min_points)
            pred_ids, pred_sizes = _segments(ps, pi, c, self.min_points)
            both = (rs == c) & (ps == c) & np.isin(ri, ref_ids) & np.isin(pi, pred_ids)
            pairs, inter = np.unique(np.stack([ri[both], pi[both]], axis=1), axis=0, return_counts=True) \
                if both.any() else (np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
            r_size = dict(zip(ref_ids.tolist(), ref_sizes.tolist()))
            p_size = dict(zip(pred_ids.tolist(), pred_sizes.tolist()))
            matched_r, matched_p = set(), set()
            for (r, p), n in zip(pairs.tolist(), inter.tolist()):
                iou = n / (r_size[r] + p_size[p] - n)
                if iou > 0.5:
                    matched_r.add(r)
                    matched_p.add(p)
                    self.tp[c] += 1
                    self.iou_sum[c] += iou
            self.fn[c] += len(ref_ids) - len(matched_r)
            self.fp[c] += len(pred_ids) - len(matched_p)
        return self

    def per_class(self) -> dict[int, dict[str, float]]:
        out = {}
        for c in self.classes:
            tp, fp, fn = self.tp[c], self.fp[c], self.fn[c]
            denom = tp + 0.5 * fp + 0.5 * fn
            out[c] = {"PQ": self.iou_sum[c] / denom if denom else np.nan,
                      "SQ": self.iou_sum[c] / tp if tp else np.nan,
                      "RQ": tp / denom if denom else np.nan, "TP": tp, "FP": fp, "FN": fn}
        return out

    def mean(self) -> dict[str, float]:
        """PQ, SQ, RQ averaged over the thing classes that are defined (PQ_th in the paper)."""
        pc = self.per_class()
        return {k: float(np.nanmean([pc[c][k] for c in self.classes])) if any(np.isfinite(pc[c][k]) for c in self.classes)
                else float("nan") for k in ("PQ", "SQ", "RQ")}
