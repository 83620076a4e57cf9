"""The label figures: range-image overlays of XD-MAP vs B1 vs B2, and instance size vs distance."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, figures, logs
from xdmap.drive import RawDrive
from xdmap.render.label_figures import label_figures

logs.to_file(snakemake.log[0])
overlay, sizes = label_figures(RawDrive.open(snakemake.input.drive), artifacts.load_poses(snakemake.input.poses).track,
                               [artifacts.load_labels(path) for path in snakemake.input.labels])
figures.save(overlay, snakemake.output.overlay)
figures.save(sizes, snakemake.output.sizes)
