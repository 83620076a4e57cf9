"""Pose quality of one sequence against the synthetic drive's truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.poses.quality import sequence_quality
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive = RawDrive.open(snakemake.input.drive)
quality = sequence_quality(drive, load_poses(snakemake.input.poses, sequence=seq).table)
artifacts.POSE_QUALITY.save(snakemake.output[0], quality, sequence=drive.meta.sequence)
