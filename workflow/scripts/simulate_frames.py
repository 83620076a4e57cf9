"""Simulate one part of a sequence's frames (scatter: results/simulation/{seq}/{i}-of-{n}/)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.parallel import parse_scatter_item
from xdmap.sim.drive import Rig, simulate_part

logs.to_file(snakemake.log[0])
seq = snakemake.params.sequence
chunk, chunks = parse_scatter_item(snakemake.wildcards.scatteritem)
simulate_part(
    sequence=snakemake.wildcards.seq,
    city=artifacts.load_city(snakemake.input.city),
    route=[tuple(junction) for junction in seq["route"]],
    speed_mps=seq["speed_mps"],
    rig=Rig.from_config(snakemake.params.sensors),
    seed=snakemake.params.seed,
    chunk=chunk,
    chunks=chunks,
    out_dir=snakemake.output[0],
    nthreads=snakemake.threads,
)
