"""Render the resolution study's variant's labels at one resolution, timed."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.poses.table import load_poses
from xdmap.render.labelset import save_labels
from xdmap.render.sequence import RenderParams
from xdmap.studies.resolution import TIMING
from xdmap.studies.resolution_run import render

logs.to_file(snakemake.log[0])
seq = snakemake.wildcards.seq  # every per-sequence input must be this sequence's
i, w = snakemake.input, snakemake.wildcards
labels, timing = render(RawDrive.open(i.drive), w.variant, artifacts.MAP.load(i.map, sequence=seq),
                        artifacts.DETECTIONS.load(i.detections, sequence=seq),
                        load_poses(i.poses, sequence=seq).track,
                        artifacts.SPLIT.load(i.split, sequence=seq), RenderParams.from_config(snakemake.params.labels))
save_labels(snakemake.output.labels, labels)
TIMING.save(snakemake.output.timing, timing, lidar=w.lidar, sequence=w.seq, step="rendering")
