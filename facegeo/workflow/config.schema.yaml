$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Experiment parameters of the facegeo workflow. Every key has a default, so a config file
  names only what it changes. Unknown keys are errors (a misspelt key would otherwise be
  ignored silently).
type: object
additionalProperties: false
default: {}
$defs:
  scanner:
    description: >
      The scanner that makes the generated scans (synthetic, morphable). kind mesh (the
      default; no other keys): the whole front of the face, posed and perturbed
      (facegeo.data.scanner.ScannerSettings). kind range: one viewpoint, one ray per grid cell,
      a neck, optional occluders (facegeo.data.range_scanner.RangeScannerSettings, whose
      defaults apply to every key left out; angles in degrees, lengths in mm, fractions and
      probabilities in [0, 1], 0 switches an effect off). A range-scanned data set also has
      data/generated/views.csv (yaw, pitch, roll, whether the nose tip is in view).
    type: object
    additionalProperties: false
    properties:
      kind: {type: string, enum: [mesh, range], default: mesh}
      yaw:
        description: Yaw range [low, high], uniform; positive turns the nose towards +x.
        type: array
        items: {type: number, minimum: -90, maximum: 90}
        minItems: 2
        maxItems: 2
      pitch:
        description: Pitch range [low, high], uniform; positive tilts the nose down.
        type: array
        items: {type: number, minimum: -90, maximum: 90}
        minItems: 2
        maxItems: 2
      max_roll: {type: number, minimum: 0, maximum: 45}
      max_translation: {type: number, minimum: 0, maximum: 1000}
      pivot_depth: {type: number, minimum: 0, maximum: 1000}
      grid_pitch:
        description: Spacing of the rays at the sensor distance, mm (FRGC about 0.6).
        type: number
        exclusiveMinimum: 0
        maximum: 100
      sensor_distance:
        description: Sensor to the frontal nose tip, mm; 0 casts parallel rays.
        type: number
        minimum: 0
        maximum: 100000
      field_of_view:
        description: Width and height of the sensor's window at the sensor distance, mm.
        type: array
        items: {type: number, exclusiveMinimum: 0, maximum: 10000}
        minItems: 2
        maxItems: 2
      max_incidence: {type: number, exclusiveMinimum: 0, maximum: 90}
      depth_noise: {type: number, minimum: 0, maximum: 100}
      dropout: {type: number, minimum: 0, maximum: 1}
      dropout_blobs: {type: integer, minimum: 0, maximum: 10000}
      dropout_blob_radius:
        type: array
        items: {type: number, minimum: 0, maximum: 1000}
        minItems: 2
        maxItems: 2
      spikes: {type: number, minimum: 0, maximum: 1}
      spike_depth:
        type: array
        items: {type: number, minimum: 0, maximum: 1000}
        minItems: 2
        maxItems: 2
      eye_radius: {type: number, minimum: 0, maximum: 100}
      eye_dropout: {type: number, minimum: 0, maximum: 1}
      eye_spikes: {type: number, minimum: 0, maximum: 1}
      neck_length: {type: number, minimum: 0, maximum: 1000}
      neck_width: {type: number, minimum: 0, maximum: 1000}
      neck_depth: {type: number, minimum: 0, maximum: 1000}
      neck_blend: {type: number, minimum: 0, maximum: 1000}
      shoulders: {type: number, minimum: 0, maximum: 1000}
      hand: {type: number, minimum: 0, maximum: 1}
      glasses: {type: number, minimum: 0, maximum: 1}
      hair: {type: number, minimum: 0, maximum: 1}
      hair_thickness: {type: number, minimum: 0, maximum: 100}
    if: {properties: {kind: {const: mesh}}}
    then:
      description: kind mesh takes none of the range scanner's keys (only kind).
      propertyNames: {enum: [kind]}

properties:

  on_scan_error:
    description: >
      What a per-scan failure does (unreadable file, units that fit no face, no face, no
      nose tip, fewer valid levels than curves.min_levels). reject: the scan's outputs become
      rejection markers, it is listed in results/rejected.csv (scan_id, step, reason) and the
      run goes on without it (every exception, not only facegeo's own, rejects the scan; its
      type is in the reason). stop: the job fails and Snakemake stops the run.
    type: string
    enum: [reject, stop]
    default: reject

  scans_per_job:
    description: >
      Scans per job of the per-scan stages (pre-processing and frame; curves). A job costs
      about 2 s of start-up, as much as the work on a small scan, so scans are done in
      batches: ceil(n / scans_per_job) jobs per stage, scans dealt round-robin. Each scan
      still gets its own files and its own rejection; results do not depend on this value.
      auto: chosen from the number of scans, a few minutes of work a job and at most 64
      jobs (facegeo.workflow.sizes; so are the other sizes that accept auto).
    anyOf:
      - {type: integer, minimum: 1, maximum: 100000}
      - {type: string, enum: [auto]}
    default: auto

  pairs_csv:
    description: >
      Also write every pair's distances as CSV tables beside the Zarr matrix stores
      (distances.csv, distances_fitted.csv, baseline.csv: one row a pair). auto: for data
      sets of at most 2,000 scans (facegeo.workflow.sizes.PAIRS_CSV_MAX_SCANS); at 4,000 scans
      a table is 8 million rows, 1.1 GB and 3 minutes of CPU, and the stores hold the same
      numbers (facegeo.io.store.read_matrices).
    anyOf:
      - {type: boolean}
      - {type: string, enum: [auto]}
    default: auto

  dataset:
    description: Which scans the pipeline runs on.
    type: object
    additionalProperties: false
    default: {}
    properties:
      kind:
        description: >
          synthetic (facegeo's parametric faces), morphable (faces sampled from a
          morphable-model file), or folder (a user's scan table).
        type: string
        enum: [synthetic, morphable, folder]
        default: synthetic
      subjects:
        description: Number of subjects to generate (synthetic, morphable).
        type: integer
        minimum: 2
        maximum: 100000
        default: 10
      expressions:
        description: Expressions generated per subject (synthetic, morphable).
        type: array
        items: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$", maxLength: 32}
        minItems: 1
        maxItems: 100
        uniqueItems: true
        default: [neutral, smile, frown, angry, squint, scared]
      seed:
        description: Seed of the generator (synthetic, morphable).
        type: integer
        minimum: 0
        maximum: 4294967295
        default: 0
      n_vertices:
        description: Approximate vertex count of each generated clean face (synthetic).
        type: integer
        minimum: 100
        maximum: 2000000
        default: 20000
      n_modes:
        description: Identity modes of the morphable model used (morphable; null = all).
        type: [integer, "null"]
        minimum: 1
        maximum: 10000
        default: null
      model:
        description: Morphable-model file (.npz, the ICT-FaceKit extract format); morphable only.
        type: string
      manifest:
        description: >
          A scan table (CSV/TSV with scan_id, subject, expression, path; see
          facegeo.data.manifest); folder only.
        type: string
      units:
        description: >
          Units of the scan files: mm, cm, m, or auto (decided per scan from its extent: a
          face spans about 120-250 mm; a scan that fits no unit is rejected). A manifest's
          units column overrides it per scan. The factor is recorded in every store.
        type: string
        enum: [mm, cm, m, auto]
        default: mm
      max_file_mib:
        description: >
          Largest scan file read, in MiB of content (a .gz counts what it decompresses to,
          stopped at the limit): a larger one is rejected with its size. The default, 256,
          is about 16 times the largest scan a range scanner makes (a 640 x 480 grid as ASCII
          PLY is about 15 MiB); a read holds at most about 4 times the content in memory
          (docs/refusals.md).
        type: integer
        minimum: 1
        maximum: 65536
        default: 256
      scanner:
        $ref: "#/$defs/scanner"
    allOf:
      - if: {properties: {kind: {const: morphable}}}
        then: {required: [model]}
      - if: {properties: {kind: {const: folder}}}
        then: {required: [manifest]}

  preprocess:
    description: >
      Pre-processing steps: the fields of facegeo.mesh.preprocess.PreprocessOptions, whose
      defaults apply to every key left out (facegeo.workflow.config.with_defaults; no defaults here).
    type: object
    additionalProperties: false
    default: {}
    properties:
      clean: {type: boolean}
      keep_main_component: {type: boolean}
      fill_holes: {type: boolean}
      remesh: {type: boolean}
      target_edge_length:
        description: Target edge length, mm; null uses the median edge length of the input.
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 1000
      min_edge_length:
        description: >
          Floor on the target edge length when target_edge_length is null, mm (denser scans
          are decimated to it first); null keeps the input's density.
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 1000
      remesh_iterations: {type: integer, minimum: 0, maximum: 100}
      refine_levels:
        description: Midpoint subdivisions after remeshing (each multiplies the triangles by 4).
        type: integer
        minimum: 0
        maximum: 3
      smooth: {type: boolean}
      smooth_iterations: {type: integer, minimum: 0, maximum: 1000}
      smooth_lambda: {type: number, exclusiveMinimum: 0, maximum: 1}
      smooth_mu: {type: number, minimum: -1, exclusiveMaximum: 0}

  curves:
    description: >
      Level curves (facegeo.curves.levels). Defaults of levels, points, distance and extraction come
      from facegeo.curves.pipeline.CurveOptions, of safety from facegeo.curves.levels.AUTO_LEVEL_SAFETY,
      of auto_coverage from facegeo.curves.pipeline.DEFAULT_AUTO_COVERAGE
      (facegeo.workflow.config.with_defaults); max_level defaults to auto (facegeo.workflow.config); the
      workflow-only key min_levels keeps its default here.
    type: object
    additionalProperties: false
    default: {}
    properties:
      levels:
        description: Number of levels K.
        type: integer
        minimum: 1
        maximum: 500
      points:
        description: Samples N per curve.
        type: integer
        minimum: 8
        maximum: 5000
      max_level:
        description: >
          Largest level L, mm, the same for every scan; or "auto": the largest L that at
          least auto_coverage of the scans reach (each scan reaches `safety` times the level
          at which its level sets stop being one closed loop around the nose tip). Levels a
          scan does not reach are missing in its store (valid False), not an error.
        anyOf:
          - {type: number, exclusiveMinimum: 0, maximum: 1000}
          - {type: string, enum: [auto]}
      auto_coverage:
        description: max_level auto takes the largest L that at least this fraction of scans reach.
        type: number
        exclusiveMinimum: 0
        maximum: 1
      partial_levels:
        description: >
          Keep a level whose level set ends on the scan's boundary (an opening that was not
          filled, a cheek hidden by the pose, the scan's edge under the chin): its gaps are
          bridged (by the mirror image of the other side's arc where there is one) and the
          bridged samples are invalid; distances, geodesics and means use the samples valid
          in both faces (facegeo.curves.levels.partial_isoline, docs/method.md section 7).
          Off (absent or false): a level with a gap is missing, as are the levels beyond it.
          Needs extraction isoline; not with distance.mode refine (the lower bounds do not
          take partial levels); the metric fit takes faces with partial or missing levels, their
          pairs' unknown features filled as the distance renormalises them.
          Give max_level a number with it: auto still takes where each scan's level sets stop
          being closed loops.
        type: boolean
      min_levels:
        description: >
          A scan with fewer valid levels (closed curves up to L) is rejected; null: half of
          `levels`, rounded up.
        type: [integer, "null"]
        minimum: 1
        maximum: 500
        default: null
      safety:
        description: Fraction of the critical level used by max_level auto.
        type: number
        exclusiveMinimum: 0
        maximum: 1
      distance:
        description: Surface-distance method.
        type: string
        enum: [heat, dijkstra, exact]
      extraction:
        description: Curve extraction method.
        type: string
        enum: [isoline, strip]

  radial:
    description: >
      Radial curves under the elastic metric (Drira et al. 2013; facegeo.curves.radial,
      facegeo.geometry.radial_face), beside the level curves: per accepted scan n_radial
      curves from the nose tip in the canonical frame, each compared by the elastic (SRVF)
      distance; the recognition methods radial (equal weights), radial_fitted (per-angle
      weights fitted on the metric's training identities, when there is a training set) and
      the fusions fusion_radial (fitted level + fitted radial) and fusion_all (the two and
      ICP), each z-normalised by its training impostor pairs. Off unless enabled.
    type: object
    additionalProperties: false
    default: {}
    properties:
      enabled:
        description: Extract radial curves and report the radial methods.
        type: boolean
        default: false
      n_radial:
        description: Number of radial curves K, at angles 2 pi k / K (0 up the nose bridge).
        type: integer
        minimum: 4
        maximum: 720
        default: 40
      points:
        description: Samples N per radial curve (arc-length).
        type: integer
        minimum: 8
        maximum: 2000
        default: 100
      max_length:
        description: >
          Length L of each curve, mm; null: the level curves' L (canonical/max_level.json).
          A curve that stops short of L (a hole, the scan's rim) is missing.
        anyOf:
          - {type: number, exclusiveMinimum: 0, maximum: 1000}
          - {type: "null"}
        default: null
      smoothing:
        description: Gaussian smoothing of each section along its arc, mm (0 exact sections).
        type: number
        minimum: 0
        maximum: 20
        default: 0.0
      train_pairs:
        description: >
          At most this many training pairs for the fitted per-angle weights: every genuine
          pair, and impostor pairs drawn (seed metric.seed) to fill the rest; each pair costs
          about 80 ms of CPU (40 curves of 100 points). null: every pair.
        type: [integer, "null"]
        minimum: 10
        maximum: 100000000
        default: 5000
      restore:
        description: >
          Missing curves: null keeps them missing (distances use the curves valid in both
          faces); mirror restores a curve from its mirror partner across the symmetry plane
          (facegeo.curves.restore.restore_mirror); pca continues the part of the curve that
          exists with a per-angle PCA model of the training faces' curves (the paper's
          restoration, facegeo.curves.restore.RadialCurveModel; needs metric.train). The
          count restored is in each face's attributes.
        anyOf:
          - {type: string, enum: [mirror, pca]}
          - {type: "null"}
        default: null

  geodesic:
    description: >
      Path straightening in the curve space C (facegeo.geometry.curve_space.GeodesicParams). null
      keeps the library's default (T 20, step 1, tol CURVE_GEODESIC_TOL, max_iter and
      max_halvings as documented there). Karcher means and drawn paths use the tighter
      facegeo.core.tolerances.CURVE_LOG_TOL, as facegeo.geometry.karcher and face_space.geodesic do.
    type: object
    additionalProperties: false
    default: {}
    properties:
      T: {type: [integer, "null"], minimum: 2, maximum: 1000, default: null}
      step: {type: [number, "null"], exclusiveMinimum: 0, maximum: 1000, default: null}
      tol: {type: [number, "null"], minimum: 0, maximum: 1000, default: null}
      max_iter: {type: [integer, "null"], minimum: 0, maximum: 1000000, default: null}
      max_halvings: {type: [integer, "null"], minimum: 0, maximum: 60, default: null}

  distance:
    description: The face-space distance and how its matrix is split into jobs.
    type: object
    additionalProperties: false
    default: {}
    properties:
      curve_metrics:
        description: >
          The metrics the level curves are compared under. bending (always): the seed
          paper's, path-straightening geodesics (paper, fitted, the means); elastic adds the
          method `elastic`: each level closed in both faces compared as a closed curve by the
          elastic (SRVF) shape distance with the start-point search, the face distance the
          root mean square over those levels (facegeo.geometry.elastic_levels; a partial
          level is left out). About 8 ms of CPU a level pair.
        type: array
        items: {type: string, enum: [bending, elastic]}
        contains: {const: bending}
        uniqueItems: true
        default: [bending]
      weights:
        description: Weights of the start-point, velocity (shape) and length terms.
        type: object
        additionalProperties: false
        default: {}
        properties:
          start: {type: number, minimum: 0, maximum: 1000000, default: 1.0}
          velocity: {type: number, minimum: 0, maximum: 1000000, default: 1.0}
          length: {type: number, minimum: 0, maximum: 1000000, default: 1.0}
      block_size:
        description: >
          Rows (and columns) of the distance matrix per job; auto: chosen from the number of
          scans (facegeo.workflow.sizes: a few minutes of work a block, at most 136 blocks).
        anyOf:
          - {type: integer, minimum: 1, maximum: 100000}
          - {type: string, enum: [auto]}
        default: auto
      mode:
        description: >
          exact: every pair's geodesic distance, in blocks of block_size scans. refine: a
          lower bound of d_H for every pair (pointwise great-circle angles in place of the
          curve geodesics, facegeo.geometry.bounds), then exact distances only for the pairs
          whose recognition decision could change (facegeo.eval.refine: each probe's rank,
          and bands round the ROC points the reported EER and VR are read between); the
          matrices hold the bound at the other pairs, and the refined pairs are listed beside
          them (<matrix>/refine/refined.csv, record.json).
        type: string
        enum: [exact, refine]
        default: exact
      refine_pairs:
        description: >
          Most pairs per job of exact distances in mode refine; auto: chosen from the number
          of scans (facegeo.workflow.sizes: a few minutes of work a chunk, at most 64 chunks).
        anyOf:
          - {type: integer, minimum: 1, maximum: 100000000}
          - {type: string, enum: [auto]}
        default: auto
      metric:
        description: >
          A fitted metric file (facegeo fit-metric, or results/metric/fitted.json of an
          earlier run): its level, arc and part weights give the `fitted` method instead of
          fitting on metric.train. null: fit on metric.train when it is set.
        type: [string, "null"]
        default: null

  metric:
    description: >
      The fitted face metric (docs/method.md section 7): weights over levels, arcs of the curve
      parameter and parts, fitted on a training data set of other identities. When train
      (or distance.metric) is set the run reports the `fitted`, `fusion` methods and Karcher
      means under the fitted metric beside the paper's.
    type: object
    additionalProperties: false
    default: {}
    properties:
      train:
        description: >
          The training data set, with the same keys as `dataset` (missing keys take the
          dataset defaults); processed by the same pipeline steps (pre-processing, frame,
          curves at the evaluated set's levels) in one job, never the evaluated set. Its
          identities must differ from the evaluated ones (another generator seed, or other
          people's scans). null: no fit.
        type: [object, "null"]
        default: null
        additionalProperties: false
        properties:
          kind: {type: string, enum: [synthetic, morphable, folder]}
          subjects: {type: integer, minimum: 2, maximum: 100000}
          expressions:
            type: array
            items: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$", maxLength: 32}
            minItems: 1
            maxItems: 100
            uniqueItems: true
          seed: {type: integer, minimum: 0, maximum: 4294967295}
          n_vertices: {type: integer, minimum: 100, maximum: 2000000}
          n_modes: {type: [integer, "null"], minimum: 1, maximum: 10000}
          model: {type: string}
          manifest: {type: string}
          max_file_mib: {type: integer, minimum: 1, maximum: 65536}
          scanner:
            description: >
              The training scans' scanner (as dataset.scanner; not taken from it: give the
              same keys so that a metric for range scans is fitted on range scans).
            $ref: "#/$defs/scanner"
      arcs:
        description: Arcs of the curve parameter s with a weight of their own per level.
        type: integer
        minimum: 1
        maximum: 1000
        default: 8
      folds:
        description: Cross-validation folds over training subjects (choice of lambda).
        type: integer
        minimum: 2
        maximum: 1000
        default: 4
      seed:
        description: Seed of the folds and of the impostor subsamples.
        type: integer
        minimum: 0
        maximum: 4294967295
        default: 0
      impostor_pairs:
        description: >
          Training impostor pairs whose fitted distances give the mean and spread used to
          z-normalise the fitted score for fusion.
        type: integer
        minimum: 2
        maximum: 100000000
        default: 400
      icp_pairs:
        description: >
          Training impostor pairs whose ICP distances give the mean and spread used to
          z-normalise the ICP score for fusion (a uniform random subsample of the impostor
          pairs within the cross-validation folds). ICP also runs on every training genuine
          pair; the fusion weights are fitted on these pairs.
        type: integer
        minimum: 2
        maximum: 10000000
        default: 200

  karcher:
    description: Karcher means per subject (facegeo.geometry.karcher.karcher_mean).
    type: object
    additionalProperties: false
    default: {}
    properties:
      tol:
        description: Stop when |g| / n <= tol * sqrt(V / n).
        type: number
        exclusiveMinimum: 0
        maximum: 1000
        default: 1.0e-4
      max_iter: {type: integer, minimum: 0, maximum: 10000, default: 30}
      max_halvings: {type: integer, minimum: 0, maximum: 60, default: 8}
      exp_steps: {type: integer, minimum: 1, maximum: 10000, default: 20}
      subjects_per_job:
        description: >
          Subjects per job of the subjects' Karcher means, and of their leave-one-out means
          (one job computes several subjects', each subject still in its own files; results
          do not depend on this value). auto: chosen from the numbers of scans and subjects,
          a few minutes of work a job and at most 64 jobs (facegeo.workflow.sizes).
        anyOf:
          - {type: integer, minimum: 1, maximum: 100000}
          - {type: string, enum: [auto]}
        default: auto

  baseline:
    description: >
      The rigid baseline (the `icp` method): rigid ICP + symmetric closest-point distance of
      every pair (facegeo.eval.icp.BaselineParams), or every scan registered once to a
      reference surface and compared by depth grids (facegeo.eval.registered).
    type: object
    additionalProperties: false
    default: {}
    properties:
      mode:
        description: >
          pairwise: ICP of every pair of scans, then their symmetric mean closest-point
          distance (n (n - 1) / 2 registrations, in blocks of block_size). registered: every
          scan registered once by ICP to one reference surface (see registered), sampled as a
          depth grid in the canonical frame, and every pair compared by the RMS depth
          difference over the cells valid in both, as matrix products (n registrations, one
          job per registered.scans_per_job scans, and one job for all pairs). The ICP keys below apply
          to both; block_size to pairwise only.
        type: string
        enum: [pairwise, registered]
        default: pairwise
      init:
        description: >
          Coarse initialisation. canonical: align the scans in their canonical frames
          (results/canonical/{scan}.ply: nose tip at the origin, +z out of the face, +y up),
          ICP from the identity; pca: the pre-processed scans in their own poses, ranking the
          24 PCA axis-matching rotations (slower, for when the frames are not trusted).
        type: string
        enum: [canonical, pca]
        default: canonical
      method:
        type: string
        enum: [point_to_plane, point_to_point]
        default: point_to_plane
      thresholds:
        description: Maximum correspondence distance per ICP stage, coarse to fine, mm.
        type: array
        items: {type: number, exclusiveMinimum: 0, maximum: 1000}
        minItems: 1
        maxItems: 20
        default: [10.0, 5.0, 2.5]
      max_iterations: {type: integer, minimum: 1, maximum: 10000, default: 15}
      max_points:
        description: >
          Vertices used by ICP (deterministic subsample); the distance uses all. null: 1000
          for init canonical, 2000 for init pca.
        type: [integer, "null"]
        minimum: 10
        maximum: 10000000
        default: null
      n_starts:
        description: PCA initialisations refined by ICP (init pca only).
        type: integer
        minimum: 1
        maximum: 24
        default: 2
      seed: {type: integer, minimum: 0, maximum: 4294967295, default: 0}
      crop_radius:
        description: >
          Keep only the vertices within this distance (mm) of the nose tip (the origin of
          the canonical frame) for ICP and the distance: the face without the neck, the ears
          or the hair a range scanner also sees. null: every vertex.
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 1000
        default: null
      trim:
        description: >
          The distance leaves out this fraction of each direction's largest closest-point
          distances (a trimmed mean), so that what one scan sees and the other does not (a
          cheek hidden by the pose, an open mouth) does not count. 0: the plain mean.
        type: number
        minimum: 0
        exclusiveMaximum: 0.5
        default: 0.0
      block_size:
        description: >
          Rows (and columns) of the baseline matrix per job; auto: chosen from the number of
          scans and baseline.init (facegeo.workflow.sizes: a few minutes of work a block, at
          most 136 blocks).
        anyOf:
          - {type: integer, minimum: 1, maximum: 100000}
          - {type: string, enum: [auto]}
        default: auto
      registered:
        description: >
          The reference and the depth grid of mode registered
          (facegeo.eval.registered.RegisteredParams); unused in mode pairwise.
        type: object
        additionalProperties: false
        default: {}
        properties:
          reference:
            description: >
              The reference surface, in the canonical frame. null: the mean shape of the data
              set (the mean depth grid of up to reference_scans scans, refined by iterations
              rounds of registering them to the mean); a scan id: that scan's depth grid (it
              must have a canonical frame).
            type: [string, "null"]
            minLength: 1
            maxLength: 100
            default: null
          reference_scans:
            description: At most this many scans (evenly spaced by scan id) make the mean shape.
            type: integer
            minimum: 1
            maximum: 100000
            default: 200
          iterations:
            description: Rounds of registering the reference scans to the mean and averaging again.
            type: integer
            minimum: 0
            maximum: 20
            default: 2
          spacing:
            description: Depth-grid spacing, mm.
            type: number
            exclusiveMinimum: 0
            maximum: 50
            default: 2.0
          radius:
            description: The grid covers the disk of this radius around the nose tip, mm.
            type: number
            exclusiveMinimum: 0
            maximum: 500
            default: 90.0
          support:
            description: >
              A cell is in the mean's face region when at least this fraction of the
              reference scans have surface there.
            type: number
            exclusiveMinimum: 0
            maximum: 1
            default: 0.5
          min_coverage:
            description: >
              A registered scan must have surface on more than this fraction of the face
              region, else the run stops naming it (above 0.5, so that every two scans share
              cells).
            type: number
            exclusiveMinimum: 0.5
            maximum: 1
            default: 0.6
          scans_per_job:
            description: >
              Scans per registration job (a registration costs about a tenth of a second of
              CPU, a job's start-up seconds); auto: chosen from the number of scans
              (facegeo.workflow.sizes).
            anyOf:
              - {type: integer, minimum: 1, maximum: 100000}
              - {type: string, enum: [auto]}
            default: auto
          margin:
            description: ICP aligns the scan's vertices within radius + margin of the nose tip's axis, mm.
            type: number
            minimum: 0
            maximum: 500
            default: 10.0

  recognition:
    description: Recognition protocols (facegeo.eval.recognition).
    type: object
    additionalProperties: false
    default: {}
    properties:
      gallery_expression:
        description: Expression of the one gallery scan per subject.
        type: string
        maxLength: 100
        default: neutral
      far_target:
        description: False-accept rate at which the verification rate is reported.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.001

  figures:
    description: What the figures show.
    type: object
    additionalProperties: false
    default: {}
    properties:
      scan:
        description: >
          Scan drawn with its curves and before/after pre-processing, where the geodesic
          figures start and whose subject's mean is drawn; null: the first scan (by id) of the
          gallery expression among the subjects with two or more scans
          (facegeo.viz.selection.figure_scan).
        type: [string, "null"]
        default: null
      path_steps:
        description: Surfaces drawn along each geodesic path (paper Figs. 8 to 11).
        type: integer
        minimum: 2
        maximum: 100
        default: 5

  sweep:
    description: >
      A parameter sweep (see config/sweep.yaml): `parameters` nests like the config, with a
      list of values at each swept key; every combination runs in one DAG, the stages a
      swept key does not touch once for all (results/sweep/stages/), each combination's own
      outputs under results/sweep/<key~value/...>/. dataset.kind and metric.train cannot be
      swept. Without this key the workflow runs once.
    type: object
    additionalProperties: false
    required: [parameters]
    properties:
      parameters:
        type: object
        minProperties: 1
