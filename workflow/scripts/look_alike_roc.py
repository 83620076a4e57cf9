"""The ROC of the look-alike tests on the candidates every simulated sequence's map judged (an
evaluation rule: it reads the truth)."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import logs, plotting
from xdmap.mapping.lookalike import roc_figure
from xdmap.mapping.lookalike_roc import roc_job
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
summary, curves = roc_job(snakemake.params.sequences, snakemake.input.drives, snakemake.input.detections,
                          snakemake.input.maps, snakemake.input.rejected, snakemake.params.map_of,
                          snakemake.params.scope, snakemake.params.mapping)
save_table(summary, snakemake.output.csv, snakemake.output.md, digits=4)
save_table(curves, snakemake.output.curves, snakemake.output.curves_md, digits=4)
plotting.save(roc_figure(curves, summary), snakemake.output.png)
