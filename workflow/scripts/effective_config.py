"""Save the validated configuration, defaults filled in, beside the results it produces."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import io, logs

logs.to_file(snakemake.log[0])
io.save_yaml(snakemake.output[0], dict(snakemake.params.config))
