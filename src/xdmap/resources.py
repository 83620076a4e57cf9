"""What each rule's job needs (``mem_mb``, ``runtime`` in minutes), from measured jobs, so that a
cluster scheduler can pack them.

``resources.csv`` (package data) holds measured jobs: per job its rule, the config it ran, its
size and the peak RSS (MB) and wall time (s) of its Snakemake benchmark file. It is written
from a finished run by ``python -m xdmap.resources measure RESULTS_DIR``; the file says which
runs it holds.

A job's size is the work its rule's cost grows with (:data:`SIZES`): frames of its sequence
times LiDAR points per scan (rows x columns) or camera pixels, or one scan's worth for stages
that hold one frame at a time, or the sum over all sequences for the steps that take every
sequence. A rule's need at a config is the least-squares line (non-negative intercept and
slope) through its measured jobs, raised until it covers the most costly of them (jobs of
one size differ: a baseline renders faster than XD-MAP), at that config's size, times
:data:`HEADROOM`; memory is
rounded up to 256 MB, time to whole minutes with a floor of :data:`MIN_RUNTIME_MIN`. A
sequence's frames come from its config (route length on the grid / speed x frame rate, with
the measured :data:`ROUTE_FACTOR`), since the jobs are planned before the drive exists.
"""

from __future__ import annotations

import argparse
import math
import sys
from functools import lru_cache
from importlib import resources as package
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import nnls

HEADROOM = 1.5
MIN_RUNTIME_MIN = 5
MEM_STEP_MB = 256
ROUTE_FACTOR = 1.07  # frames / (grid route length / speed x rate): 1.04-1.11 on the default's six drives
CSV = "resources.csv"
COLUMNS = ["rule", "config", "job", "frames", "all_frames", "points", "pixels", "max_rss_mb", "s"]

# rule -> (memory size, time size); the sizes: see :func:`size`. The label, input, training and
# evaluation stages stream their frames (labels.npz and inputs.npz are read and written a frame
# at a time): their memory is one scan's, whatever the sequence's length.
SIZES = {
    "effective_config": ("one", "one"),
    "build_city": ("one", "one"),
    "simulate_frames": ("scan", "frames_scan"),
    "simulate_drive": ("scan", "frames_scan"),
    "import_kitti360": ("scan", "frames_scan"),
    "check_drive": ("scan", "frames_scan"),
    "plot_city": ("one", "one"),
    "detect": ("pixels", "frames_pixels"),
    "odometry": ("points", "frames_points"),
    "estimate_poses": ("frames", "frames"),
    "pose_quality": ("frames", "frames"),
    "pose_table": ("one", "one"),
    "split": ("frames", "frames"),
    "split_check": ("all_frames", "all_frames"),
    "fit_map": ("frames_points", "frames_scan"),
    "fit_city_map": ("frames_points", "frames_scan"),  # of all the sequences (a city map's job has no seq)
    "sequence_map": ("one", "one"),
    "map_quality": ("frames", "frames"),
    "map_table": ("one", "one"),
    "look_alike_roc": ("frames", "all_frames"),  # every simulated sequence's detections against the truth
    "table1": ("one", "one"),
    "reproject": ("pixels", "frames_pixels"),
    "reprojection_table": ("one", "one"),
    "render_labels": ("points", "frames_points"),
    "render_labels_part": ("points", "frames_points"),
    "join_labels": ("points", "frames_points"),
    "label_quality": ("points", "frames_points"),
    "label_table": ("one", "one"),
    "label_breakdown": ("points", "frames_points"),
    "label_breakdown_table": ("one", "one"),
    "label_figures": ("points", "points"),
    "export_labels": ("points", "frames_points"),
    "network_inputs": ("points", "frames_points"),
    "train": ("points", "all_frames_points"),
    "evaluate": ("points", "all_frames_points"),
    "model_tables": ("one", "one"),
    "prediction_figures": ("points", "points"),
    "frame_browser": ("points", "frames_points"),
}


def frames_of(config: dict, seq: str) -> float:
    """Frames a sequence's drive will have: a simulated one's from its route on the grid, speed and
    the frame rate; an imported one's are the scans of its range in the download."""
    spec = config["sequences"][seq]
    if spec.get("source", "simulated") == "kitti360":
        k = spec["kitti360"]
        return float(kitti360_scans(k["root"], k["drive"], k.get("first"), k.get("last")))
    block = config["cities"][spec["city"]]["grid"]["block_m"]
    route = np.asarray(spec["route"], dtype=np.float64)
    length = float(np.abs(np.diff(route, axis=0)).sum()) * block
    return ROUTE_FACTOR * length / spec["speed_mps"] * config["sensors"]["frame_rate_hz"]


@lru_cache(maxsize=None)
def kitti360_scans(root: str, drive: str, first: int | None, last: int | None) -> int:
    """Scans of a KITTI-360 download within [first, last], as the import lists them
    (xdmap.drive.kitti360.layout.candidate_frames); 0 where there are none yet (the import then names
    what is missing)."""
    from xdmap.drive.kitti360.layout import Kitti360Error, Layout, candidate_frames, frame_range

    try:
        return len(candidate_frames(Layout(Path(root), drive), frame_range(first, last)))
    except Kitti360Error:
        return 0


KITTI360_SENSOR = (64, 1408 * 376)
"""The HDL-64E's beams and the pixels of the rectified camera 00 (perspective.txt S_rect_00)."""


def sensor_sizes(config: dict, seq: str | None = None) -> tuple[int, int]:
    """(LiDAR points per scan, camera pixels) of a sequence (an imported one's are KITTI-360's, at
    its columns), or the largest of every sequence's where ``seq`` is None."""
    if seq is None:
        sizes = [sensor_sizes(config, s) for s in config["sequences"]]
        return max(p for p, _ in sizes), max(x for _, x in sizes)
    spec = config["sequences"][seq]
    if spec.get("source", "simulated") == "kitti360":
        return KITTI360_SENSOR[0] * spec["kitti360"]["columns"], KITTI360_SENSOR[1]
    lidar, camera = config["sensors"]["lidar"], config["sensors"]["camera"]
    rows = len(lidar["elevations_deg"]) if lidar["elevations_deg"] is not None else lidar["rows"]
    return rows * lidar["columns"], camera["width"] * camera["height"]


def size(kind: str, frames: float, points: float, pixels: float, all_frames: float) -> float:
    """A job's size in one of the units of :data:`SIZES` (points and pixels in millions)."""
    points, pixels = points / 1e6, pixels / 1e6
    return {"one": 0.0, "frames": frames, "points": points, "pixels": pixels, "scan": points + pixels,
            "frames_points": frames * points, "frames_pixels": frames * pixels,
            "frames_scan": frames * (points + pixels), "all_frames": all_frames,
            "all_frames_points": all_frames * points}[kind]


@lru_cache(maxsize=1)
def measured() -> pd.DataFrame:
    """The measured jobs of the package's resources.csv."""
    with package.files("xdmap").joinpath(CSV).open() as f:
        table = pd.read_csv(f, comment="#")
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"xdmap/{CSV}: columns {missing} missing (expected {COLUMNS})")
    return table


def _job_sizes(table: pd.DataFrame, kind: str) -> np.ndarray:
    return np.array([size(kind, f, p, x, a) for f, p, x, a in
                     zip(table["frames"], table["points"], table["pixels"], table["all_frames"])])


@lru_cache(maxsize=None)
def line(rule: str, what: str) -> tuple[float, float]:
    """(intercept, slope) of the line over a rule's measured ``what`` (max_rss_mb or s) against its size."""
    if rule not in SIZES:
        raise KeyError(f"resources: no size of rule '{rule}' (expected one of {sorted(SIZES)})")
    jobs = measured()[measured()["rule"] == LINE_OF.get(rule, rule)]
    if jobs.empty:
        raise KeyError(f"xdmap/{CSV}: no measured job of rule '{rule}' (run python -m xdmap.resources measure)")
    x = _job_sizes(jobs, SIZES[rule][0 if what == "max_rss_mb" else 1])
    y = jobs[what].to_numpy(np.float64)
    if np.ptp(x) == 0:
        return float(y.max()), 0.0
    (a, b), _ = nnls(np.c_[np.ones_like(x), x], y)
    # jobs of one size differ (a baseline renders faster than XD-MAP): raise the line to the top one
    return float(a + max(0.0, float(np.max(y - (a + b * x))))), float(b)


CHUNKED = {"odometry": "poses", "simulate_frames": "simulation", "render_labels_part": "labels"}
"""Rules whose job does one chunk of its sequence: the config section whose ``chunks`` splits it."""
LINE_OF = {"render_labels_part": "render_labels", "fit_city_map": "fit_map", "sequence_map": "table1"}
"""Rules whose jobs do another rule's work on a part of its frames: that rule's measured line, at the
part's size (its jobs, which rendered whole sequences, bound a part of one); a city's map is the
per-sequence fit's work over all the frames of the city's sequences; a sequence's view of it reads
and writes one map, as table1 reads the maps."""


def chunk_frames(config: dict, frames: float, rule: str = "odometry") -> float:
    """Frames one chunk of a rule's sequence holds: a simulated part its even share; an odometry
    chunk its share of the steps and the warm-up before it. A run's config from before chunking
    has no chunks: it did the work in one piece."""
    chunks = config.get(CHUNKED[rule], {}).get("chunks", 1)
    if chunks == 1:
        return frames
    return frames / chunks + (config["poses"]["chunk_overlap_frames"] if rule == "odometry" else 0)


def _sizes(config: dict, rule: str, seq: str | None) -> tuple[float, float]:
    points, pixels = sensor_sizes(config, seq)
    all_frames = sum(frames_of(config, s) for s in config["sequences"])
    frames = frames_of(config, seq) if seq is not None else all_frames
    if rule in CHUNKED:
        frames = chunk_frames(config, frames, rule)
    return tuple(size(kind, frames, points, pixels, all_frames) for kind in SIZES[rule])


# rules whose jobs work in processes of their own: where the config sets how many, and the
# memory of one (MB; a fitting process of the default seq1 peaked at 178 MB, its share of a
# larger map's elements comes on top). Snakemake's benchmarks, and SLURM, count a job's
# processes together.
WORKERS = {"fit_map": (("mapping", "threads"), 256), "fit_city_map": (("mapping", "threads"), 256)}


def workers_mb(rule: str, config: dict) -> float:
    """What a job's worker processes add to its memory (0 where it works in one process)."""
    if rule not in WORKERS:
        return 0.0
    (section, key), mb = WORKERS[rule]
    n = config[section][key]
    return float(n * mb) if n > 1 else 0.0


def mem_mb(rule: str, config: dict, seq: str | None = None) -> int:
    a, b = line(rule, "max_rss_mb")
    need = HEADROOM * (a + b * _sizes(config, rule, seq)[0]) + workers_mb(rule, config)
    return int(math.ceil(need / MEM_STEP_MB) * MEM_STEP_MB)


def runtime_min(rule: str, config: dict, seq: str | None = None) -> int:
    a, b = line(rule, "s")
    return max(MIN_RUNTIME_MIN, int(math.ceil(HEADROOM * (a + b * _sizes(config, rule, seq)[1]) / 60.0)))


# ------------------------------------------------------------------------------- measuring a run


def measure_run(results: str | Path, label: str) -> pd.DataFrame:
    """The measured jobs of a finished run: every benchmark file under RESULTS/benchmarks of a
    rule in :data:`SIZES`, with its sequence's frames (drive_summary.json), those of all
    sequences, and the run's sensors (RESULTS/config.yaml); a job without a sequence counts the
    frames of all of them."""
    import yaml

    from xdmap import artifacts

    results = Path(results)
    config = yaml.safe_load((results / "config.yaml").read_text())
    frames = {s: artifacts.DRIVE_SUMMARY.load(results / s / "drive_summary.json", sequence=s)["n_frames"]
              for s in config["sequences"]}
    rows = []
    for path in sorted((results / "benchmarks").rglob("*.tsv")):
        parts = path.relative_to(results / "benchmarks").with_suffix("").parts
        if parts[0] not in SIZES:
            continue
        seq = next((p for p in parts[1:] if p in frames), None)
        bench = pd.read_csv(path, sep="\t")
        n = frames[seq] if seq else sum(frames.values())
        points, pixels = sensor_sizes(config, seq)
        rows.append({"rule": parts[0], "config": label, "job": "/".join(parts[1:]) or parts[0],
                     "frames": chunk_frames(config, n, parts[0]) if parts[0] in CHUNKED else n,
                     "all_frames": sum(frames.values()),
                     "points": points, "pixels": pixels,
                     "max_rss_mb": float(bench["max_rss"].max()), "s": float(bench["s"].max())})
    return pd.DataFrame(rows, columns=COLUMNS)


STAGES = {
    "simulation": ("effective_config", "build_city", "simulate_frames", "simulate_drive", "import_kitti360",
                   "check_drive", "plot_city"),
    "detection": ("detect",),
    "poses": ("odometry", "estimate_poses", "pose_quality", "pose_table"),
    "split": ("split", "split_check"),
    "maps": ("fit_map", "fit_city_map", "sequence_map", "map_quality", "map_table", "look_alike_roc", "table1",
             "reproject", "reprojection_table"),
    "labels": ("render_labels", "render_labels_part", "join_labels", "label_quality", "label_table", "label_breakdown",
               "label_breakdown_table", "label_figures", "export_labels", "network_inputs"),
    "training": ("train",),
    "evaluation": ("evaluate", "model_tables", "prediction_figures"),
    "browser": ("frame_browser",),
}
"""The stages of a run in pipeline order, each with its rules (every rule of :data:`SIZES`); the
studies' rules count as one stage of their own."""
STAGE_OF = {rule: stage for stage, rules in STAGES.items() for rule in rules}
OTHER_STAGE = "studies"
STAGE_ORDER = (*STAGES, OTHER_STAGE)
"""Every stage a job can count in, in pipeline order: :data:`STAGES`, then the studies'."""


def stage_of(rule: str) -> str:
    """The stage a rule's jobs count in: its own, or the studies' for a rule of no stage."""
    return STAGE_OF.get(rule, OTHER_STAGE)


def summary(results: str | Path) -> pd.DataFrame:
    """Per stage of a run (:data:`STAGES`, then ``studies``), from every benchmark file under
    RESULTS/benchmarks: its jobs, their CPU time and wall time summed (minutes), the stage's span
    from its first job's start to its last job's end (a job ends when its benchmark file is
    written and starts its wall time before), and the largest peak RSS (MB); then a row
    ``total`` whose span is the run's. A stage's span includes the other stages beside it. The
    CPU minutes are a lower bound: Snakemake samples a job's CPU every 30 s after its first 15 s,
    so up to a job's last 30 s go uncounted."""
    rows = []
    for path in sorted((Path(results) / "benchmarks").rglob("*.tsv")):
        rule = path.relative_to(Path(results) / "benchmarks").parts[0].removesuffix(".tsv")
        bench = pd.read_csv(path, sep="\t")
        if bench.empty or not {"s", "cpu_time", "max_rss"} <= set(bench.columns):
            raise ValueError(f"{path}: field 'columns': expected a Snakemake benchmark row with s, cpu_time and "
                             f"max_rss, found {list(bench.columns)}")
        end = path.stat().st_mtime
        last = bench.iloc[-1]
        rows.append({"stage": stage_of(rule), "s": float(last["s"]), "cpu": float(last["cpu_time"]),
                     "rss": float(last["max_rss"]), "start": end - float(last["s"]), "end": end})
    if not rows:
        raise ValueError(f"{results}: no benchmark file under benchmarks/ (expected a run's results folder)")
    jobs = pd.DataFrame(rows)
    order = [s for s in STAGE_ORDER if s in set(jobs["stage"])]

    def line(name: str, part: pd.DataFrame) -> dict:
        return {"stage": name, "jobs": len(part), "cpu_min": part["cpu"].sum() / 60.0,
                "job_min": part["s"].sum() / 60.0, "span_min": (part["end"].max() - part["start"].min()) / 60.0,
                "peak_mb": part["rss"].max()}

    table = [line(stage, jobs[jobs["stage"] == stage]) for stage in order] + [line("total", jobs)]
    return pd.DataFrame(table)


def plan(config: dict) -> pd.DataFrame:
    """Per rule, the largest mem_mb and runtime any of its jobs gets under ``config``."""
    rows = []
    for rule, (kind, _) in SIZES.items():
        seqs = list(config["sequences"]) if kind not in ("one", "all_frames", "all_frames_points") else [None]
        rows.append({"rule": rule, "mem_mb": max(mem_mb(rule, config, s) for s in seqs),
                     "runtime_min": max(runtime_min(rule, config, s) for s in seqs)})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    """``python -m xdmap.resources measure RESULTS LABEL`` prints a run's measured jobs as CSV rows;
    ``python -m xdmap.resources plan CONFIG`` prints what each rule gets under a config;
    ``python -m xdmap.resources summary RESULTS`` prints a run's time per stage."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    m = sub.add_parser("measure")
    m.add_argument("results", type=Path)
    m.add_argument("label")
    p = sub.add_parser("plan")
    p.add_argument("config", type=Path)
    t = sub.add_parser("summary")
    t.add_argument("results", type=Path)
    args = parser.parse_args(argv)
    if args.command == "measure":
        print(measure_run(args.results, args.label).to_csv(index=False, header=False, float_format="%.3f"), end="")
    elif args.command == "summary":
        try:
            table = summary(args.results)
        except ValueError as err:  # no run there, or a file that is no benchmark: one line, not a traceback
            print(f"resources summary: {err}", file=sys.stderr)
            return 2
        print(table.to_string(index=False, float_format=lambda x: f"{x:.1f}"))
    else:
        from xdmap.config import load_config
        print(plan(load_config(args.config)).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
