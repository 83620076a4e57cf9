"""Validate a raw drive deeply against the contract and record its summary."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import dataclasses
import json
import logging

from xdmap import logs
from xdmap.drive import validate_drive

logs.to_file(snakemake.log[0])
summary = validate_drive(snakemake.input.drive, deep=True)
logging.getLogger("check_drive").info("%s", summary)
with open(snakemake.output[0], "w") as f:
    json.dump(dataclasses.asdict(summary), f, indent=2)
