"""Reprojection IoU of the map against the detector's masks, per sequence and pooled."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import logs, tables
from xdmap.mapping.reproject import reprojection_table

logs.to_file(snakemake.log[0])
scores = pd.concat([pd.read_parquet(p) for p in snakemake.input.scores], ignore_index=True)
tables.write(reprojection_table(scores), snakemake.output.csv, snakemake.output.md, digits=3)
