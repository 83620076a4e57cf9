"""Train one model of a task on a variant's pseudo labels (one seed)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import train_job

logs.to_file(snakemake.log[0])
i, w = snakemake.input, snakemake.wildcards
train_job(w.task, w.variant, int(w.seed), snakemake.params.training, snakemake.params.seed, i.inputs, i.labels,
          i.splits, i.drives, i.poses, dict(snakemake.output.items()))
