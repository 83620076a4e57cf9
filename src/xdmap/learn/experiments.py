"""The paper's Tables 2 and 3 from the models' metrics, beside its published values, and the
claims table with a verdict per claim (architecture section 7).

Tables: the paper's rows exactly (shared/paper/table2_2d.csv and table3_3d.csv, shipped as
package data in xdmap/paper/), each with our seed-averaged scores, the bootstrap interval of
the headline score, the number of seeds, and the paper's value beside each of ours
(``paper_<metric>``). A row whose variant was not trained has empty scores.

Claims: each is a linear combination of scores (a delta between two variants, or a delta of
deltas), with margin m:
  - ">" claims (A beats B by more than m; m = 10 points for "much better", else 0);
  - "close" claims (|A - B| <= m, m = 2 points).
Its uncertainty is the interval I = value +- w, w = max(2 sigma, half the paired bootstrap
interval over frames), sigma = sqrt(sum c_i^2 s_i^2 / n_i) from the seed standard deviations
s_i of the terms (a term trained with one seed takes the pooled seed std of its task and metric,
from the variants trained with several). Verdict: ">" reproduced if I lies above m, refuted if
below, else inconclusive; "close" reproduced if I lies within [-m, m], refuted if wholly
outside, else inconclusive.

Not measurable (issue 22): a claim none of whose terms scores above 0, or one of whose models
(any seed) predicts nothing of an object class that the test frames hold (no pixel or point
of it; for PQ_th, no segment), gets the verdict "not measurable", with the models and classes
named: a model that predicts nothing cannot rank label sets, and two zeros are not "close".

Power: ``detectable`` is the smallest true distance from the margin that the run decides with
80 % power at the interval's 95 % level, (z_0.975 + z_0.8) / z_0.975 x w = 1.43 w (w is about two
standard errors): a claim whose |delta - margin| is below it is expected to come out
inconclusive.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.metrics.scores import SEMANTIC_SCORES, FrameCounts, combination, scores
from xdmap.variants import Variant

METHOD = {"XD-B1": "b1", "XD-B2": "b2", "XD-MAP": "xdmap"}
KEY = ("group", "method", "range_m", "rate_hz", "motion_comp")


def paper_table(name: str) -> pd.DataFrame:
    """A published table (table2_2d, table3_3d) from the package data (a copy: read once)."""
    return _read_paper_table(name).copy()


@functools.lru_cache(maxsize=None)
def _read_paper_table(name: str) -> pd.DataFrame:
    with resources.files("xdmap.paper").joinpath(f"{name}.csv").open() as f:
        return pd.read_csv(f)


def row_variant(row) -> str:
    return Variant(METHOD[row["method"]], int(row["range_m"]), float(row["rate_hz"]),
                   row["motion_comp"] == "on").name


@dataclass(eq=False)
class ModelMetrics:
    """One task's metrics of one variant: per reference, the per-frame counts of each seed."""

    task: str
    variant: str
    counts: dict[str, list[FrameCounts]]
    summary: dict[str, dict]  # reference -> metric -> {mean, seed_std, ci_low, ci_high, seeds}


def _fill(table: pd.DataFrame, metrics: dict[tuple[str, str], ModelMetrics], columns: dict[str, str],
          reference: str, headline: tuple[str, ...]) -> pd.DataFrame:
    """table with our scores (columns: metric -> task) beside the paper's."""
    out = []
    for _, row in table.iterrows():
        variant = row_variant(row)
        r = {k: row[k] for k in table.columns if k not in columns}
        r["variant"] = variant
        seeds = []
        for metric, task in columns.items():
            m = metrics.get((task, variant))
            s = m.summary[reference][metric] if m is not None and reference in m.summary else None
            r[metric] = s["mean"] if s else np.nan
            if metric in headline:
                r[f"{metric}_ci"] = f"[{s['ci_low']:.1f}, {s['ci_high']:.1f}]" if s else ""
            if s:
                seeds.append(len(s["seeds"]))
        r["seeds"] = min(seeds) if seeds else 0
        for metric in columns:
            r[f"paper_{metric}"] = float(row[metric])
        out.append(r)
    return pd.DataFrame(out)


def table2(metrics: dict[tuple[str, str], ModelMetrics], reference: str = "truth") -> pd.DataFrame:
    columns = {m: "semantic2d" for m in SEMANTIC_SCORES} | {m: "panoptic2d" for m in ("SQ_th", "RQ_th", "PQ_th")}
    return _fill(paper_table("table2_2d"), metrics, columns, reference, ("mIoU", "PQ_th"))


def table3(metrics: dict[tuple[str, str], ModelMetrics], reference: str = "truth") -> pd.DataFrame:
    return _fill(paper_table("table3_3d"), metrics, {m: "semantic3d" for m in SEMANTIC_SCORES}, reference, ("mIoU",))


def table_variants(task: str) -> list[str]:
    """The variants the paper's tables hold for a task, in table order, once each."""
    table = paper_table("table3_3d" if task == "semantic3d" else "table2_2d")
    return list(dict.fromkeys(row_variant(r) for _, r in table.iterrows()))


# ------------------------------------------------------------------------------------------ claims

@dataclass(frozen=True)
class Claim:
    claim: str
    metric: str  # "2D mIoU", "PQ_th", "3D mIoU"
    terms: tuple[tuple[float, str, str], ...]  # (coefficient, task, variant)
    relation: str  # ">" or "close"
    margin: float
    paper: float  # the paper's value of the same combination


METRICS = {"2D mIoU": ("semantic2d", "mIoU"), "PQ_th": ("panoptic2d", "PQ_th"), "3D mIoU": ("semantic3d", "mIoU")}
_PAPER = {"semantic2d": ("table2_2d", "mIoU"), "panoptic2d": ("table2_2d", "PQ_th"), "semantic3d": ("table3_3d", "mIoU")}
MUCH = 10.0
CLOSE = 2.0


def _paper_value(task: str, variant: str) -> float:
    name, col = _PAPER[task]
    t = paper_table(name)
    hits = [float(r[col]) for _, r in t.iterrows() if row_variant(r) == variant]
    return hits[0] if hits else float("nan")


def claims_list() -> list[Claim]:
    """The paper's claims, per metric (see the module doc for margins)."""
    out = []

    def add(text, metric, terms, relation="> ", margin=0.0):
        task = METRICS[metric][0]
        full = tuple((c, task if t is None else t, v) for c, t, v in terms)
        paper = sum(c * _paper_value(t, v) for c, t, v in full)
        out.append(Claim(text, metric, full, relation.strip(), margin, paper))

    for metric in METRICS:
        three_d = metric == "3D mIoU"
        add("XD-MAP >> B2 (by >= 10 points)", metric, [(1, None, "xdmap_r50_f10_mc"), (-1, None, "b2_r50_f10_mc")],
            margin=MUCH)
        add("B2 > B1", metric, [(1, None, "b2_r50_f10_mc"), (-1, None, "b1_r50_f10_mc")])
        for mc in ("mc",) if three_d else ("mc", "nomc"):
            add(f"30 m > 50 m ({mc})", metric, [(1, None, f"xdmap_r30_f10_{mc}"), (-1, None, f"xdmap_r50_f10_{mc}")])
            add(f"50 m > 70 m ({mc})", metric, [(1, None, f"xdmap_r50_f10_{mc}"), (-1, None, f"xdmap_r70_f10_{mc}")])
        add("10 Hz > 0.5 Hz", metric, [(1, None, "xdmap_r50_f10_mc"), (-1, None, "xdmap_r50_f0p5_mc")])
        add("2 Hz close to 10 Hz (within 2 points)", metric,
            [(1, None, "xdmap_r50_f2_mc"), (-1, None, "xdmap_r50_f10_mc")], relation="close", margin=CLOSE)
        add("MC on > MC off", metric, [(1, None, "xdmap_r50_f10_mc"), (-1, None, "xdmap_r50_f10_nomc")])
    add("MC off costs more in 3D than in 2D", "3D mIoU",
        [(1, "semantic3d", "xdmap_r50_f10_mc"), (-1, "semantic3d", "xdmap_r50_f10_nomc"),
         (-1, "semantic2d", "xdmap_r50_f10_mc"), (1, "semantic2d", "xdmap_r50_f10_nomc")])
    return out


def pooled_seed_std(metrics: dict[tuple[str, str], ModelMetrics], task: str, metric: str,
                    reference: str = "truth") -> float:
    """The seed standard deviation of a task's metric pooled over the variants with >= 2 seeds."""
    var, dof = 0.0, 0
    for (t, _), m in metrics.items():
        if t != task or reference not in m.counts or len(m.counts[reference]) < 2:
            continue
        values = np.array([scores(c)[metric] for c in m.counts[reference]])
        values = values[np.isfinite(values)]
        if len(values) > 1:
            var += float(np.var(values, ddof=1)) * (len(values) - 1)
            dof += len(values) - 1
    return float(np.sqrt(var / dof)) if dof else float("nan")


POWER = (1.959964 + 0.841621) / 1.959964  # (z_0.975 + z_0.8) / z_0.975


def silent_classes(counts: FrameCounts, metric: str) -> list[str]:
    """The object classes that the reference holds on the frames and the model predicts nowhere
    (semantic: no element predicted as the class; PQ_th: no predicted segment of it)."""
    out = []
    for k, c in enumerate(labels.OBJECT_CLASSES):
        if metric.startswith("PQ") and counts.panoptic is not None:
            held = counts.panoptic[:, k, 0].sum() + counts.panoptic[:, k, 2].sum()  # TP + FN
            predicted = counts.panoptic[:, k, 0].sum() + counts.panoptic[:, k, 1].sum()  # TP + FP
        else:
            held = counts.confusion[:, c, :].sum() + counts.missed[:, c].sum()
            predicted = counts.confusion[:, :, c].sum()
        if held > 0 and predicted == 0:
            out.append(labels.class_name(c))
    return out


def unmeasurable(claim: Claim, models: list[ModelMetrics], metric: str, reference: str) -> str | None:
    """Why a claim cannot be decided from these models (see the module doc), or None."""
    silent = []
    for (_, task, variant), m in zip(claim.terms, models):
        for k, c in enumerate(m.counts[reference]):
            names = silent_classes(c, metric)
            if names:
                silent.append(f"{task}/{variant} seed {k} predicts no {', '.join(names)}")
    if silent:
        return "; ".join(dict.fromkeys(silent))
    values = [scores(c)[metric] for m in models for c in m.counts[reference]]
    if all(not (np.isfinite(v) and v > 0) for v in values):
        return "every term scores 0"
    return None


def verdict(relation: str, margin: float, low: float, high: float) -> str:
    if not (np.isfinite(low) and np.isfinite(high)):
        return "inconclusive"
    if relation == ">":
        return "reproduced" if low > margin else "refuted" if high < margin else "inconclusive"
    if low >= -margin and high <= margin:
        return "reproduced"
    return "refuted" if low > margin or high < -margin else "inconclusive"


def claims_table(metrics: dict[tuple[str, str], ModelMetrics], reference: str = "truth", samples: int = 1000,
                 seed: int = 0) -> pd.DataFrame:
    """One row per claim whose variants were all trained (others are listed as not run)."""
    rows = []
    for claim in claims_list():
        metric = METRICS[claim.metric][1]
        found = [metrics.get((t, v)) for _, t, v in claim.terms]
        row = {"claim": claim.claim, "metric": claim.metric, "relation": claim.relation, "margin": claim.margin,
               "paper_delta": claim.paper}
        models = [m for m in found if m is not None and reference in m.counts]
        if len(models) < len(found):
            missing = sorted({f"{t}/{v}" for (_, t, v), m in zip(claim.terms, found) if m is None})
            rows.append(row | {"delta": np.nan, "seed_spread": np.nan, "ci_low": np.nan, "ci_high": np.nan,
                               "detectable": np.nan, "seeds": "", "verdict": "not run",
                               "why": "not trained: " + ", ".join(missing)})
            continue
        comb = combination([(c, m.counts[reference]) for (c, _, _), m in zip(claim.terms, models)], metric,
                           samples, seed)
        var = 0.0
        for (c, t, _), s, n in zip(claim.terms, comb["seed_std"], comb["n_seeds"]):
            s = s if np.isfinite(s) else pooled_seed_std(metrics, t, metric, reference)
            var += c * c * (s * s if np.isfinite(s) else np.nan) / n
        sigma = float(np.sqrt(var)) if np.isfinite(var) else np.nan
        half = (comb["ci_high"] - comb["ci_low"]) / 2.0
        w = max(2 * sigma, half) if np.isfinite(sigma) else half
        low, high = comb["value"] - w, comb["value"] + w
        why = f"interval [{low:.1f}, {high:.1f}] against margin {claim.margin:g}"
        blocked = unmeasurable(claim, models, metric, reference)
        v = "not measurable" if blocked else verdict(claim.relation, claim.margin, low, high)
        rows.append(row | {"delta": comb["value"], "seed_spread": sigma, "ci_low": comb["ci_low"],
                           "ci_high": comb["ci_high"], "detectable": POWER * w if np.isfinite(w) else np.nan,
                           "seeds": "/".join(map(str, comb["n_seeds"])), "verdict": v,
                           "why": f"{blocked} ({why})" if blocked else why})
    return pd.DataFrame(rows)
