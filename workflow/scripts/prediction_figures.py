"""Prediction figures: range image, pseudo labels, predictions and truth; a bird's-eye view in 3D."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.learn.jobs import prediction_figures_job

logs.to_file(snakemake.log[0])
i, shown = snakemake.input, snakemake.params.shown
prediction_figures_job(shown, i.predictions_2d, i.get("predictions_3d", [None])[0], i.inputs,
                       i.labels, i.splits, i.drives, i.poses, dict(snakemake.output.items()))
