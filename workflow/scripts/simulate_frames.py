"""Simulate one part of a sequence's frames (scatter: results/simulation/{seq}/{i}-of-{n}/)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.parallel import parse_scatter_item
from xdmap.sim.city import City
from xdmap.sim.drive import Simulation, simulate_part

logs.to_file(snakemake.log[0])
p = snakemake.params
sim = Simulation.from_config(snakemake.wildcards.seq, City.load(snakemake.input.city), p.sequence, p.sensors, p.seed)
chunk, chunks = parse_scatter_item(snakemake.wildcards.scatteritem)
simulate_part(sim, chunk, chunks, snakemake.output[0], nthreads=snakemake.threads)
