"""Score one sequence's map against the synthetic truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.mapping.quality import QualityParams, map_quality
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive = RawDrive.open(snakemake.input.drive)
counts, errors = map_quality(drive, artifacts.MAP.load(snakemake.input.map, sequence=seq),
                             artifacts.DETECTIONS.load(snakemake.input.detections, sequence=seq),
                             load_poses(snakemake.input.poses, sequence=seq).table,
                             QualityParams.from_config(snakemake.params.evaluation))
artifacts.MAP_ERRORS.save(snakemake.output.errors, errors, sequence=drive.meta.sequence)
artifacts.MAP_COUNTS.save(snakemake.output.counts, counts, sequence=drive.meta.sequence)
