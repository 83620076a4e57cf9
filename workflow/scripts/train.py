"""Train one model of a task on a variant's pseudo labels (one seed)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import train_job

logs.to_file(snakemake.log[0])
i, w = snakemake.input, snakemake.wildcards
train_job(w.task, w.variant, int(w.seed), training=snakemake.params.training, master_seed=snakemake.params.seed,
          inputs=i.inputs, labels=i.labels, splits=i.splits, drives=i.drives, poses=i.poses,
          out=dict(snakemake.output.items()))
