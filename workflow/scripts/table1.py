"""The paper's Table 1 (dataset statistics) from our data."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import logs, tables
from xdmap.mapping.quality import table1
from xdmap.poses.estimate import load_poses

logs.to_file(snakemake.log[0])
seqs = snakemake.params.sequences
table = table1({s: load_poses(p)[0] for s, p in zip(seqs, snakemake.input.poses)},
               pd.read_parquet(snakemake.input.split),
               {s: pd.read_parquet(p) for s, p in zip(seqs, snakemake.input.maps)})
tables.write(table, snakemake.output.csv, snakemake.output.md, digits=2)
tables.write_tex(table, snakemake.output.tex, digits=2,
                 caption="Sequences: length, training and evaluated frames, map elements per class")
