"""Score one sequence's map against the synthetic truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import io, logs
from xdmap.detect.base import load_detections
from xdmap.drive import RawDrive
from xdmap.mapping.quality import QualityParams, map_quality
from xdmap.poses.estimate import load_poses

logs.to_file(snakemake.log[0])
cfg = snakemake.params.evaluation
counts, errors = map_quality(RawDrive.open(snakemake.input.drive), pd.read_parquet(snakemake.input.map),
                             load_detections(snakemake.input.detections), load_poses(snakemake.input.poses)[0],
                             QualityParams(cfg["match_m"], cfg["max_route_m"], cfg["min_detections"]))
io.save_parquet(snakemake.output.errors, errors.assign(sequence=snakemake.wildcards.seq))
io.save_parquet(snakemake.output.counts, counts.assign(sequence=snakemake.wildcards.seq))
