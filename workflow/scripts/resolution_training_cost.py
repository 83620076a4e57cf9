"""Time a few optimiser steps of one task's model on the study's labels at one resolution."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.poses.table import load_poses
from xdmap.render.labelset import load_labels
from xdmap.studies.resolution import TRAINING_COST
from xdmap.studies.resolution_run import training_cost

logs.to_file(snakemake.log[0])
i, w, p = snakemake.input, snakemake.wildcards, snakemake.params
cost = training_cost(w.task, RawDrive.open(i.drive), load_labels(i.labels, variant=w.variant, sequence=w.seq),
                     artifacts.SPLIT.load(i.split, sequence=w.seq), load_poses(i.poses, sequence=w.seq).track,
                     p.training,
                     p.steps, p.seed)
TRAINING_COST.save(snakemake.output[0], cost, lidar=w.lidar, task=w.task, variant=w.variant, sequence=w.seq)
