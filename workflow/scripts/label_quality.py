"""Score one variant's labels of one sequence against the synthetic truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import json

import numpy as np

from xdmap import io, logs
from xdmap.drive import RawDrive
from xdmap.poses.estimate import load_poses
from xdmap.render.sequence import label_quality, quality_to_json
from xdmap.variants import Variant

logs.to_file(snakemake.log[0])
_, track = load_poses(snakemake.input.poses)
with np.load(snakemake.input.labels) as data:
    rendered = {k: data[k] for k in data.files}
q = label_quality(RawDrive.open(snakemake.input.drive), Variant.parse(snakemake.wildcards.variant), rendered, track,
                  snakemake.params.panoptic_min_points)
with io.atomic_path(snakemake.output[0]) as tmp:
    tmp.write_text(json.dumps(quality_to_json(q)))
