"""Check the split of every sequence together (no train frame near a test frame), measure the
object leak per range and rate, write the split table, and draw the split."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, figures, logs, plotting, split
from xdmap.drive import RawDrive
from xdmap.tables import save_table

logs.to_file(snakemake.log[0])
p = snakemake.params
splits = artifacts.load_tables(artifacts.SPLIT, snakemake.input.splits)
check = split.check_split(splits, p.buffer_m, test_areas=bool(p.test_areas))
poses = artifacts.load_tables(artifacts.POSES, snakemake.input.poses)
maps = artifacts.load_tables(artifacts.MAP, snakemake.input.maps)
drives = [RawDrive.open(path) for path in snakemake.input.drives]
rigs = artifacts.by_sequence((d.meta.sequence, d.meta.T_vehicle_lidar) for d in drives)
leak = split.object_leak_of(splits, poses, maps, rigs, p.variants, p.frame_rate_hz, p.object_match_m)
split.enforce_object_leak(leak, p.object_leak)
save_table(split.split_table(check, leak), snakemake.output.csv, snakemake.output.md)
plotting.save(figures.split_map(splits, split.areas_from_config(p.test_areas), p.buffer_m), snakemake.output.figure)
artifacts.SPLIT_CHECK.save(snakemake.output.check, check)
