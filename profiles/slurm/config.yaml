# SLURM profile: `snakemake --profile profiles/slurm` (needs `pip install snakemake-executor-plugin-slurm`
# on the submit host; it is not part of the pinned stack because a laptop run does not use it).
# The defaults below hold for every rule; a rule declares only the resources in which it differs
# (the heavy per-sequence steps: mem_mb and runtime). A workflow profile (profiles/default/) would
# replace this default-resources block as a whole, so the workflow keeps none.
executor: slurm
jobs: 100
latency-wait: 60
retries: 1
default-resources:
  slurm_partition: "cpu"
  mem_mb: 2000
  runtime: 30
