"""Score one variant's labels of one sequence against the synthetic truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.drive import RawDrive
from xdmap.poses.table import load_poses
from xdmap.render.labelset import load_labels
from xdmap.render.quality import label_quality
from xdmap.render.quality import save_label_quality

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
labels = load_labels(snakemake.input.labels, sequence=seq)
quality = label_quality(RawDrive.open(snakemake.input.drive), labels,
                        load_poses(snakemake.input.poses, sequence=seq).track,
                        snakemake.params.panoptic_min_points)
save_label_quality(snakemake.output[0], quality, labels.variant, labels.sequence)
