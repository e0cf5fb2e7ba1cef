# Slurm profile (snakemake-executor-plugin-slurm):
#
#   snakemake --profile workflow/profiles/slurm [--configfile my.yaml]
#
# Run it from a login node, in the repository (or pass --directory and an absolute profile
# path). Set your account and partition below (or pass e.g.
# --default-resources slurm_account=abc slurm_partition=compute). Resources per rule:
# runtime in minutes, memory in MB; every rule is single-threaded and the distance matrices
# are split into blocks (distance.block_size, baseline.block_size in the config), so the
# number of jobs, not their size, grows with the data set.
executor: slurm
jobs: 200
latency-wait: 60
retries: 1
rerun-incomplete: true
keep-going: true
printshellcmds: false
max-status-checks-per-second: 1
default-resources:
  runtime: 30
  mem_mb: 2000
  cpus_per_task: 1
  # slurm_account: "my_account"
  # slurm_partition: "my_partition"
set-resources:
  data: {runtime: 120, mem_mb: 4000}
  frames: {runtime: 60, mem_mb: 4000}     # a batch of scans_per_job scans
  curves: {runtime: 60, mem_mb: 4000}
  gather_faces: {runtime: 20, mem_mb: 4000}
  distance_block: {runtime: 240, mem_mb: 4000}
  distance_gather: {runtime: 20, mem_mb: 4000}
  mean_subject: {runtime: 120, mem_mb: 4000}
  mean_loo: {runtime: 120, mem_mb: 4000}
  mean_all: {runtime: 120, mem_mb: 4000}
  karcher_distances: {runtime: 120, mem_mb: 4000}
  baseline_block: {runtime: 240, mem_mb: 3000}
  baseline_gather: {runtime: 20, mem_mb: 4000}
  baseline_reference: {runtime: 60, mem_mb: 4000}  # baseline.mode registered
  baseline_register: {runtime: 30, mem_mb: 3000}   # baseline.registered.scans_per_job scans
  baseline_pairs: {runtime: 60, mem_mb: 8000}      # every pair: (n, n) matrices
  recognition: {runtime: 20, mem_mb: 4000}
  report: {runtime: 10, mem_mb: 2000}
