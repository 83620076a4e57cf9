"""The frame browser of one sequence: a self-contained page with its tiles (xdmap.browser)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs
from xdmap.browser.build import BrowserParams, build_from_files

logs.to_file(snakemake.log[0])
i = snakemake.input
build_from_files(snakemake.output[0], drive=i.drive, poses=i.poses, split=i.split, map_table=i.map,
                 labels_path=i.labels, baseline_paths=i.baselines, predictions=i.get("predictions"),
                 test_areas=snakemake.params.test_areas, params=BrowserParams.from_config(snakemake.params.browser))
