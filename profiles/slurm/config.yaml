# SLURM profile: `snakemake --profile profiles/slurm` (needs `pip install snakemake-executor-plugin-slurm`
# on the submit host; it is not part of the pinned stack because a laptop run does not use it).
# Resources per rule (threads, mem_mb, runtime) come from the rules themselves.
executor: slurm
jobs: 100
latency-wait: 60
retries: 1
default-resources:
  slurm_partition: "cpu"
  mem_mb: 4000
  runtime: 60
