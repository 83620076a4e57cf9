"""Generate one synthetic city (roads, objects, facades, moving cars) from the config."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.sim.drive import city_from_config

logs.to_file(snakemake.log[0])
city_from_config(snakemake.wildcards.city, snakemake.params.config).save(snakemake.output[0])
