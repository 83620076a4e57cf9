"""The label figures: range-image overlays of XD-MAP vs B1 vs B2, and instance size vs distance."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import numpy as np

from xdmap import figures, logs
from xdmap.drive import RawDrive
from xdmap.poses.estimate import load_poses
from xdmap.render.sequence import instance_sizes, range_images

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
_, track = load_poses(snakemake.input.poses)
loaded = {}
for name, path in zip(snakemake.params.variants, snakemake.input.labels):
    with np.load(path) as data:
        loaded[name] = {k: data[k] for k in data.files}
xdmap = loaded[snakemake.params.variants[0]]
ranges = range_images(drive, xdmap["frames"], track, mc=True)
sizes = instance_sizes(xdmap, ranges)
figures.size_vs_distance(sizes, snakemake.output.sizes)
# the overlay frame: the one with the most XD-MAP instances
frame_index = int(np.argmax([len(np.unique(i[i > 0])) for i in xdmap["instance"]])) if len(xdmap["frames"]) else None
if frame_index is None:
    figures.label_overlays(np.zeros((1, 1)), {}, -1, snakemake.output.overlay)
else:
    frame = int(xdmap["frames"][frame_index])
    shown = {name: r["semantic"][list(r["frames"]).index(frame)] for name, r in loaded.items() if frame in r["frames"]}
    figures.label_overlays(ranges[frame_index], shown, frame, snakemake.output.overlay)
