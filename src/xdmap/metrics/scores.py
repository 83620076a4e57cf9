"""Model scores from per-frame counts, pooled over frames and averaged over training seeds, with
a bootstrap confidence interval over the evaluated frames (architecture section 7).

Counts per evaluated frame (so that frames can be resampled):
  confusion [F,4,4] int64  reference x prediction (xdmap.metrics.semantic.ConfusionMatrix.counts)
  missed    [F,4]   int64  reference pixels predicted as no class
  panoptic  [F,3,4] float64 per thing class (pole, traffic light, sign): TP, FP, FN, sum of TP IoU
A score of a set of frames pools their counts (one confusion matrix, one PQ count), as the
metrics do; several seeds are averaged after scoring. The bootstrap draws frames with
replacement, the same draw for every seed, and takes the percentiles of the seed-averaged score.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xdmap import labels
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import N_CLASSES, ConfusionMatrix

SHORT = {labels.POLE: "Po", labels.TRAFFIC_LIGHT: "TL", labels.TRAFFIC_SIGN: "TS"}
SEMANTIC_SCORES = tuple(f"IoU_{SHORT[c]}" for c in labels.OBJECT_CLASSES) + ("mIoU",)
PANOPTIC_SCORES = tuple(f"PQ_{SHORT[c]}" for c in labels.OBJECT_CLASSES) + ("SQ_th", "RQ_th", "PQ_th")


@dataclass(eq=False)
class FrameCounts:
    """The counts above for F frames (panoptic None when the task has no instances)."""

    frames: list[tuple[str, int]]  # (sequence, frame)
    confusion: np.ndarray
    missed: np.ndarray
    panoptic: np.ndarray | None = None

    @staticmethod
    def collect(frames, confusions: list[ConfusionMatrix], panoptics: list[PanopticQuality] | None) -> "FrameCounts":
        conf = np.stack([c.counts for c in confusions]) if confusions else np.zeros((0, N_CLASSES, N_CLASSES), np.int64)
        missed = np.stack([c.missed for c in confusions]) if confusions else np.zeros((0, N_CLASSES), np.int64)
        pan = None
        if panoptics is not None:
            pan = np.array([[[p.tp[c], p.fp[c], p.fn[c], p.iou_sum[c]] for c in labels.OBJECT_CLASSES]
                            for p in panoptics], np.float64).reshape(-1, len(labels.OBJECT_CLASSES), 4)
        return FrameCounts(list(frames), conf, missed, pan)

    def to_dict(self) -> dict:
        return {"frames": [[s, int(f)] for s, f in self.frames], "confusion": self.confusion.tolist(),
                "missed": self.missed.tolist(), "panoptic": None if self.panoptic is None else self.panoptic.tolist()}

    @staticmethod
    def from_dict(d: dict) -> "FrameCounts":
        n = len(d["frames"])
        pan = None if d["panoptic"] is None else np.asarray(d["panoptic"], np.float64).reshape(n, 3, 4)
        return FrameCounts([(str(s), int(f)) for s, f in d["frames"]],
                           np.asarray(d["confusion"], np.int64).reshape(n, N_CLASSES, N_CLASSES),
                           np.asarray(d["missed"], np.int64).reshape(n, N_CLASSES), pan)


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    ok = np.isfinite(a)
    n = ok.sum(axis=axis)
    s = np.where(ok, a, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def score_sums(confusion: np.ndarray, missed: np.ndarray, panoptic: np.ndarray | None) -> dict[str, np.ndarray]:
    """Scores (in %) of pooled counts with any leading batch shape: confusion [...,4,4],
    missed [...,4], panoptic [...,3,4]. IoU is NaN for a class absent from both sides, PQ/SQ/RQ
    NaN for a class without any segment; means skip NaN (as the metrics modules do)."""
    conf = confusion.astype(np.float64)
    tp = np.diagonal(conf, axis1=-2, axis2=-1)
    fp = conf.sum(axis=-2) - tp
    fn = conf.sum(axis=-1) - tp + missed
    union = tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, tp / np.where(union > 0, union, 1), np.nan)
    objects = list(labels.OBJECT_CLASSES)
    out = {f"IoU_{SHORT[c]}": 100 * iou[..., c] for c in objects}
    out["mIoU"] = 100 * _nanmean(iou[..., objects], axis=-1)
    if panoptic is not None:
        ptp, pfp, pfn, isum = (panoptic[..., k] for k in range(4))
        denom = ptp + 0.5 * pfp + 0.5 * pfn
        with np.errstate(invalid="ignore", divide="ignore"):
            pq = np.where(denom > 0, isum / np.where(denom > 0, denom, 1), np.nan)
            sq = np.where(ptp > 0, isum / np.where(ptp > 0, ptp, 1), np.nan)
            rq = np.where(denom > 0, ptp / np.where(denom > 0, denom, 1), np.nan)
        for k, c in enumerate(objects):
            out[f"PQ_{SHORT[c]}"] = 100 * pq[..., k]
        out["SQ_th"], out["RQ_th"], out["PQ_th"] = (100 * _nanmean(a, axis=-1) for a in (sq, rq, pq))
    return out


def scores(counts: FrameCounts) -> dict[str, float]:
    """The scores of all frames of one model, pooled."""
    pan = None if counts.panoptic is None else counts.panoptic.sum(axis=0)
    return {k: float(v) for k, v in score_sums(counts.confusion.sum(axis=0), counts.missed.sum(axis=0), pan).items()}


def seed_summary(per_seed: list[FrameCounts], samples: int = 1000, seed: int = 0, level: float = 0.95) -> dict:
    """Over the models of several seeds evaluated on the same frames: the mean score, its
    standard deviation over seeds (ddof 1; NaN with one seed), and the bootstrap interval of the
    seed-averaged score over frames: {metric: {mean, seed_std, ci_low, ci_high, seeds}}."""
    if not per_seed:
        raise ValueError("seed_summary: no model")
    frames = per_seed[0].frames
    if any(c.frames != frames for c in per_seed):
        raise ValueError("seed_summary: the seeds were evaluated on different frames")
    per = [scores(c) for c in per_seed]
    rng = np.random.default_rng(seed)
    F = len(frames)
    draw = rng.integers(0, F, size=(samples, F)) if F else np.zeros((samples, 0), np.int64)
    boot = []
    for c in per_seed:
        pan = None if c.panoptic is None else c.panoptic[draw].sum(axis=1)
        boot.append(score_sums(c.confusion[draw].sum(axis=1), c.missed[draw].sum(axis=1), pan))
    out = {}
    alpha = (1.0 - level) / 2.0
    for metric in per[0]:
        values = np.array([p[metric] for p in per])
        b = _nanmean(np.stack([bs[metric] for bs in boot]), axis=0)
        b = b[np.isfinite(b)]
        out[metric] = {"mean": float(np.nanmean(values)) if np.isfinite(values).any() else float("nan"),
                       "seed_std": float(np.nanstd(values, ddof=1)) if np.isfinite(values).sum() > 1 else float("nan"),
                       "ci_low": float(np.quantile(b, alpha)) if len(b) else float("nan"),
                       "ci_high": float(np.quantile(b, 1 - alpha)) if len(b) else float("nan"),
                       "seeds": [float(v) for v in values]}
    return out


def combination(terms: list[tuple[float, list[FrameCounts]]], metric: str, samples: int = 1000, seed: int = 0,
                level: float = 0.95) -> dict:
    """A linear combination sum_i c_i * score_i of seed-averaged scores (a delta between two
    models is [(1, a), (-1, b)]), with a paired bootstrap over frames (every term scored on the
    same draw of frames, which must be the same frames) and the seed standard deviations of the
    terms: {value, ci_low, ci_high, seed_std: per term (NaN with one seed), n_seeds: per term}."""
    frames = terms[0][1][0].frames
    if any(c.frames != frames for _, models in terms for c in models):
        raise ValueError(f"{metric}: the terms were evaluated on different frames")
    rng = np.random.default_rng(seed)
    F = len(frames)
    draw = rng.integers(0, F, size=(samples, F))
    value, boot, stds, ns = 0.0, np.zeros(samples), [], []
    for coef, models in terms:
        per = np.array([scores(c)[metric] for c in models])
        value += coef * float(np.mean(per))
        b = []
        for c in models:
            pan = None if c.panoptic is None else c.panoptic[draw].sum(axis=1)
            b.append(score_sums(c.confusion[draw].sum(axis=1), c.missed[draw].sum(axis=1), pan)[metric])
        boot = boot + coef * np.mean(b, axis=0)
        stds.append(float(np.std(per, ddof=1)) if len(per) > 1 else float("nan"))
        ns.append(len(per))
    boot = boot[np.isfinite(boot)]
    alpha = (1.0 - level) / 2.0
    return {"value": value, "ci_low": float(np.quantile(boot, alpha)) if len(boot) else float("nan"),
            "ci_high": float(np.quantile(boot, 1 - alpha)) if len(boot) else float("nan"), "seed_std": stds,
            "n_seeds": ns}
