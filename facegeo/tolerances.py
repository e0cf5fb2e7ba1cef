"""Numerical tolerances and defaults, named once.

Modules import their tolerances from here so that the numbers governing
accuracy can be read (and changed) in one place.
"""

#: Closure of a projected curve: |sum_i v_i| / N must fall below this.
CLOSURE_TOL = 1e-10

#: Unit-norm tolerance for velocity samples on S^2.
UNIT_NORM_TOL = 1e-12

#: Relative edge-length factor above which a range-image triangle is skipped
#: (edge longer than this times the median pixel spacing).
RANGE_MAX_EDGE_FACTOR = 4.0

#: Loose check that input velocity arrays lie on C (unit samples, closed) before the geometry
#: projects them exactly: | |v| - 1 | and |sum_i v_i| / N must fall below this.
ON_CURVE_CHECK_TOL = 1e-6

#: Pre-processing: an edge collapse is refused when it turns a triangle normal by more than
#: this many degrees.
PREPROCESS_COLLAPSE_MAX_NORMAL_TURN = 45.0

#: Pre-processing: an edge flip is refused when the two new triangles disagree with each other
#: or with the old pair by more than this many degrees.
PREPROCESS_FLIP_MAX_NORMAL_TURN = 30.0

#: Pre-processing: a triangle whose doubled area is below this times the squared median edge
#: length counts as degenerate (zero area) and is removed.
PREPROCESS_ZERO_AREA_FACTOR = 1e-10
