"""The learning-curve study (target ``learning_curves``, rules in workflow/rules/studies.smk):
the headline variants of each task trained at several budgets, so that the ordering of the label
sets can be read as training grows (issue 22).

- A budget is a factor on the task's optimiser steps (``training.{task}.steps``, or its
  ``epochs``) and on its warm-up; everything else of the recipe is the task's own.
- Each model is the task's seed 0 (the same initial weights and batch streams as the main run's
  first model): budget x1 *is* the main run's seed-0 model, which the study evaluates again
  rather than training it twice.
- Each model is scored on the evaluated test frames against the synthetic truth, with the
  bootstrap interval over frames of its headline metric (2D mIoU, PQ_th, 3D mIoU).
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from xdmap.config import ConfigError
from xdmap.learn.experiments import METRICS
from xdmap.tables import save_table

_BUDGET = re.compile(r"x(\d+)(?:p(\d+))?")
HEADLINE = {task: metric for _, (task, metric) in METRICS.items()}
"""The score each task's curve shows: semantic2d mIoU, panoptic2d PQ_th, semantic3d mIoU."""


def budget_name(factor: float) -> str:
    """x0p5, x1, x2, ... (a file-name-safe factor)."""
    text = f"{factor:g}"
    if "e" in text or factor <= 0:
        raise ConfigError(f"studies.learning_curves.budgets: expected factors like 0.5 or 2, found {factor!r}")
    return "x" + text.replace(".", "p")


def budget_factor(name: str) -> float:
    m = _BUDGET.fullmatch(name)
    if not m:
        raise ValueError(f"learning curve budget: expected a name like x0p5 or x2, found {name!r}")
    return float(f"{m.group(1)}.{m.group(2)}") if m.group(2) else float(m.group(1))


def budget_section(section: dict, factor: float) -> dict:
    """A task's training section at ``factor`` x its steps (or epochs) and warm-up."""
    out = copy.deepcopy(section)
    if out.get("epochs") is not None:
        out["epochs"] = out["epochs"] * factor
    out["steps"] = max(1, int(round(out["steps"] * factor)))
    out["warmup_steps"] = int(round(out.get("warmup_steps", 0) * factor))
    return out


@dataclass(frozen=True)
class LearningCurves:
    tasks: tuple[str, ...]
    variants: tuple[str, ...]
    budgets: tuple[str, ...]  # names, in rising order

    @staticmethod
    def from_config(config: dict) -> "LearningCurves":
        """The study of ``studies.learning_curves``; every variant must be trained for every
        task of the study (its x1 model is the main run's)."""
        s = config["studies"]["learning_curves"]
        factors = sorted(float(f) for f in s["budgets"])
        if 1.0 not in factors:
            raise ConfigError("studies.learning_curves.budgets: expected the main run's budget 1 among them "
                              f"(its models are the curve's x1 point), found {s['budgets']}")
        for task in s["tasks"]:
            missing = [v for v in s["variants"] if v not in config["training"][task]["variants"]]
            if missing:
                raise ConfigError(f"studies.learning_curves.variants: {missing} are not in training.{task}.variants "
                                  "(the curve's x1 model is the main run's)")
        return LearningCurves(tuple(s["tasks"]), tuple(s["variants"]), tuple(budget_name(f) for f in factors))

    def model(self, task: str, variant: str, budget: str) -> str:
        """The model of one point: the main run's seed 0 at x1, else the study's own."""
        if budget_factor(budget) == 1.0:
            return f"results/models/{task}/{variant}/seed0/model.pt"
        return f"results/studies/learning_curves/models/{task}/{variant}/{budget}/model.pt"

    def metrics(self) -> list[str]:
        return [f"results/studies/learning_curves/metrics/{t}/{v}/{b}.json"
                for t in self.tasks for v in self.variants for b in self.budgets]

    def train_configs(self) -> list[str]:
        """The train_config.yaml of every point's model, in the order of :meth:`metrics`."""
        return [str(Path(self.model(t, v, b)).with_name("train_config.yaml"))
                for t in self.tasks for v in self.variants for b in self.budgets]

    def evaluation_inputs(self, config: dict, task: str, variant: str, budget: str) -> dict[str, list[str]]:
        """The evaluate rule's inputs with this point's model alone."""
        from xdmap import workflow

        return workflow.evaluation_inputs(config, task, variant) | {"models": [self.model(task, variant, budget)]}

    def trained(self) -> list[str]:
        """The models the study trains itself (every budget but x1)."""
        return [self.model(t, v, b) for t in self.tasks for v in self.variants for b in self.budgets
                if budget_factor(b) != 1.0]


def curve_rows(points: list[dict]) -> pd.DataFrame:
    """The study's table from one record per point: {task, variant, budget, steps, summary} with
    the seed summary of its one model against the truth (xdmap.metrics.scores.seed_summary)."""
    rows = []
    for p in points:
        metric = HEADLINE[p["task"]]
        s = p["summary"][metric]
        row = {"task": p["task"], "metric": metric, "variant": p["variant"], "budget": budget_factor(p["budget"]),
               "steps": int(p["steps"]), "score": s["mean"], "ci_low": s["ci_low"], "ci_high": s["ci_high"]}
        row.update({f"IoU_{c}": p["summary"][f"IoU_{c}"]["mean"] for c in ("Po", "TL", "TS")
                    if f"IoU_{c}" in p["summary"]})
        rows.append(row)
    table = pd.DataFrame(rows)
    if len(table):
        table = table.sort_values(["task", "variant", "budget"], kind="stable").reset_index(drop=True)
    return table


def ordering(table: pd.DataFrame, order: tuple[str, ...]) -> pd.DataFrame:
    """Per task and budget, whether the scores keep ``order`` (variants, best first): one row each
    with the scores in that order and ``holds`` (True where each beats the next)."""
    out = []
    for (task, budget), g in table.groupby(["task", "budget"], sort=True):
        by = dict(zip(g["variant"], g["score"]))
        if not all(v in by for v in order):
            continue
        values = [by[v] for v in order]
        out.append({"task": task, "budget": budget, "steps": int(g["steps"].iloc[0]),
                    **{v: by[v] for v in order},
                    "holds": bool(all(np.isfinite(values)) and all(a > b for a, b in zip(values, values[1:])))})
    return pd.DataFrame(out)


def figure(table: pd.DataFrame):
    """Score against steps (log 2), one panel per task, a line per variant with its interval."""
    from matplotlib.figure import Figure

    tasks = list(dict.fromkeys(table["task"]))
    fig = Figure(figsize=(4.2 * max(len(tasks), 1), 3.4))
    for k, task in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), k + 1)
        g = table[table["task"] == task]
        for variant, line in g.groupby("variant", sort=False):
            ax.errorbar(line["steps"], line["score"], yerr=[line["score"] - line["ci_low"], line["ci_high"] - line["score"]],
                        marker="o", capsize=3, lw=1.2, label=variant)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("optimiser steps")
        ax.set_ylabel(f"{g['metric'].iloc[0]} vs truth (%)")
        ax.set_title(task, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------ jobs

def train_point(task: str, variant: str, budget: str, training: dict, master_seed: int, inputs: dict,
                out: dict[str, str]) -> None:
    """Rule learning_curve_train: the task's seed-0 model of a variant at one budget."""
    from xdmap.learn.jobs import train_job

    factor = budget_factor(budget)
    if factor == 1.0:
        raise ValueError(f"learning curve {task} {variant}: budget x1 is the main run's seed-0 model, not retrained")
    scaled = dict(training) | {task: budget_section(training[task], factor)}
    train_job(task, variant, 0, training=scaled, master_seed=master_seed, inputs=inputs["inputs"],
              labels=inputs["labels"], splits=inputs["splits"], drives=inputs["drives"], poses=inputs["poses"],
              out=out)


def _trained_steps(path: str, task: str, variant: str) -> int:
    """The optimiser steps a model ran, from its train_config.yaml, which must be of (task, variant)."""
    try:
        cfg = yaml.safe_load(Path(path).read_text())
        found = (cfg["task"], cfg["variant"])
        steps = int(cfg["train"]["steps"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: expected a model's train_config.yaml with task, variant and train.steps "
                         f"({type(err).__name__}: {err})") from err
    if found != (task, variant):
        raise ValueError(f"{path}: the config of a {found[0]} {found[1]} model, expected {task} {variant}")
    return steps


def table_job(metric_paths: list[str], train_configs: list[str], order: tuple[str, ...], out: dict[str, str]) -> None:
    """Rule learning_curves: the table (one row per point), the ordering per budget and the figure."""
    from xdmap import plotting
    from xdmap.learn import checkpoint

    if len(metric_paths) != len(train_configs):
        raise ValueError(f"learning curves: {len(metric_paths)} metrics for {len(train_configs)} model configs")
    points = []
    for path, cfg_path in zip(metric_paths, train_configs):
        m, _ = checkpoint.load_model_metrics(path)
        steps = _trained_steps(cfg_path, m.task, m.variant)
        budget = Path(path).name.removesuffix(".json")
        points.append({"task": m.task, "variant": m.variant, "budget": budget, "steps": steps,
                       "summary": m.summary["truth"]})
    table = curve_rows(points)
    save_table(table, out["table_csv"], out["table_md"], digits=1)
    save_table(ordering(table, order), out["ordering_csv"], out["ordering_md"], digits=1)
    plotting.save(figure(table), out["figure"])
