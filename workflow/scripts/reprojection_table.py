"""Reprojection IoU of the map against the detector's masks, per sequence and pooled."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.mapping.reproject import reprojection_table
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
table = reprojection_table(artifacts.load_tables(artifacts.REPROJECTION, snakemake.input.scores))
save_table(table, snakemake.output.csv, snakemake.output.md, digits=3)
