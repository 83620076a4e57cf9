"""Range-image network inputs of one sequence, motion compensated or as measured, streamed to inputs.npz."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.poses.table import load_poses
from xdmap.render.inputs import write_inputs
from xdmap.render.range_image import frame_inputs, input_shape
from xdmap.split import frames_used

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive, mc = RawDrive.open(snakemake.input.drive), snakemake.wildcards.mc == "mc"
# every frame a variant uses: the training frames at the full rate and the evaluated ones
frames = frames_used(artifacts.SPLIT.load(snakemake.input.split, sequence=seq), drive.meta.frame_rate_hz,
                     drive.meta.frame_rate_hz)
write_inputs(snakemake.output[0], drive.meta.sequence, mc, input_shape(drive.meta.lidar),
                       frame_inputs(drive, frames, load_poses(snakemake.input.poses, sequence=seq).track, mc))
