"""Evaluate one learning-curve model on the evaluated test frames."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import evaluate_job

logs.to_file(snakemake.log[0])
i, w = snakemake.input, snakemake.wildcards
evaluate_job(w.task, w.variant, training=snakemake.params.training,
             panoptic_min_points=snakemake.params.panoptic_min_points, models=i.models, inputs=i.inputs,
             reference_labels=i.labels, splits=i.splits, drives=i.drives, poses=i.poses,
             metrics_out=snakemake.output.metrics, predictions_out=snakemake.output.predictions)
