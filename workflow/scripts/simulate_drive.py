"""Drive one sequence through its city and write the raw drive (validated, atomic)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.sim.drive import Rig, simulate_sequence

logs.to_file(snakemake.log[0])
seq = snakemake.params.sequence
simulate_sequence(
    sequence=snakemake.wildcards.seq,
    city=artifacts.load_city(snakemake.input.city),
    route=[tuple(junction) for junction in seq["route"]],
    speed_mps=seq["speed_mps"],
    rig=Rig.from_config(snakemake.params.sensors),
    seed=snakemake.params.seed,
    out_dir=snakemake.output[0],
    nthreads=snakemake.threads,
)
