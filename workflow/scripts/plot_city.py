"""Bird's-eye map of one city with the true routes of its sequences and the test areas."""
# `snakemake` (inputs, outputs, params, log) is injected by Snakemake's script preamble.

from xdmap import figures, logs, plotting
from xdmap.drive import RawDrive
from xdmap.sim.city import City

logs.to_file(snakemake.log[0])
city = City.load(snakemake.input.city)
drives = [RawDrive.open(path) for path in snakemake.input.drives]
routes = {d.meta.sequence: d.truth_poses() for d in drives}
plotting.save(figures.city_map(city, routes, snakemake.params.test_areas), snakemake.output[0])
