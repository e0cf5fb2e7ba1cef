"""Karcher (intrinsic) means of faces in H (docs/method.md section 5, the paper's Algorithm 3).

``V(mu) = sum_i d_H(mu, S_i)^2``. Gradient search: ``mu_0 = S_1``; at each step take
``f_i in T_mu H``, the initial velocity of the geodesic from ``mu`` to ``S_i`` with
``|f_i| = d_H(mu, S_i)`` (straight lines for ``p`` and ``l``, the shooting vector of the
straightened path for ``v``); ``g = sum_i f_i``; move for time ``epsilon <= 1/n`` along the
geodesic from ``mu`` with velocity ``g``; until ``|g|`` is small. ``V`` falls at every accepted
step (a step that would raise it is halved). Only a local minimiser is guaranteed.

Under a `facegeo.geometry.face_space.FaceMetric` the curve geodesics, shooting vectors and exponential
maps of level ``k`` use its weights ``w_k(s)``, and ``V`` and ``|g|`` its level and part
weights. The Riemannian gradient of ``V`` in each part is the sum of the shooting vectors
whatever the level and part weights (they multiply both the differential and the metric), so
those weights change the stopping rule and ``V`` but not the direction; a part with weight 0
still moves to its own (unweighted) mean instead of staying where ``mu_0`` put it.

Partial levels (``Face.sample_valid``, docs/method.md section 7): the mean has every sample.
The curve geodesic from ``mu`` to a face at a partial level is `curve_space.masked_geodesic` on
the face's valid samples, its squared length renormalised as in
`facegeo.geometry.face_space.distance`, so ``V`` is the sum of the masked distances. In the
gradient, a mean sample uses the faces valid there: each face's shooting vector is set to 0
at its invalid samples, each sample's sum is scaled by ``n`` over the number of faces valid
at it, and the field is projected back onto ``T_mu C`` (the masks break its closure); a step
that would raise ``V`` is halved, as always. A face's length at its partial levels does not
count (as in the distance), so the mean's length there is the mean of the others'. A sample
no face has is invalid in the mean.

Pure numpy: arrays in, arrays out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from facegeo.geometry.curve_space import GeodesicParams, resolve_params
from facegeo.core.errors import GeometryError
from facegeo.geometry.face import Face, fill_missing
from facegeo.core.tolerances import CURVE_LOG_TOL

__all__ = ["KarcherResult", "karcher_mean", "variance"]

#: Stop when |g| / n <= KARCHER_TOL * sqrt(V / n) (the mean shooting vector is small against
#: the root-mean-square distance).
KARCHER_TOL = 1e-4


@dataclass
class KarcherResult:
    """Result of `karcher_mean`.

    Attributes
    ----------
    mean : Face
        The Karcher mean (levels of the first face; ``points`` reconstructed).
    variance : (I + 1,) float
        ``V(mu)`` at each accepted iterate (``mu_0 = S_1`` first); non-increasing.
    gradient_norm : (I + 1,) float
        ``|g|`` at each accepted iterate (weighted H norm).
    distances : (n,) float
        ``d_H(mean, S_i)``.
    iterations : int
        Accepted steps.
    converged : bool
        Stopped on the gradient norm (not on the iteration cap or a step that could not lower
        ``V``).
    step : float
        The step ``epsilon`` at the end (``1 / n`` unless halved).
    weights : (float, float, float)
    metric : FaceMetric
    """

    mean: Face
    variance: np.ndarray
    gradient_norm: np.ndarray
    distances: np.ndarray
    iterations: int
    converged: bool
    step: float
    weights: tuple[float, float, float]
    metric: fs.FaceMetric | None = None


def _arc(metric: fs.FaceMetric, n: int):
    """The metric's curve weights broadcast over `n` faces, (n, K, N), or None."""
    if metric.arc is None:
        return None
    return np.broadcast_to(metric.arc, (n,) + metric.arc.shape)


def _sample_masks(faces: list[Face]) -> np.ndarray | None:
    """Valid samples (n, K, N) bool at the faces' partial levels (True elsewhere), or None
    when no face has a partial level."""
    if not any(f.partial_levels.any() for f in faces):
        return None
    return np.stack([np.where(f.partial_levels[:, None], f.sample_mask(), True) for f in faces])


def _logs(mu: Face, faces: list[Face], params: GeodesicParams, metric: fs.FaceMetric,
          mask=None):
    """Shooting data from `mu` to every face: (du (n, K, 3), dv (n, K, N, 3), dl (n, K),
    curve distances (n, K)); `mask` (n, K, N): the faces' valid samples (partial levels go
    through `curve_space.masked_geodesic`, their distances renormalised)."""
    n = len(faces)
    vel = np.stack([f.velocity for f in faces])
    base = np.broadcast_to(mu.velocity, vel.shape)
    du = np.stack([f.start for f in faces]) - mu.start[None]
    dl = np.stack([f.length for f in faces]) - mu.length[None]
    if mask is None:
        res = cs.geodesic(base, vel, params=params, names=("mean velocity", "face velocity"),
                          w=_arc(metric, n))
        return du, res.shooting_vector(), dl, res.length.reshape(n, -1)
    k_levels, n_samples = vel.shape[1], vel.shape[2]
    flat_mask = mask.reshape(-1, n_samples)
    part = ~flat_mask.all(axis=-1)
    flat_vel = vel.reshape(-1, n_samples, 3)
    flat_base = np.ascontiguousarray(base).reshape(-1, n_samples, 3)
    arc = None if metric.arc is None else np.broadcast_to(
        metric.arc, (n,) + metric.arc.shape).reshape(-1, n_samples)
    dv = np.empty(flat_vel.shape)
    dc = np.empty(len(flat_vel))
    plain = np.flatnonzero(~part)
    if len(plain):
        res = cs.geodesic(flat_base[plain], flat_vel[plain], params=params,
                          names=("mean velocity", "face velocity"),
                          w=None if arc is None else arc[plain])
        dv[plain], dc[plain] = res.shooting_vector(), res.length
    masked = np.flatnonzero(part)
    if len(masked):
        w = None if arc is None else arc[masked]
        res = cs.masked_geodesic(flat_base[masked], flat_vel[masked], flat_mask[masked], w,
                                 params=params, names=("mean velocity", "face velocity"))
        _, factor = cs.masked_weights(w, flat_mask[masked], n_samples)
        dv[masked], dc[masked] = res.shooting_vector(), res.length * np.sqrt(factor)
    return du, dv.reshape(vel.shape), dl, dc.reshape(n, k_levels)


def _sq_dist(dlam: float, coef: np.ndarray, du, dc, dl) -> np.ndarray:
    """Squared H distances (n,) from the parts: du (n, K, 3), dc (n, K), dl (n, K); coef
    (3, K) or per face (n, 3, K) (`face_space.effective_coefficients`: 0 at missing
    levels)."""
    c0, c1, c2 = coef[..., 0, :], coef[..., 1, :], coef[..., 2, :]
    return dlam * (np.sum(c0 * np.sum(du ** 2, axis=-1), axis=-1)
                   + np.sum(c1 * np.where(c1 > 0, dc, 0.0) ** 2, axis=-1)
                   + np.sum(c2 * dl ** 2, axis=-1))


def _masks(faces: list[Face]) -> np.ndarray:
    """(n, K) bool: the levels each face has."""
    return np.stack([np.asarray(f.valid, dtype=bool) for f in faces])


def _length_masks(faces: list[Face], use: np.ndarray) -> np.ndarray | None:
    """(n, K) the levels whose length term counts: `use` less the faces' partial levels
    (their length holds a bridge's), or None without partial levels."""
    partial = np.stack([f.partial_levels for f in faces])
    return use & ~partial if partial.any() else None


def _norm2(dlam: float, coef: np.ndarray, arc, du, dv, dl) -> np.ndarray:
    """Squared H norm of tangent vectors (m, K, ...) -> (m,) under the metric."""
    return dlam * (np.sum(coef[0] * np.sum(du ** 2, axis=-1), axis=-1)
                   + np.sum(coef[1] * cs.inner(dv, dv, arc), axis=-1)
                   + np.sum(coef[2] * dl ** 2, axis=-1))


def variance(mu: Face, faces: Sequence[Face], weights=fs.DEFAULT_WEIGHTS, *,
             params=None) -> float:
    """``V(mu) = sum_i d_H(mu, S_i)^2`` (all curve pairs in one batched call); `weights`:
    three part weights or a `FaceMetric`."""
    faces = list(faces)
    p = resolve_params(params, GeodesicParams().tol)
    m = fs.resolve_metric(weights, mu.n_levels, mu.n_samples)
    vel = np.stack([f.velocity for f in faces])
    mask = _sample_masks(faces)
    if mask is None:
        dc = cs.distance(np.broadcast_to(mu.velocity, vel.shape), vel, params=p,
                         w=_arc(m, len(faces)))
    else:
        dc = _logs(mu, faces, p, m, mask)[3]
    du = np.stack([f.start for f in faces]) - mu.start[None]
    dl = np.stack([f.length for f in faces]) - mu.length[None]
    use = _masks(faces) & np.asarray(mu.valid, bool)[None]
    coef = fs.effective_coefficients(m, use, _length_masks(faces, use))
    return float(_sq_dist(fs.level_step(mu), coef, du, dc, dl).sum())


def karcher_mean(faces: Sequence[Face], weights=fs.DEFAULT_WEIGHTS, *, step: float | None = None,
                 tol: float = KARCHER_TOL, max_iter: int = 30, max_halvings: int = 8,
                 exp_steps: int = 20, params=None) -> KarcherResult:
    """Karcher mean of faces in H by gradient search (Algorithm 3).

    Parameters
    ----------
    faces : sequence of Face
        ``n >= 1`` faces with the same levels, ``K`` and ``N``.
    weights : (w_p, w_v, w_l) or FaceMetric
        Weights of the metric's three terms (start mm, velocity rad, length mm), or a whole
        metric (level, sample and part weights).
    step : float, optional
        ``epsilon``, at most ``1 / n`` (the default).
    tol : float
        Stop when ``|g| / n <= tol * sqrt(V / n)``.
    max_iter : int
        Most accepted steps.
    max_halvings : int
        Most halvings of ``epsilon`` in one step when ``V`` would rise.
    exp_steps : int
        Steps of the exponential map of C.
    params : GeodesicParams or dict, optional
        Path straightening (default tolerance ``CURVE_LOG_TOL``: the shooting vectors need it).

    Returns
    -------
    KarcherResult
    """
    faces = list(faces)
    if not faces:
        raise GeometryError("karcher_mean: no faces")
    for i, f in enumerate(faces[1:], start=1):
        fs.check_compatible(faces[0], f, fs._face_name(faces[0], 0), fs._face_name(f, i))
    n = len(faces)
    metric = fs.resolve_metric(weights, faces[0].n_levels, faces[0].n_samples)
    w = metric.weights
    valid = _masks(faces)
    if not valid.any():
        raise GeometryError("karcher_mean: every level is missing in every face")
    # a level missing in every face (a subject whose scans all stop short of it) is missing
    # in the mean: no face pulls on it, so its placeholder is filled again at the end
    # per face: its levels' factors in d^2 (0 where it misses a level, the others rescaled);
    # the gradient of V in each part at level k sums f_i weighted by the face's factor over
    # the metric's own (1 when every level is valid)
    coef = fs.effective_coefficients(metric, valid, _length_masks(faces, valid))  # (n, 3, K)
    base = metric.coefficients()
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(base > 0, coef / np.where(base > 0, base, 1.0),
                       valid[:, None, :].astype(float))            # (n, 3, K)
    all_valid = bool(valid.all())
    arc = None if metric.arc is None else metric.arc[None]
    eps = 1.0 / n if step is None else float(step)
    if not (0.0 < eps <= 1.0 / n + 1e-15):
        raise GeometryError(f"karcher_mean: step must lie in (0, 1/n] = (0, {1.0 / n:g}], "
                            f"got {step}")
    p = resolve_params(params, CURVE_LOG_TOL)
    dlam = fs.level_step(faces[0])

    first = faces[0]
    mu = Face(levels=first.levels.copy(), start=first.start.copy(),
              velocity=first.velocity.copy(), length=first.length.copy())
    masked = _sample_masks(faces)                                # (n, K, N) or None
    if masked is not None:
        # a mean sample uses the faces valid there (module docstring)
        count = masked.sum(axis=0)                                  # (K, N)
        sample_scale = np.where(masked, n / np.maximum(count, 1)[None], 0.0)
    du, dv, dl, dc = _logs(mu, faces, p, metric, masked)
    d2 = _sq_dist(dlam, coef, du, dc, dl)
    var = float(d2.sum())
    def grad(du, dv, dl):
        if masked is not None:
            gv = (rel[:, 1, :, None, None] * sample_scale[..., None] * dv).sum(axis=0)
            gv = cs.project_tangent(mu.velocity, gv, w=metric.arc)
            return ((rel[:, 0, :, None] * du).sum(axis=0), gv, (rel[:, 2] * dl).sum(axis=0))
        if all_valid:
            return du.sum(axis=0), dv.sum(axis=0), dl.sum(axis=0)
        return ((rel[:, 0, :, None] * du).sum(axis=0), (rel[:, 1, :, None, None] * dv).sum(axis=0),
                (rel[:, 2] * dl).sum(axis=0))

    g = grad(du, dv, dl)
    gnorm = math.sqrt(max(float(_norm2(dlam, base, arc, g[0][None], g[1][None],
                                       g[2][None])[0]), 0.0))
    variances, gnorms = [var], [gnorm]
    converged = False
    iterations = 0
    while True:
        if gnorm / n <= tol * math.sqrt(var / n) or var == 0.0:
            converged = True
            break
        if iterations >= max_iter:
            break
        accepted = False
        for _ in range(max_halvings + 1):
            cand = Face(levels=mu.levels.copy(), start=mu.start + eps * g[0],
                        velocity=cs.exp_map(mu.velocity, eps * g[1], n_steps=exp_steps,
                                            w=metric.arc),
                        length=mu.length + eps * g[2])
            c_du, c_dv, c_dl, c_dc = _logs(cand, faces, p, metric, masked)
            c_d2 = _sq_dist(dlam, coef, c_du, c_dc, c_dl)
            c_var = float(c_d2.sum())
            if c_var < var:
                accepted = True
                break
            eps *= 0.5
        if not accepted:
            break
        mu, du, dv, dl, dc, d2, var = cand, c_du, c_dv, c_dl, c_dc, c_d2, c_var
        g = grad(du, dv, dl)
        gnorm = math.sqrt(max(float(_norm2(dlam, base, arc, g[0][None], g[1][None],
                                           g[2][None])[0]), 0.0))
        iterations += 1
        variances.append(var)
        gnorms.append(gnorm)
    mu.valid = valid.any(axis=0)
    if not mu.valid.all():
        mu.start, mu.velocity, mu.length = fill_missing(mu.valid, mu.start, mu.velocity,
                                                        mu.length)
    if masked is not None:
        mu.sample_valid = count > 0
    mu.points = mu.curve_points()
    names = [f.attrs.get("scan_id") for f in faces if f.attrs and "scan_id" in f.attrs]
    mu.attrs = {"karcher_mean": {"n_faces": n, "members": names, "iterations": iterations,
                                 "converged": converged, "variance": var,
                                 "weights": list(w), "metric": metric.name, "step": eps,
                                 "geodesic": {"T": p.T, "tol": p.tol}}}
    return KarcherResult(mean=mu, variance=np.array(variances), gradient_norm=np.array(gnorms),
                         distances=np.sqrt(d2), iterations=iterations, converged=converged,
                         step=eps, weights=w, metric=metric)
