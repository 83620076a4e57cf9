"""Detect instances of poles, traffic lights and signs in every camera image of a drive."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import logging

from xdmap import logs
from xdmap.detect.base import detect_drive, make_detector, save_detections
from xdmap.drive import RawDrive

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
detector = make_detector(snakemake.params.detector, drive, snakemake.params.seed)
table = detect_drive(detector, drive)
stats = getattr(detector, "stats", None) or getattr(detector, "skipped", None)
if stats:
    logging.getLogger("detect").info("%s detector counts: %s", detector.name, stats)
save_detections(snakemake.output[0], table)
