# Picked up automatically by Snakemake (>= 8) for every run of this workflow unless another
# --profile is given. An interrupted run leaves incomplete outputs; the next run redoes just
# those jobs (every store is also written to a temporary folder and renamed, so none is ever
# half-written).
rerun-incomplete: true
printshellcmds: false
