"""Save the validated configuration, defaults filled in, beside the results it produces."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs

logs.to_file(snakemake.log[0])
artifacts.save_config(snakemake.output[0], snakemake.params.config)
