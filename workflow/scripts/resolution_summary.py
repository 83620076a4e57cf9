"""Collect everything the resolution study measured at one resolution into one record."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.studies.resolution import SUMMARY
from xdmap.studies.resolution_table import summary_job

logs.to_file(snakemake.log[0])
i = snakemake.input
keys, record = summary_job(snakemake.wildcards.lidar, i.drive, i.quality, i.counts, i.errors, i.distance,
                           list(i.timings), list(i.costs))
SUMMARY.save(snakemake.output[0], record, **keys)
