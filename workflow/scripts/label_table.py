"""The label-quality table: every variant per sequence and pooled, against the truth."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.render.quality import quality_table

logs.to_file(snakemake.log[0])
records = [artifacts.load_label_quality(path) for path in snakemake.input.quality]
artifacts.save_table(quality_table(records), snakemake.output.csv, snakemake.output.md, digits=1)
