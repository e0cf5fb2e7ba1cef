"""Lower bounds of the face distance ``d_H`` for all pairs of many faces (docs/method.md
sections 3, 4 and 7).

C is a submanifold of ``(S^2)^N`` with the induced (weighted) metric, so no path in C between
two curves is shorter than the pointwise great-circle path in ``(S^2)^N``:

    d_C(v0, v1) >= sqrt(int w(s) theta(s)^2 ds),   theta(s) = angle(v0(s), v1(s)).

The length path straightening reports, ``sum_tau ||angle(phi_{tau-1}, phi_tau)||_w``, is
also at least that (the triangle inequality on each sample's sphere, then Minkowski's
inequality over ``tau``), so replacing ``d_C^2`` by the pointwise bound in the formula of
``d_H^2`` (the same level weights, the same levels valid in both faces, the same rescaling
by the parts' total level weight over their weight on those levels, ``b_k = 0`` levels
skipped) gives

    LB_angle^2 = sum_k dlambda (a_k |dp_k|^2 + b_k int w_k theta_k^2 ds + c_k dl_k^2)
               <= d_H^2.

Equality holds when every pointwise great circle stays in C (the shifted circle of
docs/method.md section 3); on facial curves path straightening shortens the pointwise path by
at most about 0.13%. A cheaper, weaker bound replaces ``theta`` by the chord ``|v0 - v1| =
2 sin(theta / 2) <= theta``; then each part is a squared Euclidean distance between
weight-scaled, flattened features, ``|x_a|^2 + |x_b|^2 - 2 x_a . x_b``, and a whole block of
pairs is three matrix products (BLAS): ``LB_chord <= LB_angle <= d_H``.

Both bounds take the curves as the exact distance does: each face's velocity samples
projected onto C (`curve_space.project_to_curves`, under the level's weights ``w_k``, to the
geodesic parameters' closure tolerance) before they are compared. Rounding: the chord bound
subtracts a worst-case bound of the rounding error of its dot products, and both are scaled
by ``1 - BOUND_RTOL``, so that they stay below the distance the code computes even where the
two are equal in exact arithmetic.

Partial levels (``Face.sample_valid``, docs/method.md section 7) are refused: the distance then
measures only the samples valid in both faces and drops levels with too few of them, which
these per-face features cannot follow; faces whose masks are all valid are bounded as usual.

Pure numpy (the angle bound's loop compiled with numba in `facegeo.geometry._bound_kernels`):
arrays in, arrays out.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from facegeo.core.errors import GeometryError
from facegeo.core.tolerances import BOUND_RTOL
from facegeo.geometry import curve_space as cs
from facegeo.geometry.curve_space import GeodesicParams, resolve_params
from facegeo.geometry.face import Face
from facegeo.geometry.face_space import (DEFAULT_WEIGHTS, FaceMetric, _check_faces, _face_name,
                                         level_step, resolve_metric)

__all__ = ["BoundInputs", "KINDS", "angle_bound_parts", "angle_bounds", "bound_inputs", "chord_bounds",
           "lower_bounds"]

#: The two bounds, weakest first.
KINDS = ("chord", "angle")

_EPS = np.finfo(np.float64).eps / 2.0          # unit roundoff


@dataclass(frozen=True)
class BoundInputs:
    """The arrays both bounds read, for ``F`` faces of ``K`` levels and ``N`` samples.

    Attributes
    ----------
    start : (F, K, 3) float, mm
    velocity : (F, K, N, 3) float
        Unit samples, projected onto C as the exact distance projects them.
    length : (F, K) float, mm
    valid : (F, K) bool
        Levels present in each face.
    level_step : float, mm
        ``dlambda``.
    metric : FaceMetric
    """

    start: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    valid: np.ndarray
    level_step: float
    metric: FaceMetric

    @property
    def n_faces(self) -> int:
        return int(self.velocity.shape[0])


def bound_inputs(start, velocity, length, valid, level_step: float, metric: FaceMetric,
                 params: GeodesicParams | dict | None = None) -> BoundInputs:
    """Check and prepare the arrays of `F` faces for `chord_bounds` and `angle_bounds`.

    Parameters
    ----------
    start : (F, K, 3) float, mm
    velocity : (F, K, N, 3) float
        Velocity samples on C (as `facegeo.geometry.face.Face.velocity`).
    length : (F, K) float, mm
    valid : (F, K) bool
    level_step : float, mm
    metric : FaceMetric
        For ``K`` levels (and ``N`` samples when it weighs them).
    params : GeodesicParams or dict, optional
        The exact distance's parameters: their ``projection_tol`` is the closure tolerance of
        the projection onto C.

    Returns
    -------
    BoundInputs
    """
    vel = np.asarray(velocity, dtype=np.float64)
    if vel.ndim != 4 or vel.shape[-1] != 3:
        raise GeometryError(f"bounds: velocity must have shape (F, K, N, 3), got {vel.shape}")
    f, k, n = vel.shape[:3]
    start = np.asarray(start, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    for name, arr, shape in (("start", start, (f, k, 3)), ("length", length, (f, k)),
                             ("valid", valid, (f, k))):
        if arr.shape != shape:
            raise GeometryError(f"bounds: {name} must have shape {shape}, got {arr.shape}")
    for name, arr in (("start", start), ("length", length), ("velocity", vel)):
        if not np.isfinite(arr).all():
            raise GeometryError(f"bounds: {name} has non-finite entries")
    if not (np.isfinite(level_step) and level_step > 0):
        raise GeometryError(f"bounds: the level step must be positive, got {level_step}")
    if not isinstance(metric, FaceMetric):
        raise GeometryError(f"bounds: metric must be a FaceMetric, got {type(metric)}")
    metric.check(k, n, "the bounded faces")
    p = resolve_params(params)
    w = None if metric.arc is None else metric.arc[None]
    proj = cs.project_to_curves(vel, tol=p.projection_tol, name="bounds: velocity", w=w)
    return BoundInputs(start, np.ascontiguousarray(proj), length, valid, float(level_step),
                       metric)


def _faces_inputs(faces: Sequence[Face], weights, params) -> BoundInputs:
    faces = _check_faces(faces, "bounds")
    for i, f in enumerate(faces):
        if f.partial_levels.any():
            k = int(np.flatnonzero(f.partial_levels)[0])
            raise GeometryError(
                f"bounds: {_face_name(f, i)} has partial levels (level {k + 1} of "
                f"{f.n_levels} has bridged samples, Face.sample_valid): the lower bounds "
                f"compare every sample and do not hold for distances on the samples valid in "
                f"both faces; compute the exact distances (pairwise_distances)")
    metric = resolve_metric(weights, faces[0].n_levels, faces[0].n_samples)
    return bound_inputs(np.stack([f.start for f in faces]), np.stack([f.velocity for f in faces]),
                        np.stack([f.length for f in faces]),
                        np.stack([np.asarray(f.valid, dtype=bool) for f in faces]),
                        level_step(faces[0]), metric, params)


def _indices(idx, n: int, name: str) -> np.ndarray:
    out = np.arange(n) if idx is None else np.asarray(idx, dtype=np.int64).ravel()
    if out.size and (out.min() < 0 or out.max() >= n):
        raise GeometryError(f"bounds: {name} must index the {n} faces")
    return out


def _check_common(inp: BoundInputs, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Levels valid in both faces per pair, (R, C) float counts; GeometryError on a pair of
    distinct faces with none."""
    m = inp.valid.astype(np.float64)
    common = m[rows] @ m[cols].T
    off = rows[:, None] != cols[None, :]
    bad = off & (common < 0.5)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise GeometryError(f"bounds: faces {int(rows[r])} and {int(cols[c])} have no level "
                            "valid in both")
    return common


def _part_features(inp: BoundInputs):
    """Per part: features (F, K, d) centred per level, and the level weights (K,)."""
    metric = inp.metric
    f, k, n = inp.velocity.shape[:3]
    ws = np.full((k, n), cs.TWO_PI / n) if metric.arc is None else metric.arc * (cs.TWO_PI / n)
    parts = (inp.start,
             (inp.velocity * np.sqrt(ws)[None, :, :, None]).reshape(f, k, 3 * n),
             inp.length[:, :, None])
    out = []
    for i, x in enumerate(parts):
        # any vector common to all faces may be subtracted from a level's features: the
        # differences do not change, and the dot products lose less to rounding
        out.append((x - x.mean(axis=0, keepdims=True), metric.level[i]))
    return out


def chord_bounds(inputs: BoundInputs, rows=None, cols=None, block: int = 1024) -> np.ndarray:
    """Chord lower bound of ``d_H`` for a block of face pairs, by matrix products.

    Per part, over the levels valid in both faces ``a, b`` (masks ``m``):
    ``sum_k lv_k m_ak m_bk |x_ak - x_bk|^2 = Q_a . M_b + M_a . Q_b - 2 Y_a . Y_b`` with
    ``Y = sqrt(lv) m x`` (flattened over levels), ``Q_k = lv_k m_k |x_k|^2`` and ``M = m``; the
    velocity features are ``sqrt(w_k(s) 2 pi / N) v_k(s)``. Each part is rescaled as the exact
    distance rescales it when a level is missing (``full / valid`` weight, ``valid = (M lv)
    . M``).

    Parameters
    ----------
    inputs : BoundInputs
    rows, cols : (R,), (C,) int, optional
        Faces of the block (default: all).
    block : int
        Rows per matrix product (a memory bound: ``block x C`` doubles per part).

    Returns
    -------
    (R, C) float
        The bound, in the units of ``d_H``; 0 where ``rows[r] == cols[c]``.
    """
    n_faces = inputs.n_faces
    rows = _indices(rows, n_faces, "rows")
    cols = _indices(cols, n_faces, "cols")
    if int(block) < 1:
        raise GeometryError("chord_bounds: block must be >= 1")
    common = _check_common(inputs, rows, cols)
    metric = inputs.metric
    coef = np.asarray(metric.weights) / np.asarray(metric.scale) ** 2
    k_levels = inputs.valid.shape[1]
    m = inputs.valid.astype(np.float64)                         # (F, K)
    total = np.zeros((len(rows), len(cols)))
    if len(rows) == 0 or len(cols) == 0:
        return total
    for p, (x, lv) in enumerate(_part_features(inputs)):
        if coef[p] == 0 or not (lv > 0).any():
            continue
        d = x.shape[-1]
        y = (np.sqrt(lv)[None, :, None] * m[:, :, None] * x).reshape(n_faces, -1)
        q = lv[None, :] * m * np.sum(x * x, axis=-1)             # (F, K)
        gamma = (k_levels * d + 2 * k_levels) * _EPS
        gamma = gamma / (1.0 - gamma)
        qsum = q.sum(axis=1)
        yc = y[cols]
        qc, mc = q[cols], m[cols]
        for s in range(0, len(rows), int(block)):
            r = rows[s:s + int(block)]
            sq = q[r] @ mc.T + m[r] @ qc.T - 2.0 * (y[r] @ yc.T)
            # worst-case rounding of the three products (each term is bounded by the sums of
            # Q), taken off so that the bound stays a bound in floating point
            sq -= 4.0 * gamma * (qsum[r][:, None] + qsum[cols][None, :])
            np.maximum(sq, 0.0, out=sq)
            part_common = common[s:s + int(block)]
            some_missing = part_common < k_levels - 0.5
            if some_missing.any():
                valid_w = (m[r] * lv[None, :]) @ mc.T
                with np.errstate(invalid="ignore", divide="ignore"):
                    factor = np.where(valid_w > 0, lv.sum() / np.where(valid_w > 0, valid_w,
                                                                       1.0), 0.0)
                sq = np.where(some_missing, sq * factor, sq)
            total[s:s + int(block)] += coef[p] * sq
    out = np.sqrt(inputs.level_step * total) * (1.0 - BOUND_RTOL)
    out[rows[:, None] == cols[None, :]] = 0.0
    if np.array_equal(rows, cols):
        # the products of a square block round each pair two ways: both are bounds
        np.minimum(out, out.T, out=out)
    return out


def angle_bound_parts(inputs: BoundInputs, rows=None, cols=None, workers: int = 1,
                      chunk: int = 64) -> dict[str, np.ndarray]:
    """Pointwise-angle lower bound of ``d_H`` for a block of face pairs (compiled loop), with
    its three parts.

    Parameters
    ----------
    inputs : BoundInputs
    rows, cols : (R,), (C,) int, optional
        Faces of the block (default: all).
    workers : int
        Threads, each filling chunks of `chunk` rows (the loop releases the GIL).
    chunk : int
        Rows per call of the compiled loop.

    Returns
    -------
    dict of (R, C) float
        ``total`` (the bound of ``d_H``), ``start`` and ``length`` (those parts of ``d_H``,
        exact up to rounding: they need no geodesic), ``velocity`` (a lower bound of the
        velocity part), as in `facegeo.geometry.face_space.FaceDistance`; 0 where
        ``rows[r] == cols[c]``.
    """
    from facegeo.geometry import _bound_kernels as kern

    n_faces = inputs.n_faces
    rows = _indices(rows, n_faces, "rows")
    cols = _indices(cols, n_faces, "cols")
    if int(workers) < 1 or int(chunk) < 1:
        raise GeometryError("angle_bounds: workers and chunk must be >= 1")
    _check_common(inputs, rows, cols)
    metric = inputs.metric
    k_levels, n = inputs.velocity.shape[1:3]
    coef = np.asarray(metric.weights) / np.asarray(metric.scale) ** 2
    level = np.array(metric.level, dtype=np.float64, order="C")
    full = level.sum(axis=1)
    ws = (np.full((k_levels, n), cs.TWO_PI / n) if metric.arc is None
          else np.array(metric.arc * (cs.TWO_PI / n), dtype=np.float64, order="C"))
    valid = np.ascontiguousarray(inputs.valid.astype(np.uint8))
    start = np.ascontiguousarray(inputs.start)
    length = np.ascontiguousarray(inputs.length)
    # a square block over the same faces: each pair once, then mirrored
    upper = bool(np.array_equal(rows, cols))
    sums = (np.zeros if upper else np.empty)((len(rows), len(cols), 3))
    spans = [(s, min(s + int(chunk), len(rows))) for s in range(0, len(rows), int(chunk))]
    cols_c = np.ascontiguousarray(cols)

    def run(span):
        s, e = span
        kern.angle_bound_block(inputs.velocity, start, length, valid,
                               np.ascontiguousarray(rows[s:e]), cols_c, level, full, ws,
                               int(s), upper, sums[s:e])

    if int(workers) == 1 or len(spans) <= 1:
        for span in spans:
            run(span)
    else:
        with ThreadPoolExecutor(max_workers=int(workers)) as pool:
            list(pool.map(run, spans))
    if upper:
        sums += np.transpose(sums, (1, 0, 2))
    dl = inputs.level_step
    total = np.sqrt(dl * (coef[0] * sums[..., 0] + coef[1] * sums[..., 1]
                          + coef[2] * sums[..., 2])) * (1.0 - BOUND_RTOL)
    return {"total": total, "start": np.sqrt(dl * sums[..., 0]),
            "velocity": np.sqrt(dl * sums[..., 1]) * (1.0 - BOUND_RTOL),
            "length": np.sqrt(dl * sums[..., 2])}


def angle_bounds(inputs: BoundInputs, rows=None, cols=None, workers: int = 1,
                 chunk: int = 64) -> np.ndarray:
    """Pointwise-angle lower bound of ``d_H`` for a block of face pairs: the ``total`` of
    `angle_bound_parts` (same parameters), (R, C) float."""
    return angle_bound_parts(inputs, rows, cols, workers, chunk)["total"]


def lower_bounds(faces: Sequence[Face], rows=None, cols=None, weights=DEFAULT_WEIGHTS, *,
                 kind: str = "angle", params=None, workers: int = 1) -> np.ndarray:
    """A lower bound of ``d_H`` under `weights` for every pair of a block of `faces`.

    Parameters
    ----------
    faces : sequence of Face
        All with the same levels, ``K`` and ``N``.
    rows, cols : sequence of int, optional
        The block (default: all faces).
    weights : (W_p, W_v, W_l) or FaceMetric
        As in `facegeo.geometry.face_space.pairwise_distances`.
    kind : {"angle", "chord"}
        The pointwise-angle bound (tight) or the chord bound (matrix products, weaker).
    params : GeodesicParams or dict, optional
        The exact distance's parameters (their closure tolerance).
    workers : int
        Threads of the angle bound.

    Returns
    -------
    (R, C) float
        ``<= pairwise_distances(faces, rows, cols, weights).total`` entry by entry.
    """
    if kind not in KINDS:
        raise GeometryError(f"lower_bounds: kind must be one of {KINDS}, got {kind!r}")
    inp = _faces_inputs(faces, weights, params)
    if kind == "chord":
        return chord_bounds(inp, rows, cols)
    return angle_bounds(inp, rows, cols, workers=workers)
