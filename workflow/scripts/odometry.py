"""LiDAR odometry of one chunk of a sequence (scatter: results/{seq}/odometry/{i}-of-{n}.parquet)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.parallel import parse_scatter_item
from xdmap.poses.estimate import PoseParams, odometry_chunk

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
chunk, chunks = parse_scatter_item(snakemake.wildcards.scatteritem)
table = odometry_chunk(drive, PoseParams.from_config(snakemake.params.poses), chunk, chunks,
                       snakemake.params.poses["chunk_overlap_frames"])
artifacts.ODOMETRY_STEPS.save(snakemake.output[0], table, sequence=drive.meta.sequence,
                              chunk=snakemake.wildcards.scatteritem)
