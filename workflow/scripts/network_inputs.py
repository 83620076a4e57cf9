"""Range-image network inputs of one sequence, motion compensated or as measured."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import io, logs
from xdmap.drive import RawDrive
from xdmap.poses.estimate import load_poses
from xdmap.render.sequence import frames_to_render, sequence_inputs
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
mc = snakemake.wildcards.mc == "mc"
# every frame any variant renders: the training frames at the full rate and the evaluated ones
frames = frames_to_render(pd.read_parquet(snakemake.input.split), drive.meta.sequence,
                          Variant("xdmap", 50, drive.meta.frame_rate_hz, mc), drive.meta.frame_rate_hz)
_, track = load_poses(snakemake.input.poses)
io.save_npz(snakemake.output[0], **sequence_inputs(drive, frames, track, mc))
