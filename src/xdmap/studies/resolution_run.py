"""The timed steps of the resolution study at one LiDAR resolution (see xdmap.studies.resolution):
the drive, the map, the labels, and the cost of training on them. Times are wall seconds of
time.perf_counter measured inside the job; each step returns them as xdmap.studies.resolution.TIMING
records ({frames, seconds, cpu_seconds})."""

from __future__ import annotations

import dataclasses
import logging
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import seeding
from xdmap.drive import RawDrive
from xdmap.learn import data
from xdmap.learn.data import AugmentParams
from xdmap.learn.run import SequenceData, model_seed, train_model
from xdmap.learn.train import TrainParams
from xdmap.mapping.build import MapParams, build_map
from xdmap.motion import PoseTrack
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import sequence_inputs
from xdmap.render.sequence import RenderParams, render_sequence
from xdmap.sim import sensors as sim_sensors
from xdmap.sim.city import City
from xdmap.sim.drive import Rig, simulate_sequence, trigger_times
from xdmap.sim.scene import MovingCars, Scene
from xdmap.sim.trajectory import drive as drive_route
from xdmap.split import BUFFER, TRAIN
from xdmap.studies.resolution import Lidar, sensors_at
from xdmap.variants import Variant

log = logging.getLogger(__name__)


class Clock:
    """Wall time (time.perf_counter) and CPU time of the process (time.process_time) since it was made."""

    def __init__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def record(self, frames: int) -> dict:
        """{frames, seconds, cpu_seconds}: the TIMING record of ``frames`` frames up to now."""
        return {"frames": frames, "seconds": time.perf_counter() - self.wall,
                "cpu_seconds": time.process_time() - self.cpu}


def simulate(sequence: str, city: City, spec: dict, sensors: dict, lidar: Lidar, seed: int, out_dir: str | Path,
             scan_timing_every: int, nthreads: int = 1) -> dict[str, dict]:
    """Write the raw drive of ``sequence`` (its config ``spec``: route, speed_mps) with the sensors
    of the config but the LiDAR at ``lidar``; time it, then simulate the LiDAR scan of every
    ``scan_timing_every``-th frame once more alone (same scene, pose and random stream) and time
    that. Returns the TIMING records {"simulation": ..., "lidar_scan": ...}."""
    rig = Rig.from_config(sensors_at(sensors, lidar))
    route = [tuple(junction) for junction in spec["route"]]
    clock = Clock()
    simulate_sequence(sequence, city, route, spec["speed_mps"], rig, seed, out_dir, nthreads)
    trajectory = drive_route(city, route, spec["speed_mps"])
    times = trigger_times(trajectory, rig)
    simulation = clock.record(len(times))
    scene = Scene(city, MovingCars.from_city(city, exclude=set(trajectory.edges))[0])
    sampled = range(0, len(times), scan_timing_every)
    clock = Clock()
    for frame in sampled:
        sim_sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, times[frame], rig.lidar_noise,
                               seeding.rng(seed, "frame", sequence, frame), nthreads)
    scan = clock.record(len(sampled))
    log.info("%s at %s: %d frames, %.0f ms/frame (CPU %.0f); the LiDAR scan alone %.0f ms/frame (CPU %.0f) over "
             "%d frames", sequence, lidar.name, len(times), 1e3 * simulation["seconds"] / len(times),
             1e3 * simulation["cpu_seconds"] / len(times), 1e3 * scan["seconds"] / len(sampled),
             1e3 * scan["cpu_seconds"] / len(sampled), len(sampled))
    return {"simulation": simulation, "lidar_scan": scan}


def fit_map(drive: RawDrive, detections: pd.DataFrame, track: PoseTrack,
            params: MapParams) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(map, rejected candidates, {frames, seconds}) of build_map on the drive's scans."""
    clock = Clock()
    table, rejected = build_map(drive, detections, track, params)
    return table, rejected, clock.record(len(drive.frames))


def render(drive: RawDrive, variant: str, table: pd.DataFrame, detections: pd.DataFrame, track: PoseTrack,
           split: pd.DataFrame, params: RenderParams) -> tuple[SequenceLabels, dict]:
    """(the variant's labels, {frames rendered, seconds}) of render_sequence."""
    clock = Clock()
    labels = render_sequence(drive, Variant.parse(variant), table, detections, track, split, params)
    return labels, clock.record(len(labels.frames))


def timed_frames(rendered: SequenceLabels, split: pd.DataFrame, batch_size: int) -> np.ndarray:
    """[<= batch_size] int64 training frames of the labels, one in the middle of each of
    batch_size equal parts of them (fewer when there are fewer frames)."""
    frames = data.training_frames(rendered, split)
    if len(frames) == 0:
        raise data.TrainingDataError(f"labels {rendered.variant} {rendered.sequence}: no training frame to time")
    return np.unique(frames[((np.arange(batch_size) + 0.5) * len(frames) / batch_size).astype(int)])


def training_cost(task: str, drive: RawDrive, rendered: SequenceLabels, split: pd.DataFrame, track: PoseTrack,
                  training: dict, steps: int, master_seed: int) -> dict:
    """Time ``steps`` optimiser steps of the task's model (training.<task>: its model, batch size
    and optimiser) on CPU with training.threads threads, through the training code of the
    workflow (xdmap.learn.run.train_model: batches, augmentations, loss, backward, AdamW), on
    one batch's worth of the variant's training frames at the drive's resolution: the split is
    cut down to those frames (the rest become buffer) and their network inputs are computed
    here. Returns the TRAINING_COST record: seconds_per_step is the mean wall time of the steps
    after the first (which holds one-off allocations); peak_rss_mb the job's peak resident memory."""
    variant = Variant.parse(rendered.variant)
    section = training[task]
    train = dataclasses.replace(TrainParams.from_config(section), steps=steps, checkpoint_every=steps, log_every=1,
                                epochs=None)
    frames = timed_frames(rendered, split, train.batch_size)
    cut = split.assign(split=np.where(split["frame"].isin(frames), TRAIN, BUFFER))
    inputs = sequence_inputs(drive, frames.tolist(), track, variant.motion_compensation)
    clock = Clock()
    with tempfile.TemporaryDirectory() as tmp:
        trained = train_model(task, variant.motion_compensation,
                              [SequenceData(inputs, rendered, cut, drive, track)], train,
                              AugmentParams.from_config(training["augment"]), section["model"],
                              model_seed(master_seed, task, 0), Path(tmp) / "resume.pt", "cpu", training["threads"])
    whole = clock.record(len(frames))
    elapsed = np.array([h["seconds"] for h in trained.history])
    step_seconds = np.diff(elapsed, prepend=0.0)
    points = np.diff(rendered.point_offsets)[[rendered.index(int(f)) for f in frames]]
    H, W = drive.meta.lidar.shape
    return {"rows": H, "columns": W, "frames": frames.tolist(), "batch_size": train.batch_size,
            "pixels_per_frame": H * W, "points_per_frame": float(points.mean()),
            "parameters": int(sum(p.numel() for p in trained.model.net.parameters())),
            "step_seconds": step_seconds.tolist(), "seconds_per_step": float(step_seconds[1:].mean()),
            "seconds": whole["seconds"], "cpu_seconds": whole["cpu_seconds"],
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "threads": training["threads"]}
