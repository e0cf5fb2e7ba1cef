# Slurm profile (snakemake-executor-plugin-slurm):
#
#   snakemake --profile workflow/profiles/slurm [--configfile my.yaml]
#
# Run it from a login node, in the repository (or pass --directory and an absolute profile
# path). Set your account and partition below (or pass e.g.
# --default-resources slurm_account=abc slurm_partition=compute). Resources per rule:
# runtime in minutes, memory in MB; every rule is single-threaded. Jobs are sized from the
# number of scans (scans_per_job, distance.block_size, baseline.block_size: auto,
# facegeo.workflow.sizes): a few minutes of work a job until a stage reaches its most jobs (64
# batches, 136 blocks a matrix), then longer jobs: at 4,000 scans an ICP block is 250 x 250
# pairs, about 4 h of CPU. Fix the sizes in the config for shorter jobs.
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
  mean_subject: {runtime: 120, mem_mb: 4000}  # a batch of karcher.subjects_per_job subjects
  mean_loo: {runtime: 120, mem_mb: 4000}
  mean_all: {runtime: 120, mem_mb: 4000}
  karcher_distances: {runtime: 120, mem_mb: 4000}
  baseline_block: {runtime: 480, mem_mb: 3000}
  baseline_gather: {runtime: 20, mem_mb: 4000}
  baseline_reference: {runtime: 60, mem_mb: 4000}  # baseline.mode registered
  baseline_register: {runtime: 30, mem_mb: 3000}   # baseline.registered.scans_per_job scans
  baseline_pairs: {runtime: 60, mem_mb: 8000}      # every pair: (n, n) matrices
  recognition: {runtime: 20, mem_mb: 4000}
  report: {runtime: 10, mem_mb: 2000}
