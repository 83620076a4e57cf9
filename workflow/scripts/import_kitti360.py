"""Import one KITTI-360 drive as the sequence's raw drive (validated deep, atomic) and record what
it wrote and left out."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive.kitti360.importer import import_sequence

logs.to_file(snakemake.log[0])
section, seq = snakemake.params.kitti360, snakemake.wildcards.seq
report = import_sequence(section, seq, snakemake.output.drive)
artifacts.KITTI360_IMPORT.save(snakemake.output.report, report.record(section["drive"]), sequence=seq)
