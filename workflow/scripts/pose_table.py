"""Collect the per-sequence pose quality into one table (CSV and Markdown)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.poses.quality import quality_table
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
records = artifacts.load_records(artifacts.POSE_QUALITY, snakemake.input.quality)
save_table(quality_table(records), snakemake.output.csv, snakemake.output.md, digits=4)
