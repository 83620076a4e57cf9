"""Estimate the ego pose of every frame: LiDAR odometry fused with GNSS (never reads truth)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.poses.estimate import PoseParams, estimate_poses

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
table = estimate_poses(drive, PoseParams.from_config(snakemake.params.poses))
artifacts.POSES.save(snakemake.output[0], table, sequence=drive.meta.sequence)
