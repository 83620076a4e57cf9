"""Pose quality of one sequence against the synthetic drive's truth (an evaluation rule)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import json
import logging

from xdmap import io, logs
from xdmap.poses.quality import sequence_quality

logs.to_file(snakemake.log[0])
quality = sequence_quality(snakemake.input.drive, snakemake.input.poses)
logging.getLogger("pose_quality").info("%s", quality)
with io.atomic_path(snakemake.output[0]) as tmp:
    tmp.write_text(json.dumps(quality, indent=2))
