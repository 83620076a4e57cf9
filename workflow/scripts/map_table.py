"""The map-quality table: per sequence and pooled, per class, in the local and global frame."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.mapping.quality import quality_table
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
table = quality_table(artifacts.load_tables(artifacts.MAP_COUNTS, snakemake.input.counts),
                      artifacts.load_tables(artifacts.MAP_ERRORS, snakemake.input.errors))
save_table(table, snakemake.output.csv, snakemake.output.md, digits=3)
