"""Range-image network inputs of one sequence, motion compensated or as measured."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.render.range_image import sequence_inputs
from xdmap.split import frames_used

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
# every frame a variant uses: the training frames at the full rate and the evaluated ones
frames = frames_used(artifacts.SPLIT.load(snakemake.input.split), drive.meta.frame_rate_hz, drive.meta.frame_rate_hz)
inputs = sequence_inputs(drive, frames, artifacts.load_poses(snakemake.input.poses).track, snakemake.wildcards.mc == "mc")
artifacts.save_inputs(snakemake.output[0], inputs)
