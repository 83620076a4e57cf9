"""Train the seed-0 model of a task and variant at one learning-curve budget."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.studies.learning_curves import train_point

logs.to_file(snakemake.log[0])
w = snakemake.wildcards
train_point(w.task, w.variant, w.budget, snakemake.params.training, snakemake.params.seed, dict(snakemake.input.items()),
            dict(snakemake.output.items()))
