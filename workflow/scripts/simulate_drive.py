"""Drive one sequence through its city and write the raw drive (validated, atomic)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.sim.city import City, CityParams
from xdmap.sim.drive import Rig, simulate_sequence

logs.to_file(snakemake.log[0])
config = snakemake.params.config
seq = config["sequences"][snakemake.wildcards.seq]
city = City.load(snakemake.input.city, seq["city"], CityParams.from_config(config["cities"][seq["city"]]))
simulate_sequence(
    sequence=snakemake.wildcards.seq,
    city=city,
    route=[tuple(junction) for junction in seq["route"]],
    speed_mps=seq["speed_mps"],
    rig=Rig.from_config(config["sensors"]),
    seed=config["seed"],
    out_dir=snakemake.output[0],
    nthreads=snakemake.threads,
)
