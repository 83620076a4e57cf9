"""The paper's Tables 2 and 3 beside its published values, and the claims with their verdicts."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import tables_job

logs.to_file(snakemake.log[0])
tables_job(snakemake.input.metrics, snakemake.params.training, dict(snakemake.output.items()))
