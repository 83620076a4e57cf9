"""The learning-curve study's table, ordering table and figure."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.studies.learning_curves import table_job

logs.to_file(snakemake.log[0])
table_job(list(snakemake.input.metrics), list(snakemake.input.configs), tuple(snakemake.params.order),
          dict(snakemake.output.items()))
