"""The label figures: range-image overlays of XD-MAP vs B1 vs B2, and instance size vs distance."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs, plotting
from xdmap.drive import RawDrive
from xdmap.poses.table import load_poses
from xdmap.render.label_figures import label_figures
from xdmap.render.labelset import load_labels

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
seq = drive.meta.sequence  # the figures' sequence: its poses and labels must be this sequence's
overlay, sizes = label_figures(drive, load_poses(snakemake.input.poses, sequence=seq).track,
                               [load_labels(path, sequence=seq) for path in snakemake.input.labels])
plotting.save(overlay, snakemake.output.overlay)
plotting.save(sizes, snakemake.output.sizes)
