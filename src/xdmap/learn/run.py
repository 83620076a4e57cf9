"""Train one model (rule train) and evaluate a variant's models (rule evaluate).

Training: the variant's training frames of every sequence (xdmap.learn.data), the normalisation
from them, a fixed number of steps with batches drawn uniformly with replacement (the same
number of steps for every variant: a lower sampling rate means fewer distinct samples), and
the model, its normalisation, the effective training config and the loss curve written out.

Evaluation: every evaluated test frame (split 'evaluate') of every sequence, each seed's model,
against two references: the synthetic truth (per point of the scan; pixels through the
projection index of the same deskew the inputs used), and the paper's protocol, whose reference
is the XD-MAP labels of a named variant on those frames (training.reference_variant). Counts are
kept per frame, so the scores carry a bootstrap interval (xdmap.metrics.scores).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from xdmap import labels, seeding
from xdmap.drive import RawDrive
from xdmap.learn import data
from xdmap.learn.data import AugmentParams, PointSet, RangeSet, TrainingDataError
from xdmap.learn.diagnostics import PredictionDiagnostics
from xdmap.learn.models import TASKS_2D, InferenceParams, Model, PointModel, RangeModel, build, check_task
from xdmap.learn.train import TrainParams, fit, step_rng
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.scores import FrameCounts
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.inputs import NetworkInputs
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import project_points
from xdmap.split import TRAIN

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class SequenceData:
    """What training and evaluation read of one sequence (the drive and track only for 3D and
    for evaluation; the labels are the variant's, or the reference variant's for evaluation)."""

    inputs: NetworkInputs
    labels: SequenceLabels
    split: pd.DataFrame
    drive: RawDrive | None = None
    track: PoseTrack | None = None

    def scan_source(self) -> tuple[RawDrive, PoseTrack]:
        """(the drive, its pose track): what 3D training and every evaluation read."""
        if self.drive is None or self.track is None:
            raise TrainingDataError(f"{self.labels.sequence}: no drive and poses were loaded (3D training and "
                                    "evaluation read the scans)")
        return self.drive, self.track


def model_seed(master_seed: int, task: str, seed_index: int) -> int:
    """The seed of the seed_index-th model of a task: the same for every variant (common random
    numbers: the variants of a comparison start from the same initial weights)."""
    return int(seeding.rng(master_seed, "train", task, seed_index).integers(2**31))


@dataclass(frozen=True, eq=False)
class TrainedModel:
    model: Model
    history: list[dict]
    n_samples: int
    seed: int
    train: TrainParams  # as run (steps from epochs, if given)


def train_model(task: str, variant_mc: bool, sequences: list[SequenceData], train: TrainParams,
                augment: AugmentParams, model_section: dict, seed: int, state: Path, device: str = "cpu",
                threads: int = 1, crop_columns: int = 0) -> TrainedModel:
    """Train one model of a task on a variant's training frames (see the module doc); 2D samples
    are cropped to ``crop_columns`` columns around a labelled pixel (0: whole frames;
    :func:`xdmap.learn.data.crop_range`)."""
    import torch

    check_task(task)
    if crop_columns < 0 or (crop_columns and task not in TASKS_2D):
        raise ValueError(f"training.{task}.crop_columns: expected 0, or > 0 for a 2D task, found {crop_columns}")
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    frames = [data.training_frames(s.labels, s.split) for s in sequences]
    n = sum(len(f) for f in frames)
    if n == 0:
        raise TrainingDataError(f"{task}: no training frame in {[s.labels.sequence for s in sequences]} "
                                f"(labels of {sequences[0].labels.variant if sequences else '?'})")
    norm = data.channel_statistics([(s.inputs, f) for s, f in zip(sequences, frames)])
    train = train.for_frames(sum(int((s.split["split"] == TRAIN).sum()) for s in sequences))
    dataset: RangeSet | PointSet
    if task in TASKS_2D:
        dataset = RangeSet([(s.inputs, s.labels, f) for s, f in zip(sequences, frames)])
    else:
        dataset = PointSet([(*s.scan_source(), s.labels, f) for s, f in zip(sequences, frames)], variant_mc)
    log.info("%s: %d training frames of %d sequences; %d steps at batch %d (%.1f passes)", task, len(dataset),
             len(sequences), train.steps, train.batch_size, train.steps * train.batch_size / len(dataset))
    if train.batch_size > len(dataset):
        log.warning("%s: batch %d is larger than the %d training frames: batches draw frames with replacement, so "
                    "every batch repeats frames (training.%s.batch_size)", task, train.batch_size, len(dataset), task)
    torch.manual_seed(seed)
    model = build(task, model_section, norm, device)
    log.info("%s: %d parameters", task, sum(p.numel() for p in model.net.parameters()))
    balance = float(model_section.get("pixel_ce_balance", 0.0)) if task in TASKS_2D else 0.0
    if balance > 0 and isinstance(model, RangeModel) and isinstance(dataset, RangeSet):
        from xdmap.learn.range2d import CLASSES, balanced_class_weights

        pixels = dataset.class_pixels(len(CLASSES))
        class_weights = balanced_class_weights(pixels, balance)
        model.weights = dataclasses.replace(model.weights, pixel_class_weights=class_weights)
        log.info("%s: pixel cross-entropy class weights %s from the training labels' pixels %s", task,
                 [round(x, 3) for x in class_weights], pixels.tolist())

    def batch_loss(step: int) -> "torch.Tensor":
        pick = step_rng(seed, "batch", step).integers(0, len(dataset), train.batch_size)
        rng = step_rng(seed, "augment", step)
        if isinstance(model, RangeModel) and isinstance(dataset, RangeSet):
            return model.batch_loss([dataset.sample(int(k)) for k in pick], rng, augment, crop_columns)
        if isinstance(model, PointModel) and isinstance(dataset, PointSet):
            return model.batch_loss([dataset.sample(int(k)) for k in pick], rng, augment)
        raise TypeError(f"{task}: a {type(model).__name__} cannot train on a {type(dataset).__name__}")

    groups = model.param_groups(train.lr, train.backbone_multiplier, train.weight_decay)
    run = {"task": task, "train": dataclasses.asdict(train), "augment": dataclasses.asdict(augment),
           "model": model_section, "crop_columns": crop_columns, "frames": [dataset.frame_key(k) for k in range(len(dataset))]}
    fingerprint = hashlib.sha256(json.dumps(run, sort_keys=True, default=str).encode()).hexdigest()[:16]
    history = fit(model.net, groups, batch_loss, train, seed, state, device, fingerprint)
    return TrainedModel(model, history, len(dataset), seed, train)


# ------------------------------------------------------------------------------------- evaluation

@dataclass(eq=False)
class Prediction:
    """One frame's prediction: semantic/instance [H,W] (2D) or semantic [N] (3D, instance None)."""

    sequence: str
    frame: int
    semantic: np.ndarray
    instance: np.ndarray | None


def _references(seq: SequenceData, frame: int, k_ref: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per point (semantic, instance) of both references for one frame of the scan."""
    out = {}
    drive, _ = seq.scan_source()
    if drive.has_truth:
        truth = drive.truth_points(frame)
        out["truth"] = (truth["semantic"], truth["instance"])
    psem, pinst = seq.labels.points(k_ref)
    out["protocol"] = (psem, pinst)
    return out


@dataclass(frozen=True, eq=False)
class _EvalFrame:
    """What every model of a variant is evaluated on in one frame, loaded once: the model's input
    (2D: raw channels [5,H,W] and valid [H,W]; 3D: points [N,3] and intensity [N]) and each
    reference's (semantic, instance) on the scored elements (2D: the valid pixels; 3D: the points)."""

    sequence: str
    frame: int
    inputs: tuple[np.ndarray, np.ndarray]
    valid: np.ndarray | None
    refs: dict[str, tuple[np.ndarray, np.ndarray]]


def evaluation_frames(task: str, variant_mc: bool, sequences: list[SequenceData]):
    """The evaluated frames of every sequence, in order, each deskewed and projected once."""
    for seq in sequences:
        for frame in data.evaluated_frames(seq.split):
            frame = int(frame)
            drive, track = seq.scan_source()
            scan = drive.scan(frame)
            xyz = scan_at_reference(drive, frame, track, variant_mc, scan)
            refs = _references(seq, frame, seq.labels.index(frame))
            if task not in TASKS_2D:
                yield _EvalFrame(drive.meta.sequence, frame, (xyz, scan.intensity), None, refs)
                continue
            proj = project_points(xyz, drive.meta.lidar)
            k = int(data.positions(seq.inputs.frames, [frame], f"inputs {seq.inputs.sequence}")[0])
            if not np.array_equal(seq.inputs.valid[k], proj.valid):
                raise TrainingDataError(f"inputs {seq.inputs.sequence} frame {frame}: the network inputs' "
                                        "returns differ from the scan's projection (inputs of another "
                                        "deskew or drive?)")
            winner = proj.index[proj.valid]
            yield _EvalFrame(seq.inputs.sequence, frame, (seq.inputs.channels[k].astype(np.float32), proj.valid),
                             proj.valid, {name: (s[winner], i[winner]) for name, (s, i) in refs.items()})


def _predict(task: str, model, inputs: tuple, valid: np.ndarray | None, inference: InferenceParams,
             diag: PredictionDiagnostics | None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
    """(semantic, instance) of one frame as predicted, and the same on the scored elements (2D:
    the valid pixels; 3D: every point)."""
    if task in TASKS_2D:
        sem, inst = model.predict(*inputs, inference=inference, diagnostics=diag)
        return sem, inst, sem[valid], inst[valid]
    sem = model.predict(*inputs)
    if diag is not None:
        diag.add_pixels(sem)
    return sem, None, sem, None


def evaluate_models(task: str, variant_mc: bool, models: list, sequences: list[SequenceData],
                    panoptic_min_points: int = 1, keep: Callable[[int, Prediction], None] | None = None,
                    inference: InferenceParams | None = None,
                    diagnostics: list[PredictionDiagnostics] | None = None) -> tuple[dict[str, list[FrameCounts]], float]:
    """Counts per frame for each reference ({reference: [FrameCounts per model]}) and the share of
    predicted ignore labels (255; a model never predicts ignore, so it must be 0); ``sequences``
    carry the reference variant's labels. Each frame is loaded, deskewed and projected once for
    all the models; each prediction goes to ``keep(model index, prediction)`` as it is made (a
    writer saves it) and is not held: memory does not grow with the frames. ``diagnostics``, one
    per model, collect what each predicts (against the truth, else the protocol's labels)."""
    check_task(task)
    inference = inference or InferenceParams()
    per_ref: list[dict[str, tuple[list, list, list]]] = [{} for _ in models]
    ignored = predicted = 0
    for ev in evaluation_frames(task, variant_mc, sequences):
        for m, model in enumerate(models):
            diag = None if diagnostics is None else diagnostics[m]
            sem, inst, p_sem, p_inst = _predict(task, model, ev.inputs, ev.valid, inference, diag)
            if diag is not None:
                diag.add_reference(ev.refs.get("truth", ev.refs["protocol"])[0])
            ignored += int((sem == labels.IGNORE).sum())
            predicted += sem.size
            if keep is not None:
                keep(m, Prediction(ev.sequence, ev.frame, sem, inst))
            for name, (r_sem, r_inst) in ev.refs.items():
                frames_, cms, pqs = per_ref[m].setdefault(name, ([], [], []))
                frames_.append((ev.sequence, ev.frame))
                cms.append(ConfusionMatrix().accumulate(p_sem, r_sem))
                if task == "panoptic2d":
                    pqs.append(PanopticQuality(min_points=panoptic_min_points).accumulate(p_sem, p_inst, r_sem, r_inst))
    counts: dict[str, list[FrameCounts]] = {}
    for refs in per_ref:
        for name, (frames_, cms, pqs) in refs.items():
            counts.setdefault(name, []).append(FrameCounts.collect(frames_, cms, pqs if task == "panoptic2d" else None))
    return counts, ignored / max(predicted, 1)


def training_diagnostics(task: str, variant_mc: bool, models: list, sequences: list[SequenceData], n_frames: int,
                         inference: InferenceParams | None = None) -> list[PredictionDiagnostics]:
    """What each model predicts on ``n_frames`` of the variant's training frames (spread evenly
    over them, in sequence order) against the variant's own labels (``sequences`` carry them):
    does it fit what it was trained on?"""
    check_task(task)
    inference = inference or InferenceParams()
    out = [PredictionDiagnostics(inference.score_threshold) for _ in models]
    keys = [(s, int(f)) for s in sequences for f in data.training_frames(s.labels, s.split)]
    if not keys or n_frames <= 0:
        return out
    chosen = np.unique(np.linspace(0, len(keys) - 1, min(n_frames, len(keys))).round().astype(int))
    for k in chosen:
        seq, frame = keys[int(k)]
        j = seq.labels.index(frame)
        if task in TASKS_2D:
            i = int(data.positions(seq.inputs.frames, [frame], f"inputs {seq.inputs.sequence}")[0])
            valid = seq.inputs.valid[i]
            inputs, ref = (seq.inputs.channels[i].astype(np.float32), valid), seq.labels.semantic[j][valid]
        else:
            drive, track = seq.scan_source()
            scan = drive.scan(frame)
            xyz = scan_at_reference(drive, frame, track, variant_mc, scan)
            inputs, valid, ref = (xyz, scan.intensity), None, seq.labels.points(j)[0]
        for model, diag in zip(models, out):
            _predict(task, model, inputs, valid, inference, diag)
            diag.add_reference(ref)
    return out
