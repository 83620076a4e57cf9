"""Export one variant's labels of one sequence as SemanticKITTI and COCO panoptic."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import numpy as np

from xdmap import logs
from xdmap.drive import RawDrive
from xdmap.render.export import export_labels

logs.to_file(snakemake.log[0])
with np.load(snakemake.input.labels) as data:
    rendered = {k: data[k] for k in data.files}
export_labels(snakemake.output[0], RawDrive.open(snakemake.input.drive), rendered)
