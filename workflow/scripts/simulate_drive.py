"""Assemble one sequence's raw drive from its simulated parts, with its tables (validated, atomic;
gather of simulate_frames)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.sim.city import City
from xdmap.sim.drive import Simulation, assemble_drive

logs.to_file(snakemake.log[0])
p = snakemake.params
sim = Simulation.from_config(snakemake.wildcards.seq, City.load(snakemake.input.city), p.sequence, p.sensors, p.seed)
assemble_drive(sim, snakemake.input.parts, snakemake.output[0])
