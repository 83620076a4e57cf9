"""Choose a training recipe without looking at a test frame: train one model on the training
frames of every sequence but a held-out one, and score it on the held-out sequence's
*training* frames against the synthetic truth.

    python -m xdmap.learn.probe --task panoptic2d --variant xdmap_r50_f10_mc --holdout seq3 \\
        --set crop_columns=256 --set model.pixel_ce_weight=0

reads a run's results/ (inputs, labels, splits, drives, poses, and config.yaml, or
``--configfile``) and prints
one JSON line: the settings, the steps, the CPU seconds of training, the scores on the
held-out frames and what the model predicts there (xdmap.learn.diagnostics) (every ``--every``-th of its training frames that the variant's labels hold).
The held-out sequence's test and buffer frames are never read, and its training frames are
not trained on, so a recipe chosen this way has seen no test frame (issue 22). ``--set`` edits
the task's training section (dotted keys; values are YAML).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from xdmap.split import TRAIN


def set_key(section: dict, dotted: str, value) -> dict:
    """A copy of ``section`` with ``dotted`` (e.g. model.pixel_ce_weight) set to ``value``; a key
    that the section does not have is an error (a typo must not probe the default)."""
    out = copy.deepcopy(section)
    node, parts = out, dotted.split(".")
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            raise KeyError(f"--set {dotted}: {p!r} is not a section of the task's training config")
        node = node[p]
    if parts[-1] not in node:
        raise KeyError(f"--set {dotted}: no key {parts[-1]!r} (expected one of {sorted(node)})")
    node[parts[-1]] = value
    return out


def holdout_split(split, labelled_frames: np.ndarray, every: int):
    """The held-out sequence's split with ``evaluate`` on every ``every``-th of its training
    frames that the labels hold, and off on every other frame (its test frames included)."""
    out = split.copy()
    train = out["split"].to_numpy() == TRAIN
    frames = out["frame"].to_numpy(np.int64)
    candidates = np.flatnonzero(train & np.isin(frames, labelled_frames))
    chosen = np.zeros(len(out), bool)
    chosen[candidates[::every]] = True
    out["evaluate"] = chosen
    return out


def run_probe(results: Path, task: str, variant: str, holdout: str, edits: list[tuple[str, object]],
              every: int = 5, seed_index: int = 0, threads: int = 1, configfile: Path | None = None) -> dict:
    import torch

    from xdmap.learn.data import AugmentParams
    from xdmap.learn.diagnostics import PredictionDiagnostics
    from xdmap.learn.jobs import load_sequences
    from xdmap.learn.models import InferenceParams
    from xdmap.learn.run import SequenceData, evaluate_models, model_seed, train_model
    from xdmap.learn.train import TrainParams
    from xdmap.metrics.scores import scores
    from xdmap.variants import Variant

    if configfile is None:
        effective = results / "config.yaml"  # the run's effective config (rule effective_config)
        if not effective.is_file():
            raise FileNotFoundError(f"{effective}: no effective config of a run there; run the workflow, or name "
                                    "the run's config with --configfile")
        config = yaml.safe_load(effective.read_text())
    else:
        from xdmap.config import load_config

        config = load_config(configfile)
    seqs = list(config["sequences"])
    if holdout not in seqs:
        raise ValueError(f"--holdout {holdout}: not a sequence of {results / 'config.yaml'} ({seqs})")
    mc = Variant.parse(variant).motion_compensation
    section = config["training"][task]
    for key, value in edits:
        section = set_key(section, key, value)
    folder = "mc" if mc else "nomc"
    data = load_sequences([results / f"inputs/{folder}/{s}/inputs.npz" for s in seqs],
                          [results / f"labels/{variant}/{s}/labels.npz" for s in seqs],
                          [results / f"{s}/split.parquet" for s in seqs],
                          [results / f"drives/{s}" for s in seqs], [results / f"{s}/poses.parquet" for s in seqs],
                          variant)
    train_part = [s for s in data if s.labels.sequence != holdout]
    held = next(s for s in data if s.labels.sequence == holdout)
    held = SequenceData(held.inputs, held.labels, holdout_split(held.split, held.labels.frames, every), held.drive,
                        held.track)
    torch.set_num_threads(threads)
    seed = model_seed(config["seed"], task, seed_index)
    t0 = time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        trained = train_model(task, mc, train_part, TrainParams.from_config(section),
                              AugmentParams.from_config(config["training"]["augment"]), section["model"], seed,
                              Path(tmp) / "resume.pt", "cpu", threads, section.get("crop_columns", 0))
    cpu = time.process_time() - t0
    inference = InferenceParams.from_config(config["training"]["inference"])
    diag = PredictionDiagnostics(inference.score_threshold)
    counts, _ = evaluate_models(task, mc, [trained.model], [held], config["labels"]["panoptic_min_points"],
                                inference=inference, diagnostics=[diag])
    s = scores(counts["truth"][0])
    return {"task": task, "variant": variant, "holdout": holdout, "set": dict(edits), "steps": trained.train.steps,
            "frames_trained": trained.n_samples, "frames_scored": len(counts["truth"][0].frames),
            "train_cpu_s": round(cpu, 1), "final_loss": round(float(np.mean([h["loss"] for h in trained.history[-10:]])), 4),
            **{k: round(v, 2) for k, v in s.items()}, "diagnostics": diag.summary()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--configfile", type=Path, default=None,
                        help="the run's config (default: the effective config the run wrote, RESULTS/config.yaml)")
    parser.add_argument("--task", required=True, choices=["semantic2d", "panoptic2d", "semantic3d"])
    parser.add_argument("--variant", required=True)
    parser.add_argument("--holdout", required=True, help="the sequence whose training frames are scored")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--every", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    edits = []
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--set {item}: expected KEY=VALUE")
        edits.append((key, yaml.safe_load(value)))
    import logging

    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(name)s %(message)s")
    try:
        out = run_probe(args.results, args.task, args.variant, args.holdout, edits, args.every,
                        threads=args.threads, configfile=args.configfile)
    except (FileNotFoundError, KeyError, ValueError) as err:
        parser.exit(2, f"probe: {err.args[0] if isinstance(err, KeyError) else err}\n")
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
