# A "cluster" on this machine (snakemake-executor-plugin-cluster-generic): every job is
# written to its own job script and submitted with submit.sh, which starts it as a separate,
# detached process; nothing is shared with the main Snakemake process but the file system.
# It shows (and the test checks) that the workflow runs under a cluster executor.
#
#   snakemake --profile workflow/profiles/local-cluster [--configfile my.yaml]
#
# With --directory, give the profile as an absolute path (so that submit.sh is found).
executor: cluster-generic
cluster-generic-submit-cmd: submit.sh
jobs: 2
local-cores: 1
latency-wait: 10
max-status-checks-per-second: 5
# a local "cluster" answers at once: poll every second, not Snakemake's default 10 s
seconds-between-status-checks: 1
rerun-incomplete: true
