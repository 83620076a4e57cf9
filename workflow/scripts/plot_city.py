"""Bird's-eye map of one city with the true routes of its sequences and the test areas."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from pathlib import Path

from xdmap import figures, logs
from xdmap.drive import RawDrive
from xdmap.sim.city import City, CityParams

logs.to_file(snakemake.log[0])
name = snakemake.wildcards.city
city = City.load(snakemake.input.city, name, CityParams.from_config(snakemake.params.city))
routes = {Path(d).name: RawDrive.open(d).truth_poses() for d in snakemake.input.drives}
areas = [a for a in snakemake.params.test_areas if a["city"] == name]
figures.city_map(city, routes, areas, snakemake.output[0])
