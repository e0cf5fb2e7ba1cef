#!/usr/bin/env bash
# Submit a Snakemake job script to the local "cluster": start it as a detached background
# process and print its process id as the job id. Each submission is recorded in
# .snakemake/local-cluster/submissions.tsv (time, pid, job script); the job's stdout and
# stderr go beside it.
set -euo pipefail
jobscript="${*: -1}"
logdir=".snakemake/local-cluster"
mkdir -p "$logdir"
name="$(basename "$jobscript")"
nohup bash "$jobscript" > "$logdir/$name.out" 2>&1 < /dev/null &
pid=$!
printf '%s\t%s\t%s\n' "$(date +%s)" "$pid" "$jobscript" >> "$logdir/submissions.tsv"
echo "$pid"
