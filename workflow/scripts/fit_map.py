"""Fit the semantic parametric map of one sequence: one primitive per object, plus a PLY mesh."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.mapping.build import MapParams, build_map
from xdmap.mapping.empty import refuse_empty
from xdmap.mapping.export import save_ply
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive = RawDrive.open(snakemake.input.drive)
params = MapParams.from_config(snakemake.params.mapping)
table, rejected = build_map(drive, artifacts.DETECTIONS.load(snakemake.input.detections, sequence=seq),
                            load_poses(snakemake.input.poses, sequence=seq).track, params, snakemake.threads)
refuse_empty(table, f"map of {seq}", params.allow_empty)
artifacts.REJECTED.save(snakemake.output.rejected, rejected, sequence=drive.meta.sequence)
save_ply(snakemake.output.ply, table)
artifacts.MAP.save(snakemake.output.map, table, sequence=drive.meta.sequence)
