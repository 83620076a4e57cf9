"""Generate one synthetic city (roads, objects, facades, moving cars) from the config."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.sim.drive import city_from_spec

logs.to_file(snakemake.log[0])
city_from_spec(snakemake.wildcards.city, snakemake.params.city, snakemake.params.seed).save(snakemake.output[0])
