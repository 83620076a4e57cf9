"""The LiDAR resolution study (target ``resolution_study``, rules in workflow/rules/studies.smk):
its parameters, their checks against the rest of the config, and its result records.

One sequence (``studies.resolution.sequence``) is driven again at every LiDAR resolution of
``studies.resolution.lidars``; everything else is the main run's: the camera (so the images are
the same), the detections (they depend only on the camera), the estimated poses and the split.
Per resolution (:mod:`xdmap.studies.resolution_run`):

1. simulate the drive, timing it per frame, and the LiDAR scan alone on every
   ``scan_timing_every``-th frame;
2. build the map from those scans with the main detections and poses (timed), and score it;
3. render the variant's labels (timed per frame), score them, and break them down by distance;
4. time ``train_steps`` optimiser steps of each task's model on the variant's training frames.

:mod:`xdmap.studies.resolution_table` collects each resolution into one record and the records
into the study's tables and figure. The labels' dilation and minimum area are angles
(labels.dilate_deg, labels.min_area_deg2), so they mean the same at every resolution.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass

from xdmap.artifacts import RecordArtifact
from xdmap.config import ConfigError, load_schema
from xdmap.variants import TASKS

_LIDAR_NAME = re.compile(r"(\d+)x(\d+)")

TIMING = RecordArtifact("resolution_timing", ("frames", "seconds", "cpu_seconds"), keys=("lidar", "sequence", "step"))
"""Wall time (s, time.perf_counter) and CPU time of the process (s, time.process_time, all its
threads) of one step of the study over ``frames`` frames. On a shared machine the CPU time is
what an idle one would take per thread."""

TIMED_STEPS = ("simulation", "lidar_scan", "map_fit", "rendering")
"""simulation: the whole drive (LiDAR, camera, truth, writing); lidar_scan: the LiDAR scan alone
on the sampled frames; map_fit: build_map over the drive; rendering: the variant's labels."""

TRAINING_COST = RecordArtifact(
    "resolution_training_cost",
    ("rows", "columns", "frames", "batch_size", "pixels_per_frame", "points_per_frame", "parameters",
     "step_seconds", "seconds_per_step", "seconds", "cpu_seconds", "peak_rss_mb", "threads"),
    keys=("lidar", "task", "variant", "sequence"))
"""Timed optimiser steps of one task's model at one resolution: the frames trained on, the wall
seconds of each step and their mean after the first, the wall and CPU seconds of the whole training call
(setup and steps; their ratio shows how much of the CPU the job had), and the job's peak
resident memory (MB)."""

SUMMARY = RecordArtifact("resolution_summary", ("rows", "columns", "quality", "map", "timing", "training", "distance"),
                         keys=("lidar", "variant", "sequence"))
"""Everything the study measured at one resolution (xdmap.studies.resolution_table.summarise)."""


def _lidar_bounds() -> dict[str, tuple[int, int]]:
    """The schema's bounds of sensors.lidar rows and columns."""
    lidar = load_schema()["$defs"]["sensors"]["properties"]["lidar"]["properties"]
    return {k: (lidar[k]["minimum"], lidar[k]["maximum"]) for k in ("rows", "columns")}


@dataclass(frozen=True)
class Lidar:
    """A LiDAR resolution: rows (beams) x columns (firings per turn)."""

    rows: int
    columns: int

    @property
    def name(self) -> str:
        return f"{self.rows}x{self.columns}"

    @staticmethod
    def parse(name: str, key: str = "studies.resolution.lidars") -> "Lidar":
        """From ``ROWSxCOLUMNS`` (e.g. 128x1812) within the sensor's bounds; ConfigError naming ``key``."""
        m = _LIDAR_NAME.fullmatch(name)
        if m is None:
            raise ConfigError(f"{key}: '{name}': expected ROWSxCOLUMNS, e.g. 128x1812")
        lidar = Lidar(int(m.group(1)), int(m.group(2)))
        if lidar.name != name:
            raise ConfigError(f"{key}: '{name}': expected it written as {lidar.name}")
        for axis, (low, high) in _lidar_bounds().items():
            if not low <= getattr(lidar, axis) <= high:
                raise ConfigError(f"{key}: '{name}': {axis} {getattr(lidar, axis)} outside [{low}, {high}] "
                                  f"(sensors.lidar.{axis})")
        return lidar


@dataclass(frozen=True)
class ResolutionStudy:
    """sequence: the sequence driven at every resolution; lidars: the resolutions, in config
    order; baseline: the run's own sensors.lidar (one of lidars), the reference of the cost
    multiples and of the added training time; variant: the XD-MAP variant rendered, scored and
    trained; train_steps: optimiser steps timed per model; scan_timing_every: every n-th
    frame's LiDAR scan is timed alone."""

    sequence: str
    lidars: tuple[Lidar, ...]
    baseline: Lidar
    variant: str
    train_steps: int
    scan_timing_every: int

    @property
    def names(self) -> list[str]:
        return [lidar.name for lidar in self.lidars]

    @staticmethod
    def from_config(config: dict, source: str = "config") -> "ResolutionStudy":
        """From a validated config (studies.resolution), checked against the rest of it:
        ConfigError naming the key path."""
        section, key = config["studies"]["resolution"], f"{source}: studies.resolution"
        if section["sequence"] not in config["sequences"]:
            raise ConfigError(f"{key}.sequence: unknown sequence '{section['sequence']}' "
                              f"(expected one of: {', '.join(config['sequences'])})")
        if config["sequences"][section["sequence"]]["source"] != "simulated":
            raise ConfigError(f"{key}.sequence: '{section['sequence']}' is imported (expected a simulated sequence: "
                              "the study simulates it anew at each resolution)")
        if section["variant"] not in config["labels"]["variants"]:
            raise ConfigError(f"{key}.variant: '{section['variant']}' not in labels.variants "
                              "(expected an XD-MAP variant that is rendered)")
        sensor = config["sensors"]["lidar"]
        if sensor["elevations_deg"] is not None:
            raise ConfigError(f"{key}.lidars: sensors.lidar.elevations_deg is set, so the study cannot change "
                              "the rows (expected null: beams spread evenly over the FOV)")
        lidars = tuple(Lidar.parse(name, f"{key}.lidars") for name in section["lidars"])
        baseline = Lidar(sensor["rows"], sensor["columns"])
        if baseline not in lidars:
            raise ConfigError(f"{key}.lidars: expected the run's own sensor {baseline.name} (sensors.lidar) among "
                              f"{[lidar.name for lidar in lidars]}: it is the baseline of the cost multiples")
        return ResolutionStudy(section["sequence"], lidars, baseline, section["variant"], section["train_steps"],
                               section["scan_timing_every"])

    def outputs(self) -> list[str]:
        """The files of the target ``resolution_study``."""
        return ["results/tables/resolution_study.csv", "results/tables/resolution_study.md",
                "results/tables/resolution_by_distance.csv", "results/tables/resolution_by_distance.md",
                "results/figures/resolution_study.png"]


def sensors_at(sensors: dict, lidar: Lidar) -> dict:
    """A copy of the validated ``sensors`` section with the LiDAR's rows and columns replaced;
    everything else (FOV, ranges, noise, the camera, the rig) stays."""
    out = copy.deepcopy(sensors)
    out["lidar"]["rows"], out["lidar"]["columns"] = lidar.rows, lidar.columns
    return out


def uses_epochs(training: dict) -> bool:
    """Whether a task's steps come from epochs over every sequence's training frames (then the
    study's table needs every sequence's split to count the default number of steps)."""
    return any(training[task]["epochs"] is not None for task in TASKS)


def split_inputs(config: dict) -> list[str]:
    """What the study's table reads beyond its summaries: every sequence's split where a task's
    steps come from epochs (to count the run's default steps), else nothing."""
    return [f"results/{seq}/split.parquet" for seq in config["sequences"]] if uses_epochs(config["training"]) else []
