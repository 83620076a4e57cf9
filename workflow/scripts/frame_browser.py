"""The frame browser of one sequence: a self-contained page with its tiles (xdmap.browser)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.browser.build import BrowserParams, build_from_files

logs.to_file(snakemake.log[0])
i = snakemake.input
build_from_files(snakemake.output[0], i.drive, i.poses, i.split, i.map, i.labels, i.baselines,
                 i.get("predictions"), snakemake.params.test_areas, BrowserParams.from_config(snakemake.params.browser))
