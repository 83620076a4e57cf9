"""Save the validated configuration, defaults filled in, beside the results it produces."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.config import save_config

logs.to_file(snakemake.log[0])
save_config(snakemake.output[0], snakemake.params.config)
