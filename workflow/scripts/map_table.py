"""The map-quality table: per sequence and pooled, per class, in the local and global frame."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import logs, tables
from xdmap.mapping.quality import quality_table

logs.to_file(snakemake.log[0])
counts = pd.concat([pd.read_parquet(p) for p in snakemake.input.counts], ignore_index=True)
errors = pd.concat([pd.read_parquet(p) for p in snakemake.input.errors], ignore_index=True)
tables.write(quality_table(counts, errors), snakemake.output.csv, snakemake.output.md, digits=3)
