"""Drive the resolution study's sequence with the LiDAR at one resolution; time the drive, and the
LiDAR scan alone on a sample of its frames."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.sim.city import City
from xdmap.studies.resolution import TIMING, Lidar
from xdmap.studies.resolution_run import simulate

logs.to_file(snakemake.log[0])
w, p = snakemake.wildcards, snakemake.params
timing = simulate(w.seq, City.load(snakemake.input.city), p.sequence, p.sensors, Lidar.parse(w.lidar), p.seed,
                  snakemake.output.drive, p.scan_timing_every, snakemake.threads)
TIMING.save(snakemake.output.simulation, timing["simulation"], lidar=w.lidar, sequence=w.seq, step="simulation")
TIMING.save(snakemake.output.scan, timing["lidar_scan"], lidar=w.lidar, sequence=w.seq, step="lidar_scan")
