"""The training, evaluation and table jobs (rules train, evaluate, model_tables): they read the
artifacts, pair them by the sequence each records, call xdmap.learn and write the results."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path


from xdmap import artifacts, io, plotting
from xdmap.drive import RawDrive
from xdmap.learn import checkpoint, experiments, predictions
from xdmap.learn.checkpoint import save_loss_curve
from xdmap.learn.data import AugmentParams
from xdmap.learn.diagnostics import PredictionDiagnostics, log_lines
from xdmap.learn.experiments import ModelMetrics
from xdmap.learn.models import InferenceParams, load, resolve_device
from xdmap.learn.run import SequenceData, evaluate_models, model_seed, train_model, training_diagnostics
from xdmap.learn.train import TrainParams, loss_curve_figure
from xdmap.metrics.scores import seed_summary
from xdmap.poses.table import load_poses
from xdmap.render.inputs import load_inputs
from xdmap.render.labelset import load_labels
from xdmap.tables import save_table, save_table_tex
from xdmap.variants import Variant

log = logging.getLogger(__name__)


def load_sequences(inputs: list, labels: list, splits: list, drives: list | None = None,
                   poses: list | None = None, variant: str | None = None) -> list[SequenceData]:
    """The SequenceData of every sequence, paired by the sequence each file records, in the
    order of the inputs."""
    ins = artifacts.by_sequence((i.sequence, i) for i in map(load_inputs, inputs))
    expect = {} if variant is None else {"variant": variant}
    lab = artifacts.by_sequence((x.sequence, x) for x in (load_labels(p, **expect) for p in labels))
    spl = artifacts.load_tables(artifacts.SPLIT, splits)
    drv = artifacts.by_sequence((d.meta.sequence, d) for d in map(RawDrive.open, drives or []))
    trk = artifacts.by_sequence((p.sequence, p.track) for p in map(load_poses, poses or []))
    for name, part in (("labels", lab), ("splits", spl)) + ((("drives", drv), ("poses", trk)) if drives else ()):
        if set(part) != set(ins):
            raise ValueError(f"{name}: sequences {sorted(part)} differ from the inputs' {sorted(ins)}")
    return [SequenceData(ins[s], lab[s], spl[s], drv.get(s), trk.get(s)) for s in ins]


def train_job(task: str, variant: str, seed_index: int, *, training: dict, master_seed: int, inputs: list,
              labels: list, splits: list, drives: list, poses: list, out: dict[str, str]) -> None:
    """Train the seed_index-th model of (task, variant); out: model, normalisation, config, curve_csv,
    curve_png. Past the wildcards every argument is named, as the rule's inputs are."""
    v = Variant.parse(variant)
    section = training[task]
    train, augment = TrainParams.from_config(section), AugmentParams.from_config(training["augment"])
    device = resolve_device(training["device"])
    seqs = load_sequences(inputs, labels, splits, drives if task == "semantic3d" else None,
                          poses if task == "semantic3d" else None, variant)
    seed = model_seed(master_seed, task, seed_index)
    state = Path(out["model"]).parent / "resume.pt"
    trained = train_model(task, v.motion_compensation, seqs, train, augment, section["model"], seed, state, device,
                          training["threads"], section.get("crop_columns", 0))
    io.save_yaml(out["normalisation"], trained.model.norm.to_dict())
    io.save_yaml(out["config"], {"task": task, "variant": variant, "seed_index": seed_index, "seed": seed,
                                 "device": device, "threads": training["threads"],
                                 "train": dataclasses.asdict(trained.train), "augment": dataclasses.asdict(augment),
                                 "crop_columns": section.get("crop_columns", 0),
                                 "model": section["model"], "training_frames": trained.n_samples,
                                 "sequences": [s.labels.sequence for s in seqs]})
    save_loss_curve(out["curve_csv"], trained.history)
    plotting.save(loss_curve_figure(trained.history, f"{task} {variant} seed {seed_index}"), out["curve_png"])
    checkpoint.save_model(out["model"], trained.model, task, variant, seed_index, section["model"])
    state.unlink(missing_ok=True)


def evaluate_job(task: str, variant: str, *, training: dict, panoptic_min_points: int, models: list, inputs: list,
                 reference_labels: list, splits: list, drives: list, poses: list, metrics_out: str,
                 predictions_out: str, own_labels: list | None = None) -> None:
    """Evaluate every seed's model of (task, variant) on the evaluated test frames. With
    ``own_labels`` (the variant's), the log also shows what each model predicts on
    ``training.diagnostic_frames`` of its training frames (xdmap.learn.diagnostics)."""
    v = Variant.parse(variant)
    device = resolve_device(training["device"])
    import torch

    torch.set_num_threads(training["threads"])
    inference = InferenceParams.from_config(training["inference"])
    loaded = [load(p, device, task=task, variant=variant) for p in models]
    seqs = load_sequences(inputs, reference_labels, splits, drives, poses, training["reference_variant"])
    seeds = [ident["seed"] for ident, _ in loaded]
    test_diag = [PredictionDiagnostics(inference.score_threshold) for _ in loaded]
    with predictions.writing(predictions_out, task) as add:  # saved frame by frame, replaced when complete
        counts, share = evaluate_models(task, v.motion_compensation, [m for _, m in loaded], seqs, panoptic_min_points,
                                        keep=lambda m, p: add(seeds[m], p), inference=inference,
                                        diagnostics=test_diag)
        if share:
            raise ValueError(f"{task} {variant}: {share:.2%} of the predictions are ignore (255); a model predicts a class")
    train_diag = []
    if own_labels:
        own = load_sequences(inputs, own_labels, splits, drives, poses, variant)
        train_diag = training_diagnostics(task, v.motion_compensation, [m for _, m in loaded], own,
                                          training["diagnostic_frames"], inference)
    for k, seed in enumerate(seeds):
        for what, diags in (("training frames", train_diag), ("test frames", test_diag)):
            if diags:
                for line in log_lines(f"{task} {variant} seed {seed}, {what}", diags[k].summary()):
                    log.info("%s", line)
                if diags[k].silent_classes():
                    log.warning("%s %s seed %s predicts no %s on the %s", task, variant, seed,
                                ", ".join(diags[k].silent_classes()), what)
    summary = {ref: seed_summary(per_seed, training["bootstrap_samples"], 0) for ref, per_seed in counts.items()}
    for ref, s in summary.items():
        log.info("%s %s vs %s: %s", task, variant, ref,
                 {k: round(x["mean"], 2) for k, x in s.items() if k in ("mIoU", "PQ_th")})
    checkpoint.save_model_metrics(metrics_out, ModelMetrics(task, variant, counts, summary),
                                 training["reference_variant"])


def tables_job(metric_paths: list, training: dict, out: dict[str, str]) -> None:
    """Tables 2 and 3 (truth and the paper's protocol) and the claims; out: {name}_{csv,md,tex}."""
    metrics: dict[tuple[str, str], ModelMetrics] = {}
    reference_variant = None
    for path in metric_paths:
        m, reference_variant = checkpoint.load_model_metrics(path)
        if (m.task, m.variant) in metrics:
            raise ValueError(f"{path}: metrics of {m.task} {m.variant} twice")
        metrics[(m.task, m.variant)] = m
    note = f"reference: the synthetic truth; protocol tables: the {reference_variant} labels of the test frames"
    for name, build, ref in (("table2", experiments.table2, "truth"), ("table2_protocol", experiments.table2, "protocol"),
                             ("table3", experiments.table3, "truth"), ("table3_protocol", experiments.table3, "protocol")):
        table = build(metrics, ref)
        save_table(table, out[f"{name}_csv"], out[f"{name}_md"], digits=1)
        save_table_tex(table, out[f"{name}_tex"], digits=1, caption=f"{name}: ours beside the paper's; {note}")
    claims = experiments.claims_table(metrics, "truth", training["bootstrap_samples"])
    save_table(claims, out["claims_csv"], out["claims_md"], digits=1)


def prediction_figures_job(shown: list[str], prediction_dirs_2d: list[str], prediction_dir_3d: str | None,
                           inputs: list, labels: list, splits: list, drives: list, poses: list, out: dict) -> None:
    """The prediction figures of the first sequence (in config order) with evaluated frames.
    shown: the variants whose labels and seed-0 predictions are shown (XD-MAP first); labels:
    their labels of every sequence; prediction_dirs_2d: results/predictions/semantic2d/{variant}
    of each (matched by the folder's name)."""
    from xdmap.learn.data import evaluated_frames

    dirs = {Path(d).name: str(d) for d in prediction_dirs_2d}
    if sorted(dirs) != sorted(shown):
        raise ValueError(f"prediction figures: predictions of {sorted(dirs)}, expected those of {sorted(shown)}")
    from xdmap.learn.figures import prediction_figures

    splits_by = artifacts.load_tables(artifacts.SPLIT, splits)
    seq = next((s for s in splits_by if len(evaluated_frames(splits_by[s]))), None)
    if seq is None:
        raise ValueError(f"prediction figures: no sequence of {sorted(splits_by)} has an evaluated frame")
    drive = next(d for d in map(RawDrive.open, drives) if d.meta.sequence == seq)
    track = next(p.track for p in map(load_poses, poses) if p.sequence == seq)
    ins = next(i for i in map(load_inputs, inputs) if i.sequence == seq)
    pseudo = [lab for lab in map(load_labels, labels) if lab.sequence == seq]
    pseudo.sort(key=lambda lab: shown.index(lab.variant))
    panels, bev = prediction_figures(drive, track, splits_by[seq], ins, pseudo,
                                     {v: str(Path(d) / "seed0" / seq) for v, d in dirs.items()},
                                     None if prediction_dir_3d is None else str(Path(prediction_dir_3d) / "seed0" / seq))
    plotting.save(panels, out["panels"])
    plotting.save(bev, out["bev"])
