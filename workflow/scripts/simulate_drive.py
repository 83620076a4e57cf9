"""Assemble one sequence's raw drive from its simulated parts, with its tables (validated, atomic;
gather of simulate_frames)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.sim.drive import Rig, assemble_drive

logs.to_file(snakemake.log[0])
seq = snakemake.params.sequence
assemble_drive(
    sequence=snakemake.wildcards.seq,
    city=artifacts.load_city(snakemake.input.city),
    route=[tuple(junction) for junction in seq["route"]],
    speed_mps=seq["speed_mps"],
    rig=Rig.from_config(snakemake.params.sensors),
    seed=snakemake.params.seed,
    parts=snakemake.input.parts,
    out_dir=snakemake.output[0],
)
