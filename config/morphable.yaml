# Morphable-model faces (ICT-FaceKit extract): 20 subjects x the paper's six expressions,
# with the same simulated scanner effects as the synthetic data set.
#
#   snakemake --cores all --configfile config/morphable.yaml
#
# The model path is relative to the working directory (the repository root); the extract is
# not part of the package (see ../shared/data/ict-facekit/README.md for its licence).

dataset:
  kind: morphable
  model: ../shared/data/ict-facekit/ict_face_region.npz
  subjects: 20
  expressions: [neutral, smile, frown, angry, squint, scared]
  seed: 0

# The fitted metric: trained on 8 other ICT identities (seed 101), never on the 20 tested
# (8 x 6 = 48 training scans: about 20 minutes of per-scan processing on 2 shared cores).
metric:
  train:
    kind: morphable
    model: ../shared/data/ict-facekit/ict_face_region.npz
    subjects: 8
    expressions: [neutral, smile, frown, angry, squint, scared]
    seed: 101
