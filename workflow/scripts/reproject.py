"""Render the map into the camera images and score it against the detector's single-shot masks."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import figures, io, logs
from xdmap.detect.base import load_detections
from xdmap.drive import RawDrive
from xdmap.mapping.reproject import ReprojectionParams, reprojection_scores
from xdmap.poses.estimate import load_poses

logs.to_file(snakemake.log[0])
cfg = snakemake.params.evaluation
drive = RawDrive.open(snakemake.input.drive)
table = pd.read_parquet(snakemake.input.map)
detections = load_detections(snakemake.input.detections)
_, track = load_poses(snakemake.input.poses)
errors = pd.read_parquet(snakemake.input.errors)
local = errors[errors["frame"] == "local"]
element_of = dict(zip(local["truth_instance"].astype(int), local["element"].astype(int)))
params = ReprojectionParams(cfg["reprojection_range_m"], 10, cfg["reprojection_every"])
scores = reprojection_scores(drive, table, detections, track, element_of, params)
figures.reprojection(drive, table, detections, track, scores, params.max_range_m, snakemake.output.figure)
io.save_parquet(snakemake.output.scores, scores.assign(sequence=snakemake.wildcards.seq))
