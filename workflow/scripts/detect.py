"""Detect instances of poles, traffic lights and signs in every camera image of a drive."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.detect.base import detect_drive
from xdmap.detect.factory import make_detector
from xdmap.drive import RawDrive

logs.to_file(snakemake.log[0])
drive = RawDrive.open(snakemake.input.drive)
table = detect_drive(make_detector(snakemake.params.detector, drive, snakemake.params.seed), drive)
artifacts.DETECTIONS.save(snakemake.output[0], table, sequence=drive.meta.sequence)
