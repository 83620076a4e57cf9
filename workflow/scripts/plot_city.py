"""Bird's-eye map of one city with the true routes of its sequences and the test areas."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from pathlib import Path

from xdmap import figures, logs
from xdmap.drive import RawDrive
from xdmap.sim.city import City, CityParams

logs.to_file(snakemake.log[0])
config, name = snakemake.params.config, snakemake.wildcards.city
city = City.load(snakemake.input.city, name, CityParams.from_config(config["cities"][name]))
routes = {Path(d).name: RawDrive.open(d).truth_poses() for d in snakemake.input.drives}
areas = [a for a in config["split"]["test_areas"] if a["city"] == name]
figures.city_map(city, routes, areas, snakemake.output[0])
