"""The paper's Table 1 (dataset statistics) from our data."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.mapping.quality import table1
from xdmap.tables import save_table, save_table_tex

logs.to_file(snakemake.log[0])
table = table1(artifacts.load_tables(artifacts.POSES, snakemake.input.poses),
               artifacts.load_tables(artifacts.SPLIT, snakemake.input.splits),
               artifacts.load_tables(artifacts.MAP, snakemake.input.maps))
save_table(table, snakemake.output.csv, snakemake.output.md, digits=2)
save_table_tex(table, snakemake.output.tex, digits=2,
                         caption="Sequences: length, training and evaluated frames, map elements per class")
