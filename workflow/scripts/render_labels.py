"""Render one variant's pseudo labels (range images and points) for one sequence, or one part of its
frames (rule render_labels_part, a scatter of labels.chunks), streamed to labels.npz."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.parallel import parse_scatter_item
from xdmap.poses.table import load_poses
from xdmap.render.labelset import write_labels
from xdmap.render.sequence import RenderParams, render_frames
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
item = snakemake.wildcards.get("scatteritem")
drive, variant = RawDrive.open(snakemake.input.drive), Variant.parse(snakemake.wildcards.variant)
frames = render_frames(drive, variant, artifacts.MAP.load(snakemake.input.map, sequence=seq),
                       artifacts.DETECTIONS.load(snakemake.input.detections, sequence=seq),
                       load_poses(snakemake.input.poses, sequence=seq).track,
                       artifacts.SPLIT.load(snakemake.input.split, sequence=seq),
                       RenderParams.from_config(snakemake.params.labels),
                       part=parse_scatter_item(item) if item else None)
write_labels(snakemake.output[0], variant.name, drive.meta.sequence, drive.meta.lidar.shape, frames)
