"""Render the map into the camera images and score it against the detector's single-shot masks."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, figures, logs, plotting
from xdmap.drive import RawDrive
from xdmap.mapping.reproject import ReprojectionParams, matched_elements, reprojection_scores
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive = RawDrive.open(snakemake.input.drive)
table = artifacts.MAP.load(snakemake.input.map, sequence=seq)
detections = artifacts.DETECTIONS.load(snakemake.input.detections, sequence=seq)
track = load_poses(snakemake.input.poses, sequence=seq).track
params = ReprojectionParams.from_config(snakemake.params.evaluation)
scores = reprojection_scores(drive, table, detections, track,
                             matched_elements(artifacts.MAP_ERRORS.load(snakemake.input.errors, sequence=seq)), params)
plotting.save(figures.reprojection(drive, table, detections, track, scores, params.max_range_m), snakemake.output.figure)
artifacts.REPROJECTION.save(snakemake.output.scores, scores, sequence=drive.meta.sequence)
