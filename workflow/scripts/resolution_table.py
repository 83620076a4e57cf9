"""The resolution study's tables (one row per resolution; by distance) and figure."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.studies.resolution_table import default_training, load_summaries, save_study, study_tables

logs.to_file(snakemake.log[0])
p = snakemake.params
runs = default_training(p.training, artifacts.load_tables(artifacts.SPLIT, snakemake.input.splits))
table, by_distance = study_tables(load_summaries(snakemake.input.summaries, p.variant, p.sequence), p.order,
                                  p.baseline, runs)
save_study(table, by_distance, p.order, dict(snakemake.output.items()))
