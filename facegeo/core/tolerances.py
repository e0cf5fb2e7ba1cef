"""Numerical tolerances and defaults, named once.

Modules import their tolerances from here so that the numbers governing
accuracy can be read (and changed) in one place.
"""

#: Closure of a projected curve: |sum_i v_i| / N must fall below this.
CLOSURE_TOL = 1e-10

#: Unit-norm tolerance for velocity samples on S^2.
UNIT_NORM_TOL = 1e-12

#: Largest mesh file `facegeo.io.meshes.read_mesh` reads (its ``max_bytes``), bytes of content
#: after decompression: a gzip file of a few MB can hold a GB, which would take the machine (a
#: cluster node, the whole batch job) before any check ran. 256 MiB is 16 times 16 MiB, a
#: generous size for one face scan (an FRGC .abs range image of 640 x 480 pixels is 1.2
#: million numbers, about 10 MB of text). Reading holds at most about 4 times a file's content (6.5
#: for the densest text), decompression never more than this (docs/refusals.md).
MAX_MESH_BYTES = 256 * 2 ** 20

#: Relative edge-length factor above which a range-image triangle is skipped
#: (edge longer than this times the median pixel spacing).
RANGE_MAX_EDGE_FACTOR = 4.0

#: Loose check that input velocity arrays lie on C (unit samples, closed) before the geometry
#: projects them exactly: | |v| - 1 | and |sum_i v_i| / N must fall below this.
ON_CURVE_CHECK_TOL = 1e-6

#: A surface with fewer vertices (in triangles) than this holds no face: pre-processing and
#: the nose-tip search refuse it, saying what the scan had.
MIN_SURFACE_VERTICES = 10

#: Pre-processing: an edge collapse is refused when it turns a triangle normal by more than
#: this many degrees.
PREPROCESS_COLLAPSE_MAX_NORMAL_TURN = 45.0

#: Pre-processing: a scan whose median edge is below this fraction of the target edge length
#: is first decimated (`facegeo.mesh._kernels.decimate`: shortest-edge collapses, one heap)
#: to about the target, so that cleaning the rest, filling and remeshing work on the coarse
#: mesh; above it the remesher's own collapses reach the target in its few rounds.
PREPROCESS_DECIMATE_BELOW = 0.7

#: Pre-processing: an edge flip is refused when the two new triangles disagree with each other
#: or with the old pair by more than this many degrees.
PREPROCESS_FLIP_MAX_NORMAL_TURN = 30.0

#: Pre-processing: a triangle whose doubled area is below this times the squared median edge
#: length counts as degenerate (zero area) and is removed.
PREPROCESS_ZERO_AREA_FACTOR = 1e-10

#: Nose tip: smoothing scale (mm) of the cap measure h = (x - x_smoothed) . n.
NOSE_CAP_SCALE = 10.0

#: Nose tip: candidates have h at least this fraction of the largest h.
NOSE_CAP_FRACTION = 0.5

#: Nose tip: a surface whose largest cap height h is below this (mm) has no nose.
NOSE_MIN_CAP_HEIGHT = 2.0

#: Nose tip: vertices closer than this (mm) to the outer boundary are not candidates.
NOSE_BOUNDARY_MARGIN = 15.0

#: Nose tip: two candidates farther apart than this (mm) whose protrusions differ by less than
#: NOSE_AMBIGUITY_MARGIN (mm) make the tip ambiguous.
NOSE_AMBIGUITY_SEPARATION = 20.0
NOSE_AMBIGUITY_MARGIN = 3.0

#: Nose tip: radius (mm) of the quadric fit that refines the tip below the vertex spacing.
NOSE_REFINE_RADIUS = 6.0

#: Symmetry plane: the face within this distance (mm) of the tip is mirrored and registered.
SYMMETRY_RADIUS = 70.0
#: At most this many mirrored points drive the symmetry-plane ICP (every k-th vertex within
#: `SYMMETRY_RADIUS`); the target keeps all of them.
SYMMETRY_ICP_POINTS = 1000

#: Nose tip: radius (mm) of the quadric fit whose smaller principal curvature tells the nose
#: (a cap) from the lips and the chin (ridges, broader caps).
NOSE_CURVATURE_RADIUS = 12.0

#: Nose tip: the nose is ambiguous when the best candidate farther than
#: NOSE_AMBIGUITY_SEPARATION scores within this factor of it AND protrudes within
#: NOSE_AMBIGUITY_MARGIN mm of it.
NOSE_AMBIGUITY_RATIO = 1.15

#: Nose tip: when the best candidate farther than NOSE_AMBIGUITY_SEPARATION scores within this
#: factor of the nose, the two are told apart by the nose bridge: the profile through a nose
#: tip (its section by the symmetry plane) runs nearly straight up the bridge on one side,
#: while through a lip or a chin it turns sharply on both sides (read off the test scans of
#: config/morphable60.yaml, where an upper lip as prominent as the nose was found: the
#: straighter side turns 19-56 degrees over UP_PROFILE_LENGTH at the nose, 138-192 degrees at
#: the lip; the 240 training scans of seed 101 never come within this factor).
NOSE_BRIDGE_CHECK_RATIO = 1.5

#: Nose tip: a tip is the most prominent point of the face around it. Within
#: NOSE_PROMINENCE_RADIUS mm of an accepted tip, at most NOSE_PROMINENCE_AREA mm^2 of surface
#: may stand more than NOSE_PROMINENCE_MARGIN mm beyond it along its frontal direction (range
#: scans with the mouth open and the head turned, where a chin out-scored the nose: 230-270
#: mm^2 up to 6 mm beyond the chin within 40-60 mm; at true tips none beyond 0.7 mm).
NOSE_PROMINENCE_RADIUS = 50.0
NOSE_PROMINENCE_MARGIN = 2.0
NOSE_PROMINENCE_AREA = 20.0
#: ... and the runner-up replaces such a candidate only when it scores at least 1 / this of it
#: (the chin above: 1 / 1.53); a surface standing beyond a much better cap is refused.
NOSE_PROMINENCE_MAX_RATIO = 3.0

#: Nose tip: the candidate whose straighter profile side turns less by at least this much
#: (radians) is the nose; below it the bridge test is undecided and the score decides.
NOSE_BRIDGE_MIN_CONTRAST = 0.8

#: Canonical frame: +z is the smallest principal axis of the surface within this radius (mm)
#: of the nose tip (measured on ICT faces: pitch -1 to +2 deg on average, sd 2 deg, between
#: radii 100 and 80 mm).
FRAME_RADIUS = 90.0

#: Canonical frame: the up direction is undecided when the convexity contrast between the two
#: sides of the profile through the tip is below this (mm of cap height).
UP_MIN_CONTRAST = 0.3

#: Canonical frame: the profile through the tip is followed this far (mm) each way, resampled
#: every UP_PROFILE_STEP mm; the side that turns least is the nose bridge (up). The direction is
#: undecided when the two sides' turning differs by less than UP_MIN_TURNING_CONTRAST radians.
UP_PROFILE_LENGTH = 30.0
UP_PROFILE_STEP = 2.5
UP_MIN_TURNING_CONTRAST = 0.2

#: Path straightening in C stops a curve pair when the squared gradient norm
#: sum_tau <w_tau, w_tau> / T falls below this (rad^2); on ICT facial curves lengths are then
#: within 2.2e-5 relative (worst of 1000 pairs) of a run 100 times tighter.
CURVE_GEODESIC_TOL = 1e-7

#: The tighter stopping tolerance used when the straightened path's initial velocity (the
#: inverse exponential, for Karcher means and deformation fields) is wanted, not only its length.
CURVE_LOG_TOL = 1e-10

#: Figures: a geodesic's energy plot is drawn only when straightening lowered the path energy
#: by more than this fraction of its initial value; otherwise the figure says that the path
#: converged at the initial path (a flat line on a 1e-7 axis tells a reader nothing).
ENERGY_PLOT_MIN_REL_CHANGE = 1e-3

#: Units "auto": a face scan's extent (its largest robust principal extent: the 1st-99th
#: percentile range of the vertices along their principal axes) must fall in this range, mm,
#: once converted. Faces span about 120-250 mm; the range leaves room for a neck or some hair,
#: and is narrower than a factor of 10, so at most one of mm / cm / m fits.
FACE_EXTENT_RANGE_MM = (80.0, 500.0)

#: Elastic metric (facegeo.geometry.elastic): an alternation of DP and Procrustes that raises
#: the inner product of the unit SRVFs by less than this ends the alignment of a pair (the
#: distance then moves by under 1e-5 rad at distances above 0.01 rad).
ELASTIC_ALIGN_TOL = 1e-10

#: Elastic Karcher means stop when an iteration moves the mean by less than this (radians);
#: on smooth 3D curves at N = 80-100 the moves shrink by a factor 2-5 per iteration, to the
#: precision of the alignments (1e-10 and below).
ELASTIC_KARCHER_TOL = 1e-6

#: A curve whose length is below this times its largest absolute coordinate (or 1) is
#: degenerate: its SRVF cannot be scaled to unit norm.
ELASTIC_MIN_LENGTH_REL = 1e-12

#: Lower bounds of d_H (facegeo.geometry.bounds) are scaled by 1 - BOUND_RTOL, so that rounding
#: (theirs, and that of the exact distance) cannot lift a bound above the distance the code
#: computes where the two are equal in exact arithmetic (the shifted circle).
BOUND_RTOL = 1e-10

#: Partial levels (`facegeo.curves.levels`, docs/method.md section 7): a level set that is not
#: closed but one or more open arcs round the tip is kept, its gaps bridged and the bridge's
#: samples marked invalid, when at least this fraction of its ``N`` samples is valid (and its
#: start point is); with less it is missing. The distance of two faces uses a level only where
#: at least this fraction of its samples is valid in both.
PARTIAL_MIN_VALID_FRACTION = 0.5

#: On a partial level the samples invalid in either face carry no weight (docs/method.md
#: section 7); where the metric of C needs positive weights (the w-normal space ``b_j / w`` in
#: the projections of a stored geodesic path and its shooting vector), they get this weight
#: relative to their own.
PARTIAL_SAMPLE_WEIGHT = 1e-3

#: Radial faces (`facegeo.geometry.radial_face`): two faces are compared curve by curve only
#: when their curve angles agree to within this (radians); the angles are computed the same
#: way for every face (``2 pi k / K``), so they agree to rounding or not at all.
RADIAL_ANGLE_TOL = 1e-9
