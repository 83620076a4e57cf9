"""The label-quality table: every variant per sequence and pooled, against the truth."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import json

import pandas as pd

from xdmap import logs, tables
from xdmap.render.sequence import quality_from_json, quality_row

logs.to_file(snakemake.log[0])
paths = iter(snakemake.input.quality)  # expand() order: variant outer, sequence inner
rows = []
for variant in snakemake.params.variants:
    records = []
    for seq in snakemake.params.sequences:
        record = json.loads(open(next(paths)).read())
        records.append(record)
        rows.append(quality_row(variant, seq, quality_from_json([record])))
    rows.append(quality_row(variant, "all", quality_from_json(records)))
tables.write(pd.DataFrame(rows), snakemake.output.csv, snakemake.output.md, digits=1)
