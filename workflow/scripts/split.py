"""Assign every frame of one sequence to train, test or buffer from its position and the test areas."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs, split
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
poses = load_poses(snakemake.input.poses, sequence=snakemake.wildcards.seq)
table = split.split_sequence(poses.sequence, snakemake.params.city, poses.table,
                             split.areas_from_config(snakemake.params.test_areas), snakemake.params.buffer_m,
                             snakemake.params.eval_every)
artifacts.SPLIT.save(snakemake.output[0], table, sequence=poses.sequence)
