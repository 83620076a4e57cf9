"""The resolution study's results: one record per resolution (:func:`summarise`), and from the
records the study's table, its table by distance and its figure (:func:`study_tables`,
:func:`study_figure`).

Table columns (one row per resolution, in config order): label quality in percent against the
truth (xdmap.render.quality.quality_row): mIoU and IoU per class of the 2D labels all around,
undilated, inside the camera view with and without the dilation, within tau, and of the 3D
labels all around and within tau; map recall and precision per class in percent (local frame,
xdmap.mapping.quality.summarise); time per frame in ms of the simulation (the whole drive), of the
LiDAR scan alone and of the label rendering, and the map fit in s, each as wall time and as the
process's CPU time (``*_cpu_*``: what an idle machine would take per thread); per task the wall seconds per
training step, its multiple of the baseline's (the run's own sensor) and the job's peak memory
(MB); and the minutes that the run's training (training.<task>.steps x the models trained,
xdmap.workflow.training_runs) would take at this resolution and would add to the baseline's.
"""

from __future__ import annotations

from collections import Counter

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from xdmap import artifacts, labels, plotting
from xdmap import workflow as targets
from xdmap.drive import RawDrive
from xdmap.learn.train import TrainParams
from xdmap.mapping.quality import summarise as map_summary
from xdmap.render.breakdown import distance_table
from xdmap.render.quality import quality_row
from xdmap.render.quality import LabelQuality, load_label_quality
from xdmap.split import TRAIN
from xdmap.studies.resolution import SUMMARY, TIMED_STEPS, TIMING, TRAINING_COST, Lidar
from xdmap.tables import save_table
from xdmap.variants import TASKS

QUALITY = ("2d", "2d_undilated", "2d_fov", "2d_fov_undilated", "2d_range", "3d", "3d_range")
"""The label-quality measures of the table (suffixes of quality_row's miou* and iou*_<class>)."""

DISTANCE_KINDS = {"2d": "2D", "2d_undilated": "2D undilated", "3d": "3D"}


def summarise(lidar: Lidar, drive_shape: tuple[int, int], variant: str, sequence: str, quality: LabelQuality,
              counts: pd.DataFrame, errors: pd.DataFrame, distance: pd.DataFrame, timing: dict[str, dict],
              training: dict[str, dict]) -> dict:
    """The SUMMARY record of one resolution: label quality (quality_row, %), map recall and
    precision per class (local frame, %), label quality by distance (distance_table rows),
    timing {step: {frames, seconds}} of TIMED_STEPS and training {task: TRAINING_COST record}."""
    if tuple(drive_shape) != (lidar.rows, lidar.columns):
        raise ValueError(f"resolution {lidar.name}: the drive's LiDAR is {drive_shape[0]}x{drive_shape[1]}")
    for what, found, expected in (("timing", timing, TIMED_STEPS), ("training", training, TASKS)):
        if sorted(found) != sorted(expected):
            raise ValueError(f"resolution {lidar.name}: {what} of {sorted(found)}, expected {sorted(expected)}")
    row = quality_row(variant, sequence, quality)
    local = map_summary(counts, errors).query("frame == 'local'")
    return {"rows": lidar.rows, "columns": lidar.columns,
            "quality": {k: float(v) for k, v in row.items() if k not in ("variant", "sequence")},
            "map": {r["class"]: {"recall": 100 * r["recall"], "precision": 100 * r["precision"]}
                    for r in local.to_dict("records")},
            "timing": timing, "training": training,
            "distance": distance_table(distance).drop(columns="variant").to_dict("records")}


def summary_job(lidar: str, drive: str, quality: str, counts: str, errors: str, distance: str, timings: list[str],
                costs: list[str]) -> tuple[dict, dict]:
    """(identity {lidar, variant, sequence}, SUMMARY record) of one resolution's result files,
    each checked to be of this resolution, variant and sequence."""
    keys, q = load_label_quality(quality)
    seq, variant = keys["sequence"], keys["variant"]
    raw = RawDrive.open(drive)
    if raw.meta.sequence != seq:
        raise ValueError(f"{drive}: the drive of {raw.meta.sequence}, the labels of {seq}")
    timing = {k["step"]: r for k, r in (TIMING.load_keyed(p, lidar=lidar, sequence=seq) for p in timings)}
    training = {k["task"]: r for k, r in (TRAINING_COST.load_keyed(p, lidar=lidar, variant=variant, sequence=seq)
                                          for p in costs)}
    record = summarise(Lidar.parse(lidar), raw.meta.lidar.shape, variant, seq, q,
                       artifacts.MAP_COUNTS.load(counts, sequence=seq), artifacts.MAP_ERRORS.load(errors, sequence=seq),
                       artifacts.LABEL_DISTANCE.load(distance, variant=variant, sequence=seq), timing, training)
    return {"lidar": lidar, "variant": variant, "sequence": seq}, record


def default_training(training: dict, splits: dict[str, pd.DataFrame]) -> dict[str, tuple[int, int]]:
    """{task: (models the run trains, steps per model)} of the ``training`` config section;
    splits: {sequence: split} of every sequence, whose training frames give the steps of a task
    whose steps come from epochs (needed only then; xdmap.studies.resolution.split_inputs)."""
    runs = Counter(task for task, _, _ in targets.training_runs({"training": training}))
    n_train = sum(int((s["split"] == TRAIN).sum()) for s in splits.values())
    out = {}
    for task in TASKS:
        params = TrainParams.from_config(training[task])
        if params.epochs is not None and not splits:
            raise ValueError(f"training.{task}.epochs is set: the steps need every sequence's split")
        out[task] = (runs[task], params.for_frames(n_train).steps)
    return out


def study_tables(summaries: dict[str, dict], order: list[str], baseline: str,
                 runs: dict[str, tuple[int, int]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(the study table, the table by distance) from {lidar: SUMMARY record}, rows in ``order``;
    baseline: the lidar the multiples and the added minutes refer to; runs: default_training."""
    if sorted(summaries) != sorted(order) or baseline not in order:
        raise ValueError(f"resolution study: summaries of {sorted(summaries)}, expected {order} "
                         f"with the baseline {baseline}")
    classes = [labels.class_name(c) for c in labels.OBJECT_CLASSES]
    rows, by_distance = [], []
    for name in order:
        s = summaries[name]
        row = {"lidar": name, "rows": s["rows"], "columns": s["columns"]}
        for m in QUALITY:
            row[f"miou{m}"] = s["quality"][f"miou{m}"]
            row.update({f"iou{m}_{c}": s["quality"][f"iou{m}_{c}"] for c in classes})
        for c in classes:
            row[f"map_recall_{c}"], row[f"map_precision_{c}"] = s["map"][c]["recall"], s["map"][c]["precision"]
        for step, column in (("simulation", "sim"), ("lidar_scan", "scan"), ("rendering", "render")):
            t = s["timing"][step]
            row[f"{column}_ms_per_frame"] = 1e3 * t["seconds"] / t["frames"]
            row[f"{column}_cpu_ms_per_frame"] = 1e3 * t["cpu_seconds"] / t["frames"]
        fit = s["timing"]["map_fit"]
        row["map_fit_s"], row["map_fit_cpu_s"] = fit["seconds"], fit["cpu_seconds"]
        for task in TASKS:
            row[f"s_per_step_{task}"] = s["training"][task]["seconds_per_step"]
            row[f"peak_mb_{task}"] = s["training"][task]["peak_rss_mb"]
        row["train_min"] = sum(n * steps * row[f"s_per_step_{task}"] for task, (n, steps) in runs.items()) / 60
        rows.append(row)
        by_distance.append(pd.DataFrame(s["distance"]).assign(lidar=name, rows=s["rows"], columns=s["columns"]))
    table = pd.DataFrame(rows)
    base = table.set_index("lidar").loc[baseline]
    for task in TASKS:
        at = table.columns.get_loc(f"s_per_step_{task}") + 1
        table.insert(at, f"x_{task}", table[f"s_per_step_{task}"] / base[f"s_per_step_{task}"])
    table["added_train_min"] = table["train_min"] - base["train_min"]
    distance = pd.concat(by_distance, ignore_index=True)
    front = ["lidar", "rows", "columns"]
    return table, distance[front + [c for c in distance.columns if c not in front]]


def load_summaries(paths: list[str], variant: str, sequence: str) -> dict[str, dict]:
    """{lidar: SUMMARY record} of the summaries of one variant and sequence, keyed by the lidar
    each records."""
    out = {}
    for path in paths:
        keys, record = SUMMARY.load_keyed(path, variant=variant, sequence=sequence)
        if keys["lidar"] in out:
            raise ValueError(f"{path}: a second summary of {keys['lidar']}")
        out[keys["lidar"]] = record
    return out


def study_figure(by_distance: pd.DataFrame, order: list[str]) -> Figure:
    """Label IoU by distance: one panel per kind (rows: 2D, 2D undilated, 3D) and class
    (columns), one line per resolution (in ``order``, darker = coarser first)."""
    classes = [labels.class_name(c) for c in labels.OBJECT_CLASSES]
    fig = Figure(figsize=(13, 9), dpi=110)
    axes = fig.subplots(len(DISTANCE_KINDS), len(classes), sharex=True, sharey=True, squeeze=False)
    colours = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, len(order)))
    for row, (kind, title) in zip(axes, DISTANCE_KINDS.items()):
        for ax, name in zip(row, classes):
            for lidar, colour in zip(order, colours):
                sel = by_distance[(by_distance["lidar"] == lidar) & (by_distance["kind"] == kind)
                                  & (by_distance["class"] == name)]
                ax.plot(sel["from_m"], sel["iou"], marker=".", color=colour, label=lidar)
            ax.set(title=f"{name}: {title}", ylim=(0, 100))
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("distance from the sensor (m, bin start)")
    for ax in axes[:, 0]:
        ax.set_ylabel("label IoU (%)")
    axes[0, 0].legend(title="LiDAR", fontsize=8)
    fig.tight_layout()
    return fig


def save_study(table: pd.DataFrame, by_distance: pd.DataFrame, order: list[str], out: dict[str, str]) -> None:
    """Write the tables (CSV and Markdown) and the figure; out: csv, md, distance_csv, distance_md, figure."""
    save_table(table, out["csv"], out["md"], digits=2)
    save_table(by_distance, out["distance_csv"], out["distance_md"], digits=1)
    plotting.save(study_figure(by_distance, order), out["figure"])
