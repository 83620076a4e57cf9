"""Render one variant's pseudo labels (range images and points) for one sequence."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import io, logs
from xdmap.detect.base import load_detections
from xdmap.drive import RawDrive
from xdmap.poses.estimate import load_poses
from xdmap.render.sequence import RenderParams, render_sequence
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
_, track = load_poses(snakemake.input.poses)
arrays = render_sequence(RawDrive.open(snakemake.input.drive), Variant.parse(snakemake.wildcards.variant),
                         pd.read_parquet(snakemake.input.map), load_detections(snakemake.input.detections), track,
                         pd.read_parquet(snakemake.input.split), RenderParams.from_config(snakemake.params.labels))
io.save_npz(snakemake.output[0], **arrays)
