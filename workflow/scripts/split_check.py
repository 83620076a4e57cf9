"""Check the split of every sequence together (no train frame near a test frame), and draw it."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, figures, logs, split

logs.to_file(snakemake.log[0])
splits = artifacts.load_tables(artifacts.SPLIT, snakemake.input.splits)
check = split.check_split(splits, snakemake.params.buffer_m)
figures.save(figures.split_map(splits, split.areas_from_config(snakemake.params.test_areas), snakemake.params.buffer_m),
             snakemake.output.figure)
artifacts.SPLIT_CHECK.save(snakemake.output.check, check)
