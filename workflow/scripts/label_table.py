"""The label-quality table: every variant per sequence and pooled, against the truth."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.render.quality import quality_table
from xdmap.render.quality import load_label_quality
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
records = [load_label_quality(path) for path in snakemake.input.quality]
save_table(quality_table(records), snakemake.output.csv, snakemake.output.md, digits=1)
