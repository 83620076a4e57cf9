"""Telling an object from a look-alike by how often the detector sees it (issue 24).

A real object is detected in most of the frames whose camera could see it; a look-alike (a tree
trunk or a bollard taken for a pole) only when the detector errs, with a per-frame rate that is
the detector's own and unknown for a real network. An element detected in k of the n frames
that could see it is kept when a look-alike would reach k detections with a chance of at most
alpha: the one-sided binomial tail P(X >= k), X ~ Binomial(n, rate) (:func:`chance`). With few
frames that takes a high share of detections, with many a lower one.

The rate is estimated from the candidates themselves, without the truth (:func:`estimate_rate`):
the (k, n) of the candidates seen in at least ``min_visible`` frames are a mixture of what the
detector does on real objects and on look-alikes, fitted as a mixture of binomials by
expectation-maximisation; the component of the lowest rate is the look-alikes'. The other
components absorb the spread of the real objects' rates (far, small or partly hidden ones are
detected less often), which one binomial would not fit. The simulated detector's configured
false-positive rate may check the estimate, never set it.

:func:`roc` scores the test against labelled candidates (an evaluation step, with the truth): the
share of real objects and of look-alikes kept over every threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

RATE_FLOOR = 1e-3  # rates are kept inside [RATE_FLOOR, 1 - RATE_FLOOR]: log(0) stays out of the EM
MIN_SHARE = 0.02  # a component holding less of the candidates is not the look-alikes' (it collapsed)


@dataclass(frozen=True)
class RateEstimate:
    """The binomial mixture of :func:`estimate_rate`: ``rate`` (the lowest rate of a component
    holding at least MIN_SHARE of the candidates: the look-alikes'), each component's rate and
    share (rising rates), the candidates fitted, the EM iterations and the log-likelihood of the
    last E-step without the binomial coefficients (they do not depend on the mixture)."""

    rate: float
    rates: tuple[float, ...]
    shares: tuple[float, ...]
    candidates: int
    iterations: int
    log_likelihood: float

    def describe(self) -> str:
        parts = ", ".join(f"{p:.3f} ({100 * w:.0f} %)" for p, w in zip(self.rates, self.shares))
        return (f"look-alike rate {self.rate:.3f} from {self.candidates} candidates, binomial mixture rates "
                f"(shares) {parts}, {self.iterations} EM iterations")


def _counts(detected, visible) -> tuple[np.ndarray, np.ndarray]:
    k = np.asarray(detected, np.int64).ravel()
    n = np.asarray(visible, np.int64).ravel()
    if k.shape != n.shape:
        raise ValueError(f"look-alike counts: {len(k)} detection counts and {len(n)} visible counts")
    if (k < 0).any():
        raise ValueError("look-alike counts: a negative detection count")
    return k, np.maximum(n, k)  # a frame with a detection could see it, whatever occlusion said


def estimate_rate(detected, visible, min_visible: int = 10, components: int = 3, max_iterations: int = 500,
                  tolerance: float = 1e-10) -> RateEstimate:
    """The look-alike rate of a detector from candidates' detections ``detected`` [N] in the frames
    that could see them ``visible`` [N]: a mixture of ``components`` binomials fitted by EM to the
    candidates with at least ``min_visible`` such frames; the lowest rate of a component holding
    at least MIN_SHARE of them is the estimate.

    Deterministic and independent of the candidates' order (they are sorted by (n, k) first):
    the rates start at evenly spaced quantiles of the candidates' k / n, the shares equal, and
    the iteration stops when the log-likelihood rises by less than ``tolerance`` (relative) or
    after ``max_iterations``. Too few candidates (fewer than 2 per component) are an error: the
    caller decides what a map without an estimate does (:func:`test_rate`)."""
    k, n = _counts(detected, visible)
    if components < 2:
        raise ValueError(f"estimate_rate: expected at least 2 components (look-alikes and objects), found {components}")
    use = n >= min_visible
    k, n = k[use], n[use]
    order = np.lexsort((k, n))
    k, n = k[order].astype(np.float64), n[order].astype(np.float64)
    if len(k) < 2 * components:
        raise ValueError(f"estimate_rate: {len(k)} candidates seen in >= {min_visible} frames, expected at least "
                         f"{2 * components} for {components} components")
    share = k / n
    p = np.clip(np.quantile(share, (np.arange(components) + 0.5) / components), RATE_FLOOR, 1 - RATE_FLOOR)
    p = p + np.arange(components) * 1e-6  # distinct starts, even where quantiles tie
    w = np.full(components, 1.0 / components)
    previous, iterations, ll = -np.inf, 0, -np.inf
    for iterations in range(1, max_iterations + 1):
        log_joint = (np.log(w)[None] + k[:, None] * np.log(p)[None] + (n - k)[:, None] * np.log1p(-p)[None])
        top = log_joint.max(axis=1, keepdims=True)
        ll = float((top[:, 0] + np.log(np.exp(log_joint - top).sum(axis=1))).sum())
        resp = np.exp(log_joint - top)
        resp /= resp.sum(axis=1, keepdims=True)
        mass = resp.sum(axis=0)
        w = np.maximum(mass / len(k), 1e-12)
        p = np.clip((resp * k[:, None]).sum(axis=0) / np.maximum((resp * n[:, None]).sum(axis=0), 1e-12),
                    RATE_FLOOR, 1 - RATE_FLOOR)
        if ll - previous <= tolerance * abs(ll):
            break
        previous = ll
    order = np.argsort(p, kind="stable")
    rate = float(p[order][w[order] >= MIN_SHARE][0]) if (w >= MIN_SHARE).any() else float(p[order[0]])
    return RateEstimate(rate, tuple(float(x) for x in p[order]), tuple(float(x) for x in w[order]), int(len(k)),
                        iterations, ll)


def test_rate(detected, visible, fallback: float, min_visible: int,
              max_rate: float) -> tuple[float, str, RateEstimate | None]:
    """(the rate of the look-alike test, "" or why it is ``fallback``, the estimate or None): the
    :func:`estimate_rate` of the candidates, unless too few are seen in ``min_visible`` frames or
    the estimate is at least ``max_rate`` (a detector whose candidates show no rare component,
    e.g. no look-alikes: its lowest component is real objects seen less often, which a test at
    that rate would reject). What the map uses (xdmap.mapping.build) and what the ROC replays."""
    try:
        est = estimate_rate(detected, visible, min_visible)
    except ValueError as err:
        return fallback, str(err), None
    if est.rate >= max_rate:
        return fallback, f"{est.describe()}: at least {max_rate:g}, no rare component to take for the look-alikes", est
    return est.rate, "", est


def chance(detected, visible, rate: float) -> np.ndarray:
    """[N] the chance that a look-alike, detected with probability ``rate`` in each frame that could
    see it, is detected in at least k of its n frames: the binomial tail P(X >= k); 1 for k = 0."""
    from scipy.stats import binom

    k, n = _counts(detected, visible)
    if not 0.0 < rate < 1.0:
        raise ValueError(f"look-alike chance: expected a rate in (0, 1), found {rate}")
    return np.where(k > 0, binom.sf(k - 1, n, rate), 1.0)


def roc(score: np.ndarray, real: np.ndarray) -> pd.DataFrame:
    """The ROC of a test that keeps a candidate when its ``score`` [N] is at most a threshold (a
    chance: smaller is surer) against which candidates are real objects (``real`` [N] bool): one
    row per distinct score, rising, with the threshold, the real objects kept (true positives)
    and the look-alikes kept (false positives), as counts and as shares of each."""
    score, real = np.asarray(score, np.float64), np.asarray(real, bool)
    if score.shape != real.shape:
        raise ValueError(f"roc: {len(score)} scores for {len(real)} labels")
    thresholds = np.unique(score)
    order = np.sort(score[real]), np.sort(score[~real])
    kept_real = np.searchsorted(order[0], thresholds, side="right")
    kept_false = np.searchsorted(order[1], thresholds, side="right")
    n_real, n_false = int(real.sum()), int((~real).sum())
    return pd.DataFrame({"threshold": thresholds, "kept_real": kept_real, "kept_false": kept_false,
                         "tpr": kept_real / max(n_real, 1), "fpr": kept_false / max(n_false, 1)})


def auc(curve: pd.DataFrame) -> float:
    """The area under a :func:`roc` curve (fpr, tpr), from (0, 0) to (1, 1) by the trapezoid rule."""
    fpr = np.concatenate([[0.0], curve["fpr"].to_numpy(), [1.0]])
    tpr = np.concatenate([[0.0], curve["tpr"].to_numpy(), [1.0]])
    return float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2))


TESTS = ("rate", "binomial", "estimated")


def candidate_scores(candidates: pd.DataFrame, look_alike_rate: float, min_visible: int = 10,
                     max_rate: float = 0.2) -> pd.DataFrame:
    """The score of each candidate under each test, smaller is surer (``candidates``: sequence,
    detected, visible): rate, 1 - k / n; binomial, :func:`chance` at ``look_alike_rate``;
    estimated, :func:`chance` at the rate :func:`test_rate` gives for the candidate's sequence, as
    the map does (``rate_estimated`` beside it). The candidates of a sequence are those its map
    tested: the map's own elements and the look-alikes it rejected."""
    out = candidates.copy()
    k, n = _counts(out["detected"], out["visible"])
    out["rate"] = 1.0 - k / np.maximum(n, 1)
    out["binomial"] = chance(k, n, look_alike_rate)
    out["rate_estimated"], out["estimated"] = look_alike_rate, 1.0
    for _, rows in out.groupby("sequence", sort=True):
        rate = test_rate(rows["detected"], rows["visible"], look_alike_rate, min_visible, max_rate)[0]
        out.loc[rows.index, "rate_estimated"] = rate
        out.loc[rows.index, "estimated"] = chance(rows["detected"], rows["visible"], rate)
    return out


def roc_tables(scored: pd.DataFrame, thresholds: dict[str, float]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(curves, summary) of each test of :data:`TESTS` on candidates scored by
    :func:`candidate_scores` with a ``real`` column (and optionally ``truth``, what each candidate
    is: xdmap.mapping.lookalike_roc.look_alike_candidates): the ROC rows with their ``test``; and per
    test its AUC, the real candidates and the others (negatives), what it keeps at the
    configured threshold (``thresholds``: a score threshold per test; with ``truth``, the kept
    negatives by kind) and at the threshold of the largest tpr - fpr (Youden's J)."""
    curves, rows = [], []
    real = scored["real"].to_numpy(bool)
    kinds = sorted(set(scored["truth"]) - {"object"}) if "truth" in scored else []
    for test in TESTS:
        curve = roc(scored[test].to_numpy(np.float64), real).assign(test=test)
        curves.append(curve)
        at = curve[curve["threshold"] <= thresholds[test]]
        best = (curve.iloc[int(np.argmax((curve["tpr"] - curve["fpr"]).to_numpy()))] if len(curve)
                else pd.Series({"threshold": np.nan, "tpr": np.nan, "fpr": np.nan}))
        kept = scored[test].to_numpy(np.float64) <= thresholds[test]
        rows.append({"test": test, "auc": auc(curve), "real": int(real.sum()), "negatives": int((~real).sum()),
                     "threshold": thresholds[test], "kept_real": int((kept & real).sum()),
                     "kept_negatives": int((kept & ~real).sum()),
                     **{f"kept_{k.replace(' ', '_').replace('-', '_')}": int((kept & (scored["truth"] == k).to_numpy()).sum())
                        for k in kinds},
                     "tpr": float(at["tpr"].iloc[-1]) if len(at) else 0.0,
                     "fpr": float(at["fpr"].iloc[-1]) if len(at) else 0.0,
                     "best_threshold": float(best["threshold"]), "best_tpr": float(best["tpr"]),
                     "best_fpr": float(best["fpr"])})
    columns = ["test", "threshold", "kept_real", "kept_false", "tpr", "fpr"]
    return pd.concat(curves, ignore_index=True)[columns], pd.DataFrame(rows)


def roc_figure(curves: pd.DataFrame, summary: pd.DataFrame):
    """The ROC of each test (kept negatives against kept real objects) where it matters (false
    positives up to 30 %, true positives from 85 %), its configured threshold and its best
    (Youden's J) marked."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    for (test, curve), colour in zip(curves.groupby("test", sort=False), ("tab:blue", "tab:orange", "tab:green")):
        row = summary[summary["test"] == test].iloc[0]
        ax.step(np.r_[0.0, curve["fpr"]], np.r_[0.0, curve["tpr"]], where="post", color=colour,
                label=f"{test} (AUC {row['auc']:.3f})")
        ax.plot([row["fpr"]], [row["tpr"]], "o", color=colour, label=f"{test}: configured {row['threshold']:.3g}")
        ax.plot([row["best_fpr"]], [row["best_tpr"]], "x", color=colour, markersize=9)
    ax.set(xlabel="look-alikes and duplicates kept (false-positive rate)", ylabel="real objects kept (true-positive rate)",
           xlim=(-0.005, 0.3), ylim=(0.85, 1.005), title="look-alike test over its threshold (x: best tpr - fpr)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig
