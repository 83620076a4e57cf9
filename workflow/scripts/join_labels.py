"""Join the parts of a variant's labels of one sequence into its labels.npz (gather)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.render.labelset import write_labels
from xdmap.render.sequence import joined_parts
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
drive, variant = RawDrive.open(snakemake.input.drive), Variant.parse(snakemake.wildcards.variant)
frames = joined_parts(drive, variant, artifacts.SPLIT.load(snakemake.input.split, sequence=seq), snakemake.input.parts)
write_labels(snakemake.output[0], variant.name, drive.meta.sequence, drive.meta.lidar.shape, frames)
