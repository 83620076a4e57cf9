"""The label breakdown tables (by distance, by reason, the objects that lose most) and figure."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

import pandas as pd

from xdmap import artifacts, figures, logs, plotting
from xdmap.render.breakdown import distance_table, loss_table, object_table
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
distance = pd.concat([artifacts.LABEL_DISTANCE.load(p) for p in snakemake.input.distance], ignore_index=True)
losses = pd.concat([artifacts.LABEL_LOSSES.load(p) for p in snakemake.input.losses], ignore_index=True)
by_distance, by_reason = distance_table(distance), loss_table(losses)
save_table(by_distance, snakemake.output.distance_csv, snakemake.output.distance_md, digits=1)
save_table(by_reason, snakemake.output.losses_csv, snakemake.output.losses_md, digits=1)
save_table(object_table(losses), snakemake.output.objects_csv, snakemake.output.objects_md, digits=0)
plotting.save(figures.label_breakdown(by_distance, by_reason), snakemake.output.figure)
