"""Evaluate one learning-curve model on the evaluated test frames."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import evaluate_job

logs.to_file(snakemake.log[0])
i, w = snakemake.input, snakemake.wildcards
evaluate_job(w.task, w.variant, snakemake.params.training, snakemake.params.panoptic_min_points, i.models, i.inputs,
             i.labels, i.splits, i.drives, i.poses, snakemake.output.metrics, snakemake.output.predictions)
