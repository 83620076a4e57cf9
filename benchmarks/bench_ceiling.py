"""The mask-resolution ceiling of the 2D models on a finished run's evaluated test frames: for
every truth instance (pole, traffic light, sign) of every evaluated frame, the best IoU that
mask logits smooth at Mask2Former's stride 4 can reach (xdmap.learn.range2d.smooth_ceiling),
at model.column_scale 1, 2 and 4; per class the mean, and the share above PQ's 0.5 (an
instance below it cannot be a true positive however well the model learns)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from xdmap import labels
from xdmap.learn.range2d import smooth_ceiling

REPO = Path(__file__).resolve().parents[1]
SCALES = (1, 2, 4)


def run_config(results: Path) -> dict | None:
    """The run's effective config (RESULTS/config.yaml), else the default config's when RESULTS is
    the checkout's results/ of a run that has not written it yet; None without either."""
    import yaml

    from xdmap.config import load_config

    if (results / "config.yaml").is_file():
        return yaml.safe_load((results / "config.yaml").read_text())
    if results.resolve() == (REPO / "results").resolve() and (results / "split_check.json").is_file():
        return load_config(REPO / "config" / "config.yaml")
    return None


def measure(results: Path, config: dict, variant: str = "xdmap_r50_f10_mc") -> dict:
    from xdmap.learn.jobs import load_sequences
    from xdmap.learn.run import evaluation_frames

    seqs = list(config["sequences"])
    data = load_sequences([results / f"inputs/mc/{s}/inputs.npz" for s in seqs],
                          [results / f"labels/{variant}/{s}/labels.npz" for s in seqs],
                          [results / f"{s}/split.parquet" for s in seqs], [results / f"drives/{s}" for s in seqs],
                          [results / f"{s}/poses.parquet" for s in seqs])
    out = {labels.class_name(c): {k: [] for k in SCALES} for c in labels.OBJECT_CLASSES}
    frames = 0
    for ev in evaluation_frames("semantic2d", True, data):
        frames += 1
        sem = np.full(ev.valid.shape, labels.IGNORE, np.int64)
        ins = np.zeros(ev.valid.shape, np.int64)
        sem[ev.valid], ins[ev.valid] = ev.refs["truth"]
        for c in labels.OBJECT_CLASSES:
            for i in np.unique(ins[sem == c]):
                if i <= 0:
                    continue
                mask = (sem == c) & (ins == i)
                for k in SCALES:
                    out[labels.class_name(c)][k].append(smooth_ceiling(mask, k))
    return {"frames": frames, "classes": out}


def main(results: list[str] | None = None) -> None:
    folder = Path(results[0]) if results else REPO / "results"
    config = run_config(folder)
    if config is None:
        print(f"ceiling: no run at {folder} (run the workflow first)")
        return
    m = measure(folder, config)
    print(f"mask-resolution ceiling on {m['frames']} evaluated test frames of {folder} (truth instances):")
    for name, per in m["classes"].items():
        cells = ", ".join(f"column_scale {k}: mean {np.mean(v):.2f}, {100 * np.mean(np.array(v) > 0.5):.0f} % > 0.5"
                          for k, v in per.items() if v)
        print(f"  {name}: {len(per[1])} instances; {cells}")


if __name__ == "__main__":
    main(sys.argv[1:])
