"""Map every sequence of one city and fuse the maps into the city's (xdmap.mapping.city), plus a PLY mesh."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import artifacts, logs
from xdmap.drive import RawDrive
from xdmap.mapping.build import MapParams
from xdmap.mapping.city import CityParams, city_map, city_objects, city_sources
from xdmap.mapping.export import save_ply
from xdmap.poses.table import load_poses

logs.to_file(snakemake.log[0])
i, p, city = snakemake.input, snakemake.params, snakemake.wildcards.mapcity
sources = city_sources(p.sequences,
                       artifacts.by_sequence((d.meta.sequence, d) for d in map(RawDrive.open, i.drives)),
                       artifacts.load_tables(artifacts.DETECTIONS, i.detections),
                       artifacts.by_sequence((t.sequence, t.track) for t in map(load_poses, i.poses)))
table, rejected = city_map(sources, MapParams.from_config(p.mapping), CityParams.from_config(p.mapping["city"]),
                           snakemake.threads)
artifacts.CITY_REJECTED.save(snakemake.output.rejected, rejected, city=city)
save_ply(snakemake.output.ply, city_objects(table))
artifacts.CITY_MAP.save(snakemake.output.map, table, city=city)
