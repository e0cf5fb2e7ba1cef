"""Compiled (numba) loop of the pointwise-angle lower bound of ``d_H``. Private: use
facegeo.geometry.bounds.

One call fills a block of rows x columns of face pairs; it releases the GIL, so threads can
fill row chunks in parallel. ``fastmath`` is off. Compiled functions are cached on disk.
"""

from __future__ import annotations

import math

import numba as nb

from facegeo.core.jit import wait_for_compile

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")

wait_for_compile(__file__)


@_jit
def angle_bound_block(vel, start, length, valid, rows, cols, level, full, ws, row0, upper, out):
    """The three parts' level sums of the pointwise-angle bound of every pair ``(rows[r],
    cols[c])`` into ``out[r, c, :]``.

    vel (F, K, N, 3) unit samples, start (F, K, 3), length (F, K), valid (F, K) uint8,
    rows (R,), cols (C,) int64, level (3, K) the metric's level weights, full (3,) each
    part's total level weight, ws (K, N) the per-sample weights times ``2 pi / N``, out
    (R, C, 3). With `upper` (the rows of this call are ``row0 ...`` of a square block whose
    rows and columns are the same faces) only the entries with ``c > row0 + r`` are written.
    For each part the sum over the
    levels valid in both faces of ``level * term`` is rescaled by ``full / valid`` when a
    level is missing, as `facegeo.geometry.face_space._combine` does; the velocity term is
    ``sum_s ws theta_s^2`` with ``theta = 2 asin(|a - b| / 2)``.
    """
    k_levels = vel.shape[1]
    n = vel.shape[2]
    for r in range(rows.shape[0]):
        i = rows[r]
        for c in range(cols.shape[0]):
            if upper and c <= row0 + r:
                continue
            j = cols[c]
            if i == j:
                out[r, c, 0] = 0.0
                out[r, c, 1] = 0.0
                out[r, c, 2] = 0.0
                continue
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            v0 = 0.0
            v1 = 0.0
            v2 = 0.0
            n_common = 0
            for k in range(k_levels):
                if valid[i, k] == 0 or valid[j, k] == 0:
                    continue
                n_common += 1
                v0 += level[0, k]
                v1 += level[1, k]
                v2 += level[2, k]
                if level[0, k] > 0:
                    dx = start[i, k, 0] - start[j, k, 0]
                    dy = start[i, k, 1] - start[j, k, 1]
                    dz = start[i, k, 2] - start[j, k, 2]
                    s0 += level[0, k] * (dx * dx + dy * dy + dz * dz)
                if level[1, k] > 0:
                    acc = 0.0
                    for m in range(n):
                        dx = vel[i, k, m, 0] - vel[j, k, m, 0]
                        dy = vel[i, k, m, 1] - vel[j, k, m, 1]
                        dz = vel[i, k, m, 2] - vel[j, k, m, 2]
                        half = 0.5 * math.sqrt(dx * dx + dy * dy + dz * dz)
                        if half > 1.0:
                            half = 1.0
                        theta = 2.0 * math.asin(half)
                        acc += ws[k, m] * (theta * theta)
                    s1 += level[1, k] * acc
                if level[2, k] > 0:
                    d = length[i, k] - length[j, k]
                    s2 += level[2, k] * (d * d)
            if n_common < k_levels:
                s0 = s0 * (full[0] / v0) if v0 > 0 else 0.0
                s1 = s1 * (full[1] / v1) if v1 > 0 else 0.0
                s2 = s2 * (full[2] / v2) if v2 > 0 else 0.0
            out[r, c, 0] = s0
            out[r, c, 1] = s1
            out[r, c, 2] = s2
