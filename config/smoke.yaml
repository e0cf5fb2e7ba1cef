# Smoke test: 3 subjects x 3 expressions, few levels and points, the metric trained on 4 other
# subjects x 2 expressions; end to end in about a minute on 2 cores (run by .ci/smoke).

dataset:
  kind: synthetic
  subjects: 3
  expressions: [neutral, smile, frown]
  seed: 1
  n_vertices: 5000

curves:
  levels: 6
  points: 40

geodesic:
  T: 8
  max_iter: 40

baseline:
  max_points: 1000
  n_starts: 2

figures:
  path_steps: 3

metric:
  train:
    kind: synthetic
    subjects: 4
    expressions: [neutral, smile]
    seed: 7
    n_vertices: 5000
  impostor_pairs: 40
  icp_pairs: 20
