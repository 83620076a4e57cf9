"""Fit the semantic parametric map of one sequence: one primitive per object, plus a PLY mesh."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import io, logs
from xdmap.detect.base import load_detections
from xdmap.drive import RawDrive
from xdmap.mapping.build import MapParams, build_map
from xdmap.mapping.export import save_ply
from xdmap.poses.estimate import load_poses

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
_, track = load_poses(snakemake.input.poses)
table, rejected = build_map(drive, load_detections(snakemake.input.detections), track,
                            MapParams.from_config(snakemake.params.mapping))
io.save_parquet(snakemake.output.rejected, rejected)
save_ply(snakemake.output.ply, table)
io.save_parquet(snakemake.output.map, table)
