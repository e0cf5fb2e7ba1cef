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
