"""Assign every frame to train, test or buffer from the test areas, check it, draw it."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import figures, io, logs, split
from xdmap.poses.estimate import load_poses

logs.to_file(snakemake.log[0])
cfg = snakemake.params.split
areas = split.areas_from_config(cfg)
poses = {seq: (snakemake.params.cities[seq], load_poses(path)[0])
         for seq, path in zip(snakemake.params.sequences, snakemake.input.poses)}
table = split.split_frames(poses, areas, cfg["buffer_m"], cfg["eval_every"])
split.log_counts(table, split.check_split(table, cfg["buffer_m"]))
figures.split_map(table, areas, cfg["buffer_m"], snakemake.output.figure)
io.save_parquet(snakemake.output.split, table)
