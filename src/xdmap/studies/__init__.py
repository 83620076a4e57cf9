"""Studies that users run on purpose, each as its own Snakemake target (never part of `all`):
:mod:`xdmap.studies.resolution`, the LiDAR resolution study (target ``resolution_study``)."""
