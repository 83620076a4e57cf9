"""Export one variant's labels of one sequence as SemanticKITTI and COCO panoptic."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.drive import RawDrive
from xdmap.render.export import export_labels
from xdmap.render.labelset import load_labels

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
export_labels(snakemake.output[0], RawDrive.open(snakemake.input.drive),
              load_labels(snakemake.input.labels, sequence=seq))
