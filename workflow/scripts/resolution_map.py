"""Fit the map of the resolution study's drive at one resolution (the main run's detections and
poses), timed."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.mapping.build import MapParams
from xdmap.poses.table import load_poses
from xdmap.studies.resolution import TIMING
from xdmap.studies.resolution_run import fit_map

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive, w = RawDrive.open(snakemake.input.drive), snakemake.wildcards
table, rejected, timing = fit_map(drive, artifacts.DETECTIONS.load(snakemake.input.detections, sequence=seq),
                                  load_poses(snakemake.input.poses, sequence=seq).track,
                                  MapParams.from_config(snakemake.params.mapping))
artifacts.REJECTED.save(snakemake.output.rejected, rejected, sequence=drive.meta.sequence)
artifacts.MAP.save(snakemake.output.map, table, sequence=drive.meta.sequence)
TIMING.save(snakemake.output.timing, timing, lidar=w.lidar, sequence=w.seq, step="map_fit")
