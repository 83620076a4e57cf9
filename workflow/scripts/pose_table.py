"""Collect the per-sequence pose quality into one table (CSV and Markdown)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import json

from xdmap import logs, tables
from xdmap.poses.quality import quality_table

logs.to_file(snakemake.log[0])
records = [json.loads(open(path).read()) for path in snakemake.input.quality]
tables.write(quality_table(records), snakemake.output.csv, snakemake.output.md, digits=4)
