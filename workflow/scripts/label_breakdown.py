"""Break one XD-MAP variant's label losses of one sequence down by distance and by reason."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.mapping.reproject import matched_elements
from xdmap.poses.table import load_poses
from xdmap.render.breakdown import breakdown
from xdmap.render.labelset import load_labels
from xdmap.render.sequence import RenderParams

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
labels = load_labels(snakemake.input.labels, sequence=seq)
distance, losses = breakdown(RawDrive.open(snakemake.input.drive), labels,
                             artifacts.MAP.load(snakemake.input.map, sequence=seq),
                             matched_elements(artifacts.MAP_ERRORS.load(snakemake.input.errors, sequence=seq)),
                             load_poses(snakemake.input.poses, sequence=seq).track,
                             RenderParams.from_config(snakemake.params.labels).labels,
                             snakemake.params.bin_m, snakemake.params.bins)
keys = {"variant": labels.variant, "sequence": labels.sequence}
artifacts.LABEL_DISTANCE.save(snakemake.output.distance, distance, **keys)
artifacts.LABEL_LOSSES.save(snakemake.output.losses, losses, **keys)
