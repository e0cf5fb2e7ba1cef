# A parameter sweep: every combination of the values below in one Snakemake DAG, then
# results/sweep/table.csv and sweep.png (recognition rates against each parameter). Stages a
# swept key does not touch run once for all combinations (results/sweep/stages/); each
# combination's own outputs go to results/sweep/<param~value/...>/. Keys nest as in
# config.yaml; everything outside `sweep` is the base config of every combination (merged over
# config/config.yaml, as usual).
#
#   snakemake --cores all --configfile config/sweep.yaml

dataset:
  kind: synthetic
  subjects: 6
  expressions: [neutral, smile, frown, angry]
  seed: 3
  n_vertices: 8000

# no fitted metric per combination (each would fit its own; the sweep compares the paper's)
metric: {train: null}

sweep:
  parameters:
    curves:
      levels: [5, 10, 20]
      points: [50, 100]
    distance:
      weights:
        velocity: [1.0, 10.0]
