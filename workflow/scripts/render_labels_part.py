"""Render one part of a variant's pseudo labels for one sequence (scatter of labels.chunks parts)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.parallel import parse_scatter_item
from xdmap.render.sequence import RenderParams, render_frames
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
drive, variant = RawDrive.open(snakemake.input.drive), Variant.parse(snakemake.wildcards.variant)
frames = render_frames(drive, variant, artifacts.MAP.load(snakemake.input.map),
                       artifacts.DETECTIONS.load(snakemake.input.detections),
                       artifacts.load_poses(snakemake.input.poses).track, artifacts.SPLIT.load(snakemake.input.split),
                       RenderParams.from_config(snakemake.params.labels),
                       part=parse_scatter_item(snakemake.wildcards.scatteritem))
artifacts.write_labels(snakemake.output[0], variant.name, drive.meta.sequence, drive.meta.lidar.shape, frames)
