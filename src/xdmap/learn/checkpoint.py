"""Model checkpoints (model.pt) and model metrics (results/metrics/{task}/{variant}.json).

A checkpoint holds a trained model's identity, the config section it was built from, its input
normalisation and its weights. Reading one builds nothing: :func:`read_model` returns the
record, the caller builds the model from it (:func:`xdmap.learn.models.load` with
``learn.models.build``), and :func:`load_weights` puts the weights into that model, the order of
Mask2Former's train_net.py. Torch files are read with ``weights_only=True`` (:func:`load_torch`),
so a file that would build other objects, and so run code, is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any, Protocol, TypeVar

import pandas as pd

from xdmap import io
from xdmap.artifacts import ArtifactError, RecordArtifact, check_keys, regular_file
from xdmap.learn.data import Normalisation
from xdmap.learn.experiments import ModelMetrics
from xdmap.metrics.scores import FrameCounts

MODEL_FILE = "a model checkpoint (model.pt)"


class _Built(Protocol):
    """A model that learn.models built: its network is ``net``."""

    net: Any


M = TypeVar("M", bound=_Built)


@dataclass(frozen=True)
class ModelRecord:
    """What model.pt holds: the identity, the model config section, normalisation and weights."""

    task: str
    variant: str
    seed: int
    section: dict
    normalisation: Normalisation
    state_dict: dict

    @property
    def identity(self) -> dict:
        return {"task": self.task, "variant": self.variant, "seed": self.seed}


def save_model(path: str | Path, model, task: str, variant: str, seed: int, section: dict) -> None:
    """A trained model (model.pt): its identity, the model config section it was built from, the
    input normalisation, and the weights. torch.save, written atomically."""
    import torch

    record = {"artifact": "model", "task": task, "variant": variant, "seed": int(seed), "model": section,
              "normalisation": model.norm.to_dict(), "state_dict": model.net.state_dict()}
    # through a buffer: torch.save names the archive's root folder after the file, here a random
    # temporary name, and two runs would differ in those bytes alone
    buffer = BytesIO()
    torch.save(record, buffer)
    with io.atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())


def load_torch(path: str | Path, device: str, what: str):
    """A torch file of tensors and plain containers, read with ``weights_only=True``: a pickle that
    would build any other object (and so run code, e.g. os.system) is refused, naming the file;
    nothing in it runs. Model records and resume states need nothing else."""
    import pickle

    import torch

    try:
        return torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as err:  # what weights_only refuses: a global outside its allow-list
        raise ArtifactError(path, "file", f"{what} of tensors and plain containers only (read with "
                            "torch.load(weights_only=True): a file that would build other objects can run code)",
                            str(err).splitlines()[0][:300]) from err
    except Exception as err:  # torch raises several kinds on a corrupt file
        raise ArtifactError(path, "file", f"a readable torch file: {what}", f"{type(err).__name__}: {err}") from err


def read_model(path: str | Path, device: str = "cpu", **expect: str) -> ModelRecord:
    """The record of model.pt, its identity checked against ``expect`` (task, variant)."""
    regular_file(path, MODEL_FILE)
    record = load_torch(path, device, MODEL_FILE)
    if not isinstance(record, dict):
        raise ArtifactError(path, "file", "a model record", type(record).__name__)
    check_keys(path, "model", ("task", "variant"), record, expect)
    try:
        return ModelRecord(record["task"], record["variant"], record["seed"], record["model"],
                           Normalisation.from_dict(record["normalisation"]), record["state_dict"])
    except (KeyError, TypeError, ValueError) as err:
        raise ArtifactError(path, "file", "a model record (task, variant, seed, model, normalisation, state_dict)",
                            repr(err)[:300]) from err


def load_weights(path: str | Path, model: M, record: ModelRecord) -> M:
    """Load the record's weights into ``model`` (built from the record's section), in eval mode."""
    try:
        model.net.load_state_dict(record.state_dict)
    except (KeyError, RuntimeError, ValueError) as err:
        raise ArtifactError(path, "state_dict", "weights of the model its config builds", str(err)[:300]) from err
    model.net.eval()
    return model


_MODEL_METRICS = RecordArtifact("model_metrics", ("reference_variant", "counts", "summary"), keys=("task", "variant"))


def save_model_metrics(path: str | Path, metrics: ModelMetrics, reference_variant: str) -> None:
    """results/metrics/{task}/{variant}.json: per reference (truth, protocol), the per-frame
    counts of every seed's model and the summary (xdmap.learn.experiments.ModelMetrics)."""
    record = {"reference_variant": reference_variant,
              "counts": {ref: [c.to_dict() for c in per_seed] for ref, per_seed in metrics.counts.items()},
              "summary": metrics.summary}
    _MODEL_METRICS.save(path, record, task=metrics.task, variant=metrics.variant)


def load_model_metrics(path: str | Path, **expect: str) -> tuple[ModelMetrics, str]:
    """The ModelMetrics of one (task, variant) and the reference variant of its protocol scores."""
    keys, record = _MODEL_METRICS.load_keyed(path, **expect)
    try:
        counts = {ref: [FrameCounts.from_dict(c) for c in per_seed] for ref, per_seed in record["counts"].items()}
    except (KeyError, TypeError, ValueError) as err:
        raise ArtifactError(path, "counts", "per-frame confusion (and panoptic) counts per seed", repr(err)) from err
    return ModelMetrics(keys["task"], keys["variant"], counts, record["summary"]), record["reference_variant"]


def save_loss_curve(path: str | Path, history: list[dict]) -> None:
    """loss.csv: step, loss, lr per training step. The wall time stays in the job's log and
    benchmark: in a result file it would make two runs of one config differ."""
    with io.atomic_path(path) as tmp:
        pd.DataFrame(history, columns=["step", "loss", "lr"]).to_csv(tmp, index=False)
