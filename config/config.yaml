# Default run: facegeo's synthetic faces, 5 subjects x the paper's six expressions (30 scans):
# every method, the Karcher means and the report, in a few minutes on 2 cores.
# Jobs are sized from the number of scans (scans_per_job, distance.block_size,
# baseline.block_size and karcher.subjects_per_job are auto by default: facegeo.workflow.sizes).
# Every key (and its default) is documented in workflow/schemas/config.schema.yaml; a config
# passed with --configfile is merged over this one, so it names only what it changes.

dataset:
  kind: synthetic
  subjects: 5
  expressions: [neutral, smile, frown, angry, squint, scared]
  seed: 0
  n_vertices: 8000   # per clean face (the schema default is 20,000)

curves:
  levels: 20
  points: 100
  max_level: 80.0   # mm, the same for every scan; "auto": the largest all scans allow
  distance: heat
  extraction: isoline

distance:
  weights: {start: 1.0, velocity: 1.0, length: 1.0}

baseline:
  init: canonical   # ICP from the identity in the scans' canonical frames; pca: arbitrary poses
  method: point_to_plane

recognition:
  gallery_expression: neutral
  far_target: 0.001

# The fitted metric (docs/method.md section 7): weights over levels, arcs and parts fitted on a
# training set of other identities (another seed), never on the evaluated faces.
# Small (4 subjects, coarser scans) so that it adds about a minute to the run.
metric:
  train:
    kind: synthetic
    subjects: 4
    expressions: [neutral, smile, frown, angry, squint, scared]
    seed: 100
    n_vertices: 8000
