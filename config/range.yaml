# Range scans of morphable-model faces (ICT-FaceKit extract): 20 subjects x 5 expressions,
# three of them strong with the mouth open, seen as a single-viewpoint range scanner sees
# them (facegeo.data.range_scanner): one ray per 0.8 mm grid cell from 1 m, the head turned
# by up to 30 degrees of yaw and 10 of pitch, so part of a cheek and the side of the nose are
# missing; a neck in view; depth noise, dropout, spikes, holes at the eyes and the open mouth.
#
#   snakemake --cores all --configfile config/range.yaml
#
# The model path is relative to the working directory (as in morphable.yaml). Every range
# scanner key left out takes RangeScannerSettings' default (workflow/schemas/config.schema.yaml).

dataset:
  kind: morphable
  model: ../shared/data/ict-facekit/ict_face_region.npz
  subjects: 20
  expressions: [neutral, smile, open, surprise, shout]
  seed: 0
  scanner: &range_scanner
    kind: range
    yaw: [-30, 30]
    pitch: [-10, 10]
    grid_pitch: 0.8
    sensor_distance: 1000
    depth_noise: 0.1
    dropout: 0.002
    spikes: 0.0005
    neck_length: 80

# Partial levels: a level that a hidden cheek, an opening or the scan's edge cuts keeps the
# arcs the scan has (the gaps bridged, their samples invalid); max_level is the default's 80 mm.
curves:
  partial_levels: true

# Radial curves under the elastic metric beside the level curves (Drira et al. 2013): 40
# curves of 100 points up to the level curves' L; their per-angle weights are fitted on the
# training identities below. Adds the methods radial, radial_fitted, fusion_radial, fusion_all.
radial:
  enabled: true

# The ICP baseline on the face within 70 mm of the nose tip, each direction's largest 30% of
# closest-point distances left out (what one scan sees and the other does not): chosen on the
# training identities (bench/baseline_crop.py; docs/results.md "Range scans").
baseline:
  crop_radius: 70
  trim: 0.3

# The fitted metric: trained on 20 other ICT identities (seed 101) scanned by the same range
# scanner (the same keys), never on the 20 tested.
metric:
  train:
    kind: morphable
    model: ../shared/data/ict-facekit/ict_face_region.npz
    subjects: 20
    expressions: [neutral, smile, open, surprise, shout]
    seed: 101
    scanner: *range_scanner
