"""The space C of closed curves on the unit sphere, and its geodesics (docs/method.md section 3).

A curve is stored by its velocity function sampled at ``N`` points, an array ``v`` of shape
``(..., N, 3)`` of unit vectors with ``sum_i v_i = 0`` (closure). Every function here is
batched over any number of leading axes: arrays in, arrays out, pure numpy (the hot loops of
`geodesic` are compiled with numba in `facegeo.geometry._curve_kernels`).

Conventions
-----------
- Samples ``s_i = 2 pi i / N``; integrals over ``s`` are ``(2 pi / N) sum_i``.
- Inner product ``<f, g> = (2 pi / N) sum_i f_i . g_i``; norms are L2 norms over ``s``
  (radians times ``sqrt(2 pi)`` scale: a rigid rotation of every sample by ``theta`` has norm
  ``theta sqrt(2 pi)``).
- ``T_v C = {f : f_i . v_i = 0, sum_i f_i = 0}``.

Weighted metric (docs/method.md section 7, ours): every function that depends on the metric takes
optional per-sample weights ``w`` (``(..., N)``, positive, broadcast against the curves'
leading axes; None means ``w = 1``, the paper's metric). ``<f, g>_w = (2 pi / N) sum_i w_i f_i .
g_i``. C itself does not change (closure is ``sum_i v_i = 0``, unweighted), but its normal space
does: the w-gradient of the closure constraint ``int v . e_j ds`` is ``b_j / w`` (not ``b_j``),
so the w-orthogonal projection onto ``T_v C`` removes ``sum_j c_j b_j / w`` with ``c`` solving
``sum_k <b_j / w, b_k / w>_w c_k = <f, b_j>`` (Gram matrix ``int (I - v v^T) / w ds``), and the
projection onto C steps along the same directions. ``w = 1`` gives the paper's formulas (and
the same floating-point results). Scaling ``w`` by a constant scales every squared norm and
leaves geodesics unchanged.

Path straightening (`geodesic`) follows docs/method.md section 3 with these choices (ours):

- Energy and length are measured with pointwise great-circle angles:
  ``E = (T / 2) sum_tau ||angle(phi_{tau-1}, phi_tau)||^2``, ``d = sum_tau ||angle||``.
- Velocities are ``-T log_{phi_tau}(phi_{tau-1})`` (the projected chord of docs/method.md, with
  length ``theta`` instead of ``sin theta``).
- The transport ``P_tau`` first transports each sample exactly along its great circle, then
  projects onto ``T C`` and rescales; and the covariant integral ``u`` is accumulated from the
  velocity's jumps between consecutive steps (the L2 gradient of the discrete energy) rather
  than from the velocities themselves. In R^n both give the same ``w`` exactly; on C the
  method's literal form has a fixed point a little off the critical point of the discrete
  energy (on facial curves it stalled up to 0.07% long, with ``-w`` no longer a descent
  direction), ours stops exactly where the discrete gradient vanishes.
- Momentum (``GeodesicParams.momentum``, on by default) accelerates the slow pairs.
- Each pair stops on its own: squared gradient norm below ``tol``, or no halved step lowers
  the energy, or ``max_iter``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from facegeo.core.errors import GeometryError
from facegeo.core.tolerances import CLOSURE_TOL, CURVE_GEODESIC_TOL, CURVE_LOG_TOL, ON_CURVE_CHECK_TOL

TWO_PI = 2.0 * math.pi

__all__ = [
    "CurveGeodesic",
    "GeodesicParams",
    "check_curves",
    "check_weights",
    "close_with_free_samples",
    "masked_distance",
    "masked_geodesic",
    "masked_weights",
    "distance",
    "exp_map",
    "geodesic",
    "inner",
    "log_map",
    "norm",
    "parallel_transport",
    "path_energy",
    "path_length",
    "project_pointwise",
    "project_tangent",
    "project_to_curves",
    "shooting_vector",
    "sphere_angle",
    "sphere_exp",
    "sphere_log",
]


# --------------------------------------------------------------------------------------------
# validation helpers

def _as_curves(v, name: str) -> np.ndarray:
    """`v` as a float64 array of shape (..., N, 3) with N >= 3 and finite entries."""
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-1] != 3:
        raise GeometryError(f"{name} must have shape (..., N, 3), got {arr.shape}")
    if arr.shape[-2] < 3:
        raise GeometryError(f"{name} needs at least 3 samples per curve, got {arr.shape[-2]}")
    if not np.isfinite(arr).all():
        raise GeometryError(f"{name} has non-finite entries")
    return arr


def _same_shape(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape != b.shape:
        raise GeometryError(f"{name_a} and {name_b} must have the same shape, "
                            f"got {a.shape} and {b.shape}")


def check_curves(v, name: str = "v", tol: float = ON_CURVE_CHECK_TOL) -> np.ndarray:
    """Check that `v` lies on C to within `tol` and return it as float64.

    Parameters
    ----------
    v : (..., N, 3) float
        Velocity samples.
    name : str
        Name of the array, for error messages.
    tol : float
        Largest allowed ``| |v_i| - 1 |`` and ``|sum_i v_i| / N``.

    Raises
    ------
    GeometryError
        When the shape is wrong, an entry is not finite, a sample is not a unit vector or a
        curve is not closed.
    """
    arr = _as_curves(v, name)
    dev = np.abs(np.linalg.norm(arr, axis=-1) - 1.0)
    if dev.size and dev.max() > tol:
        idx = np.unravel_index(int(np.argmax(dev)), dev.shape)
        raise GeometryError(f"{name}: sample {idx} is not a unit vector "
                            f"(| |v| - 1 | = {dev.max():.3g} > {tol:g})")
    closure = np.linalg.norm(arr.mean(axis=-2), axis=-1)
    if closure.size and closure.max() > tol:
        idx = np.unravel_index(int(np.argmax(closure)), closure.shape)
        raise GeometryError(f"{name}: curve {idx} is not closed "
                            f"(|sum v| / N = {closure.max():.3g} > {tol:g}); "
                            "project it with project_to_curves first")
    return arr


# --------------------------------------------------------------------------------------------
# the Riemannian structure of C

def check_weights(w, n: int, name: str = "w") -> np.ndarray | None:
    """Per-sample weights of the metric of C as a float64 array (..., N), or None for ``w = 1``.

    Raises
    ------
    GeometryError
        When `w` does not end in ``N`` samples, or has an entry that is not finite and > 0.
    """
    if w is None:
        return None
    arr = np.asarray(w, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise GeometryError(f"{name} must have shape (..., {n}) (one weight per sample), "
                            f"got {arr.shape}")
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0)).ravel())[0]
        raise GeometryError(f"{name}: weights of the metric of C must be finite and > 0 "
                            f"(entry {bad} is {arr.ravel()[bad]!r})")
    return arr


def masked_weights(w, mask, n: int | None = None,
                   small: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positive weights that stand for ``w m`` (``m = mask``, 0 at invalid samples), and the
    factor that renormalises a squared distance on the valid samples as missing levels are
    renormalised (docs/method.md section 7).

    The w-normal space of C (``b_j / w``) needs ``w > 0``, so the invalid samples get
    ``small`` times their weight (`facegeo.core.tolerances.PARTIAL_SAMPLE_WEIGHT`): these are
    the weights `masked_geodesic` reports and projects with, and straightens under where the
    limit ``small -> 0`` has no closed form. ``factor = int w ds / int w m ds``.

    Parameters
    ----------
    w : (..., N) float or None
        The metric's own weights (None: 1).
    mask : (..., N) bool
        Samples valid in both curves; each row needs one True.
    n : int, optional
        ``N`` (default: the mask's last axis).
    small : float, optional
        Relative weight of an invalid sample (default ``PARTIAL_SAMPLE_WEIGHT``).

    Returns
    -------
    weights : (..., N) float
        ``w`` at valid samples, ``small w`` at invalid ones (writable, C order).
    factor : (...,) float
        ``int w ds / int w m ds``, >= 1.
    """
    from facegeo.core.tolerances import PARTIAL_SAMPLE_WEIGHT

    mask = np.asarray(mask, dtype=bool)
    n = mask.shape[-1] if n is None else int(n)
    base = np.ones(mask.shape) if w is None else np.broadcast_to(
        check_weights(w, n), mask.shape)
    if not mask.any(axis=-1).all():
        raise GeometryError("masked weights: a curve pair has no sample valid in both")
    eps = PARTIAL_SAMPLE_WEIGHT if small is None else float(small)
    weights = np.array(np.where(mask, base, eps * base), dtype=np.float64, order="C")
    factor = base.sum(axis=-1) / np.where(mask, base, 0.0).sum(axis=-1)
    return weights, factor


def close_with_free_samples(v, mask, tol: float = CLOSURE_TOL, max_iter: int = 60
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Close curves by moving only their invalid samples (``mask`` False), as little as
    possible: ``u_i = (v_i + lam) / |v_i + lam|`` at the free samples, with ``lam`` (3,)
    found by damped Newton so that ``sum_i u_i = 0`` (the free samples' sum must reach
    ``-sum`` of the fixed ones; it can when that is shorter than their count, which needs
    two free samples at least).

    Parameters
    ----------
    v : (B, N, 3) float
        Unit samples.
    mask : (B, N) bool
        The fixed samples.

    Returns
    -------
    closed : (B, N, 3) float
        The curves, closed to ``|sum v| / N <= tol`` where `ok`.
    ok : (B,) bool
        Which curves could be closed.
    """
    v = np.array(v, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    n = v.shape[-2]
    free = ~mask
    target = -np.where(mask[..., None], v, 0.0).sum(axis=-2)         # (B, 3)
    n_free = free.sum(axis=-1)
    ok = (n_free >= 2) & (np.linalg.norm(target, axis=-1) < n_free * (1.0 - 1e-6))
    lam = np.zeros(target.shape)

    def residual(lam_):
        q = v + lam_[:, None, :]
        r = np.linalg.norm(q, axis=-1, keepdims=True)
        u = np.where(free[..., None], q / np.where(r > 1e-300, r, 1.0), 0.0)
        return u.sum(axis=-2) - target, u, r

    res, u, r = residual(lam)
    err = np.linalg.norm(res, axis=-1) / n
    active = ok & (err > tol)
    for _ in range(max_iter):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        uu, rr = u[idx], r[idx]
        # d u_i / d lam = (I - u_i u_i^T) / |v_i + lam| at the free samples
        inv_r = np.where(free[idx], 1.0 / rr[..., 0], 0.0)
        jac = (inv_r.sum(axis=-1)[:, None, None] * np.eye(3)
               - np.einsum("bi,bij,bik->bjk", inv_r, uu, uu))
        try:
            step = -np.linalg.solve(jac + 1e-12 * np.eye(3), res[idx][..., None])[..., 0]
        except np.linalg.LinAlgError:
            ok[idx] = False
            break
        alpha = np.ones(len(idx))
        done = np.zeros(len(idx), dtype=bool)
        for _halving in range(30):
            trial = lam[idx] + alpha[:, None] * step
            q = v[idx] + trial[:, None, :]
            rq = np.linalg.norm(q, axis=-1, keepdims=True)
            uq = np.where(free[idx][..., None], q / np.where(rq > 1e-300, rq, 1.0), 0.0)
            e_new = np.linalg.norm(uq.sum(axis=-2) - target[idx], axis=-1) / n
            better = (e_new < err[idx]) & ~done
            lam[idx[better]] = trial[better]
            err[idx[better]] = e_new[better]
            done |= better
            if done.all():
                break
            alpha[~done] *= 0.5
        ok[idx[~done]] = False
        res, u, r = residual(lam)
        active = ok & (err > tol)
    ok &= err <= tol
    closed = np.where(free[..., None], u, v)
    return closed, ok


def inner(f, g, w=None) -> np.ndarray:
    """Inner product ``<f, g>_w = (2 pi / N) sum_i w_i f_i . g_i`` (``w = 1``: L2).

    Parameters
    ----------
    f, g : (..., N, 3) float
        Fields along curves (broadcastable).
    w : (..., N) float, optional
        Per-sample weights (default 1).

    Returns
    -------
    (...,) float
    """
    f = np.asarray(f, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    n = f.shape[-2]
    if w is None:
        return np.einsum("...ij,...ij->...", f, g) * (TWO_PI / n)
    w = check_weights(w, n)
    return np.sum(w * np.sum(f * g, axis=-1), axis=-1) * (TWO_PI / n)


def norm(f, w=None) -> np.ndarray:
    """Norm ``sqrt(<f, f>_w)``, (...,) float, for fields `f` of shape (..., N, 3)."""
    return np.sqrt(np.maximum(inner(f, f, w), 0.0))


def project_pointwise(v, f) -> np.ndarray:
    """Remove from `f` its component along `v`, sample by sample: ``f - (f . v) v``.

    Parameters
    ----------
    v : (..., N, 3) float
        Unit vectors.
    f : (..., N, 3) float

    Returns
    -------
    (..., N, 3) float
    """
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    return f - np.sum(f * v, axis=-1, keepdims=True) * v


def _gram(v: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """``J / (2 pi) = I - (1/N) sum_i v_i v_i^T``, (..., 3, 3): the Gram matrix of the normal
    basis ``b_j = e_j - (e_j . v) v`` divided by ``2 pi`` (exact for unit `v`). With weights:
    ``(1/N) sum_i (I - v_i v_i^T) / w_i``, the w-Gram matrix of the w-normal basis ``b_j / w``."""
    n = v.shape[-2]
    if w is None:
        return np.eye(3) - np.einsum("...ij,...ik->...jk", v, v) / n
    wi = 1.0 / w
    return (np.sum(wi, axis=-1)[..., None, None] * np.eye(3)
            - np.einsum("...i,...ij,...ik->...jk", wi, v, v)) / n


def _normal_field(v: np.ndarray, c: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """``sum_j c_j b_j / w = (c - (c . v) v) / w`` pointwise; c (..., 3)."""
    field = project_pointwise(v, np.broadcast_to(c[..., None, :], v.shape))
    return field if w is None else field / w[..., None]


def _solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the batched 3 x 3 systems ``a x = b``; a (..., 3, 3), b (..., 3)."""
    return np.linalg.solve(a, b[..., None])[..., 0]


def project_tangent(v, f, w=None) -> np.ndarray:
    """Orthogonal projection (for ``<., .>_w``) of the field `f` onto ``T_v C``.

    First ``f <- f - (f . v) v`` pointwise, then the normal part spanned by
    ``b_j / w`` (``b_j = e_j - (e_j . v) v``) is removed by solving
    ``sum_k <b_j / w, b_k / w>_w c_k = <f, b_j / w>_w = int f_j ds``. Since
    ``sum_j c_j b_j(s) = c - (c . v(s)) v(s)``, the correction is a constant vector ``c``
    projected pointwise and divided by ``w``. ``w = 1``: the paper's projection.

    Parameters
    ----------
    v : (..., N, 3) float
        A curve (unit vectors; closure is not required).
    f : (..., N, 3) float
        A field along `v`.
    w : (..., N) float, optional
        Per-sample weights of the metric (default 1).

    Returns
    -------
    (..., N, 3) float
        The projected field: ``f_i . v_i = 0`` and ``sum_i f_i = 0``.
    """
    v = _as_curves(v, "v")
    f = _as_curves(f, "f")
    w = check_weights(w, v.shape[-2])
    f = project_pointwise(v, f)
    if w is not None:
        w = np.broadcast_to(w, np.broadcast_shapes(w.shape, f.shape[:-1]))
        v = np.broadcast_to(v, f.shape)
    c = _solve3(_gram(v, w), f.mean(axis=-2))
    return f - _normal_field(v, c, w)


def sphere_exp(x, u) -> np.ndarray:
    """Exponential map of the unit sphere, pointwise: ``cos|u| x + sin|u| u / |u|``.

    Parameters
    ----------
    x : (..., 3) float
        Unit vectors.
    u : (..., 3) float
        Tangent vectors at `x` (``u . x = 0``), radians.

    Returns
    -------
    (..., 3) float
        Unit vectors (renormalised against rounding).
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    a = np.linalg.norm(u, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        sinc = np.where(a > 1e-300, np.sin(a) / np.where(a > 1e-300, a, 1.0), 1.0)
    y = np.cos(a) * x + sinc * u
    return y / np.linalg.norm(y, axis=-1, keepdims=True)


def sphere_angle(x, y) -> np.ndarray:
    """Great-circle angle between unit vectors, pointwise, radians in [0, pi], (...,).

    Computed as ``atan2(|x × y|, x . y)``, accurate at all angles.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return np.arctan2(np.linalg.norm(np.cross(x, y), axis=-1), np.sum(x * y, axis=-1))


def sphere_log(x, y) -> np.ndarray:
    """Inverse exponential of the unit sphere, pointwise: the tangent vector at `x` towards
    `y` with norm the angle between them.

    Parameters
    ----------
    x, y : (..., 3) float
        Unit vectors. At antipodal pairs the direction is undefined and 0 is returned.

    Returns
    -------
    (..., 3) float, radians
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    c = np.sum(x * y, axis=-1, keepdims=True)
    d = y - c * x
    s = np.linalg.norm(d, axis=-1, keepdims=True)
    theta = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-300, theta / np.where(s > 1e-300, s, 1.0), 1.0)
    return scale * d


def parallel_transport(f, v_to, v_from=None, w=None) -> np.ndarray:
    """Approximate parallel transport of tangent vectors of C (docs/method.md section 3).

    With `v_from`, each sample is first transported exactly along its great circle on S^2
    from ``v_from_i`` to ``v_to_i`` (``f - (v_to . f) / (1 + v_from . v_to) (v_from + v_to)``);
    then the field is projected onto ``T_{v_to} C`` and rescaled to the norm it had. Without
    `v_from` only the projection and rescaling are done (docs/method.md's ``P_tau``).

    Parameters
    ----------
    f : (..., N, 3) float
        Tangent vectors at `v_from`.
    v_to : (..., N, 3) float
        The curves to transport to.
    v_from : (..., N, 3) float, optional
        The curves `f` is tangent at (not antipodal to `v_to` at any sample).
    w : (..., N) float, optional
        Per-sample weights of the metric (projection and norms; default 1).

    Returns
    -------
    (..., N, 3) float
        Vectors of ``T_{v_to} C`` with the w-norm of `f` (0 where the projection vanishes).
    """
    f = _as_curves(f, "f")
    v_to = np.asarray(v_to, dtype=np.float64)
    g = f
    if v_from is not None:
        x = np.asarray(v_from, dtype=np.float64)
        c = np.sum(x * v_to, axis=-1, keepdims=True)
        k = np.sum(v_to * f, axis=-1, keepdims=True) / np.maximum(1.0 + c, 1e-12)
        g = f - k * (x + v_to)
    g = project_tangent(v_to, g, w)
    n0 = norm(f, w)
    n1 = norm(g, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(n1 > 1e-300, n0 / np.where(n1 > 1e-300, n1, 1.0), 0.0)
    return g * scale[..., None, None]


def project_to_curves(v, tol: float = CLOSURE_TOL, max_iter: int = 100,
                      name: str = "v", w=None) -> np.ndarray:
    """Project samples of ``(S^2)^N`` onto the closed-curve space C (damped Newton).

    Repeat: ``rho = (1/N) sum_i v_i``; solve ``J beta = -rho`` with the Gram matrix of the
    normal basis ``b_j``; ``v <- exp_v(alpha sum_j beta_j b_j)`` pointwise, where the step
    ``alpha`` starts at 1 and is halved, curve by curve, until ``|rho|`` falls (damping keeps
    it stable far from C); until ``|rho| <= tol``. Near C it converges quadratically.

    Parameters
    ----------
    v : (..., N, 3) float
        Velocity samples; each is normalised to a unit vector first.
    tol : float
        Closure tolerance on ``|sum_i v_i| / N``.
    max_iter : int
        Most Newton steps.
    name : str
        Name of the array, for error messages.
    w : (..., N) float, optional
        Per-sample weights of the metric: the Newton steps go along the w-normal directions
        ``b_j / w`` (default 1: along ``b_j``).

    Returns
    -------
    (..., N, 3) float
        Unit vectors with ``|sum_i v_i| / N <= tol``.

    Raises
    ------
    GeometryError
        On a bad shape, non-finite or zero samples, or when a curve cannot be closed (for
        instance when all its samples point the same way).
    """
    arr = _as_curves(v, name)
    shape = arr.shape
    n = shape[-2]
    lengths = np.linalg.norm(arr, axis=-1, keepdims=True)
    if (lengths <= 1e-300).any():
        raise GeometryError(f"{name} has zero-length velocity samples")
    flat = (arr / lengths).reshape(-1, n, 3).copy()
    wflat = check_weights(w, n, f"{name} weights")
    if wflat is not None:
        wflat = np.broadcast_to(wflat, shape[:-1]).reshape(-1, n)
    err = np.linalg.norm(flat.mean(axis=1), axis=-1)
    active = np.flatnonzero(err > tol)
    for _ in range(max_iter):
        if active.size == 0:
            break
        va = flat[active]
        wa = None if wflat is None else wflat[active]
        rho = va.mean(axis=1)
        try:
            beta = -_solve3(_gram(va, wa), rho)
        except np.linalg.LinAlgError:
            raise GeometryError(f"{name}: a curve has all samples along one direction and "
                                "cannot be closed") from None
        u = _normal_field(va, beta, wa)
        e0 = err[active]
        alpha = np.ones(active.size)
        out = va.copy()
        e_new = e0.copy()
        pending = np.arange(active.size)
        for _halving in range(40):
            cand = sphere_exp(va[pending], alpha[pending, None, None] * u[pending])
            e_c = np.linalg.norm(cand.mean(axis=1), axis=-1)
            ok = e_c < e0[pending]
            out[pending[ok]] = cand[ok]
            e_new[pending[ok]] = e_c[ok]
            pending = pending[~ok]
            if pending.size == 0:
                break
            alpha[pending] *= 0.5
        if pending.size:
            bad = active[pending[0]]
            raise GeometryError(f"{name}: projection onto closed curves stalled at curve "
                                f"{np.unravel_index(bad, shape[:-2]) if shape[:-2] else ()} "
                                f"(|sum v| / N = {err[bad]:.3g})")
        flat[active] = out
        err[active] = e_new
        active = active[e_new > tol]
    if active.size:
        bad = active[0]
        raise GeometryError(f"{name}: projection onto closed curves did not reach "
                            f"|sum v| / N <= {tol:g} in {max_iter} steps "
                            f"(curve {np.unravel_index(bad, shape[:-2]) if shape[:-2] else ()}:"
                            f" {err[bad]:.3g})")
    return flat.reshape(shape)


# --------------------------------------------------------------------------------------------
# paths, geodesics

def path_length(path, w=None) -> np.ndarray:
    """Length of discrete paths ``sum_tau || angle(phi_{tau-1}, phi_tau) ||_w`` (pointwise
    great-circle angles, weighted L2 norm over ``s``).

    Parameters
    ----------
    path : (..., T + 1, N, 3) float
        Paths in C.
    w : (..., N) float, optional
        Per-sample weights (default 1).

    Returns
    -------
    (...,) float
        Lengths (radians times ``sqrt(2 pi)`` scale, see the module notes).
    """
    path = _as_curves(path, "path")
    ang = sphere_angle(path[..., :-1, :, :], path[..., 1:, :, :])
    n = path.shape[-2]
    w = check_weights(w, n)
    sq = ang * ang if w is None else w[..., None, :] * (ang * ang)
    return np.sqrt(np.sum(sq, axis=-1) * (TWO_PI / n)).sum(axis=-1)


def path_energy(path, w=None) -> np.ndarray:
    """Energy ``(T / 2) sum_tau || angle(phi_{tau-1}, phi_tau) ||^2`` of discrete paths
    (the discretisation of ``E = 1/2 int <phi', phi'> dt``; ``E >= length^2 / 2`` with equality
    at constant speed), (...,) float, for `path` of shape (..., T + 1, N, 3)."""
    path = _as_curves(path, "path")
    t_steps = path.shape[-3] - 1
    ang = sphere_angle(path[..., :-1, :, :], path[..., 1:, :, :])
    n = path.shape[-2]
    w = check_weights(w, n)
    sq = ang * ang if w is None else w[..., None, :] * (ang * ang)
    return 0.5 * t_steps * (np.sum(sq, axis=(-1, -2)) * (TWO_PI / n))


@dataclass(frozen=True)
class GeodesicParams:
    """Parameters of path straightening (docs/method.md section 3); config sets them.

    Attributes
    ----------
    T : int
        Number of steps of the discrete path (``T + 1`` curves).
    step : float
        Gradient step ``epsilon`` (1 is exact in flat space: one step straightens a path
        in R^n); halved, pair by pair, whenever a step would make the energy rise (the
        halved step is kept for that pair's later iterations).
    tol : float
        Stop a pair when ``sum_tau <w_tau, w_tau> / T <= tol`` (squared gradient norm, rad^2).
    max_iter : int
        Most straightening iterations per pair.
    max_halvings : int
        Most halvings of the step in one iteration; when no step lowers the energy the pair
        stops ("the energy stopped falling").
    momentum : bool
        Accelerate with momentum (ours): the step direction is ``-epsilon w + beta_k m``, with
        ``m`` the previous displacement carried to the new path and Nesterov's schedule
        ``beta_k = k / (k + 3)``, restarted whenever it points uphill or would raise the energy.
        On pairs with nearly antipodal samples (a long, flat valley of the energy) it cuts the
        iterations to convergence about tenfold; plain gradient steps otherwise.
    projection_tol : float
        Closure tolerance ``|sum v| / N`` of the projection onto C of the interior curves.
    projection_max_iter : int
        Most Newton steps of that projection.
    """

    T: int = 20
    step: float = 1.0
    tol: float = CURVE_GEODESIC_TOL
    max_iter: int = 100
    max_halvings: int = 12
    momentum: bool = True
    projection_tol: float = CLOSURE_TOL
    projection_max_iter: int = 50

    def __post_init__(self) -> None:
        if int(self.T) != self.T or self.T < 2:
            raise GeometryError(f"geodesic parameter T must be an integer >= 2, got {self.T}")
        if not (self.step > 0 and math.isfinite(self.step)):
            raise GeometryError(f"geodesic parameter step must be positive, got {self.step}")
        if not (self.tol >= 0):
            raise GeometryError(f"geodesic parameter tol must be >= 0, got {self.tol}")
        if int(self.max_iter) != self.max_iter or self.max_iter < 0:
            raise GeometryError(f"geodesic parameter max_iter must be an integer >= 0, "
                                f"got {self.max_iter}")
        if int(self.max_halvings) != self.max_halvings or self.max_halvings < 0:
            raise GeometryError(f"geodesic parameter max_halvings must be an integer >= 0, "
                                f"got {self.max_halvings}")
        if not (self.projection_tol > 0):
            raise GeometryError(f"geodesic parameter projection_tol must be positive, "
                                f"got {self.projection_tol}")

    @classmethod
    def from_mapping(cls, mapping: dict[str, Any] | None = None, **overrides) -> GeodesicParams:
        """Build from a config mapping (unknown keys raise GeometryError); ``None`` values
        and missing keys take the defaults."""
        data = dict(mapping or {})
        data.update({k: v for k, v in overrides.items() if v is not None})
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise GeometryError(f"unknown geodesic parameters {unknown}; known: {sorted(names)}")
        return cls(**{k: v for k, v in data.items() if v is not None})


def resolve_params(params: GeodesicParams | dict | None, tol_default: float | None = None,
                   **overrides) -> GeodesicParams:
    """`GeodesicParams` from an instance, a config mapping or None (defaults, with the
    stopping tolerance `tol_default` when given); `overrides` that are not None win."""
    if params is None:
        params = GeodesicParams() if tol_default is None else GeodesicParams(tol=tol_default)
    elif isinstance(params, dict):
        params = GeodesicParams.from_mapping(params)
    elif not isinstance(params, GeodesicParams):
        raise GeometryError(f"params must be a GeodesicParams or a dict, got {type(params)}")
    over = {k: v for k, v in overrides.items() if v is not None}
    return replace(params, **over) if over else params


#: CurveGeodesic.status codes
STATUS_NAMES = {0: "gradient below tolerance", 1: "energy stopped falling",
                2: "iteration cap reached", 3: "projection onto C failed"}


@dataclass
class CurveGeodesic:
    """Result of `geodesic` for a batch of curve pairs with leading shape ``(...)``.

    Attributes
    ----------
    length : (...,) float
        Geodesic distance ``d_C`` (length of the straightened path, ``sum_tau ||angle||``).
    path : (..., T + 1, N, 3) float or None
        The straightened paths (None when not stored).
    energy : (..., I + 1) float
        Energy of the path at each accepted iteration (column 0: the start), NaN after the
        pair stopped; ``I`` is the largest iteration count of the batch. Non-increasing.
    gradient : (..., I + 1) float
        Squared gradient norm ``sum_tau <w_tau, w_tau> / T`` at each iterate.
    iterations : (...,) int
        Accepted straightening iterations of each pair.
    status : (...,) int
        Why each pair stopped (`STATUS_NAMES`).
    converged : (...,) bool
        Stopped by a rule of docs/method.md (gradient below tolerance, or energy no longer
        falling), not by the iteration cap.
    initial_length : (...,) float
        Length of the (great-circle or given) starting path.
    params : GeodesicParams
    weights : (..., N) float or None
        The per-sample weights of the metric used (None: ``w = 1``, the paper's).
    """

    length: np.ndarray
    path: np.ndarray | None
    energy: np.ndarray
    gradient: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    converged: np.ndarray
    initial_length: np.ndarray
    params: GeodesicParams
    weights: np.ndarray | None = None

    def shooting_vector(self) -> np.ndarray:
        """The inverse exponential ``log_{v0}(v1)``: initial velocity of the straightened
        path, with norm equal to the geodesic length, (..., N, 3). Needs the path."""
        if self.path is None:
            raise GeometryError("shooting_vector needs the path: call geodesic with "
                                "store_path=True")
        return shooting_vector(self.path, self.length, self.weights)


def shooting_vector(path, length=None, w=None) -> np.ndarray:
    """Initial velocity of discrete paths: ``T log_{phi_0}(phi_1)`` pointwise, w-projected
    onto ``T_{phi_0} C`` and rescaled to w-norm `length` (default: the path's length).

    Parameters
    ----------
    path : (..., T + 1, N, 3) float
    length : (...,) float, optional
    w : (..., N) float, optional
        Per-sample weights of the metric (default 1).

    Returns
    -------
    (..., N, 3) float
        A tangent vector at ``phi_0``; zero for a constant path.
    """
    path = _as_curves(path, "path")
    if length is None:
        length = path_length(path, w)
    length = np.asarray(length, dtype=np.float64)
    t_steps = path.shape[-3] - 1
    v0 = path[..., 0, :, :]
    f = project_tangent(v0, t_steps * sphere_log(v0, path[..., 1, :, :]), w)
    nf = norm(f, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(nf > 1e-300, length / np.where(nf > 1e-300, nf, 1.0), 0.0)
    return f * scale[..., None, None]


def geodesic(v0, v1, T: int | None = None, step: float | None = None, tol: float | None = None,
             max_iter: int | None = None, *, params: GeodesicParams | dict | None = None,
             initial_path=None, store_path: bool = True, names=("v0", "v1"),
             w=None) -> CurveGeodesic:
    """Geodesics in C between curve pairs by path straightening (docs/method.md section 3).

    Each pair starts from the pointwise great-circle path (projected onto C; antipodal
    samples take a perpendicular from their neighbours) or from `initial_path`, and iterates
    until its own stopping rule fires: the squared gradient norm falls below `tol`, or no
    step (halved up to ``max_halvings`` times) lowers the energy, or ``max_iter``. Accepted
    iterations never raise the energy.

    Parameters
    ----------
    v0, v1 : (..., N, 3) float
        Curves on C (checked to ``ON_CURVE_CHECK_TOL``, then projected exactly).
    T, step, tol, max_iter : optional
        Override the fields of `params` (see `GeodesicParams`).
    params : GeodesicParams or dict, optional
    initial_path : (..., T + 1, N, 3) float, optional
        Starting paths; their end curves must equal `v0` and `v1`, the interior curves are
        projected onto C.
    store_path : bool
        Keep the paths (memory ``B (T + 1) N 3`` doubles); set False for distances only.
    names : (str, str)
        Array names for error messages.
    w : (..., N) float, optional
        Per-sample weights of the metric of C (``<f, g>_w``), broadcast against the pairs'
        leading shape; default 1 (the paper's metric). Energy, gradient, projections and
        transports all use it.

    Returns
    -------
    CurveGeodesic
    """
    from facegeo.geometry import _curve_kernels as kern

    p = resolve_params(params, T=T, step=step, tol=tol, max_iter=max_iter)
    a = check_curves(v0, names[0])
    b = check_curves(v1, names[1])
    _same_shape(a, b, names[0], names[1])
    lead = a.shape[:-2]
    n = a.shape[-2]
    wts = check_weights(w, n, f"{names[0]}/{names[1]} metric weights")
    if wts is not None:
        try:
            wts = np.broadcast_to(wts, lead + (n,))
        except ValueError:
            raise GeometryError(f"metric weights of shape {wts.shape} do not broadcast to the "
                                f"pairs' shape {lead + (n,)}") from None
    a = project_to_curves(a, tol=p.projection_tol, name=names[0], w=wts).reshape(-1, n, 3)
    b = project_to_curves(b, tol=p.projection_tol, name=names[1], w=wts).reshape(-1, n, 3)
    count = a.shape[0]
    # always a writable C array, as np.ones is: a read-only one (a FaceMetric's arc weights)
    # would make numba compile every kernel a second time for it
    kw = (np.ones((count, n)) if wts is None
          else np.array(wts.reshape(count, n), dtype=np.float64, order="C"))
    t_steps = int(p.T)
    use_init = initial_path is not None
    if use_init:
        init = _as_curves(initial_path, "initial_path")
        if init.shape != lead + (t_steps + 1, n, 3):
            raise GeometryError(f"initial_path must have shape {lead + (t_steps + 1, n, 3)}, "
                                f"got {init.shape}")
        init = init.reshape(count, t_steps + 1, n, 3).copy()
        for end, ref, nm in ((0, a, names[0]), (t_steps, b, names[1])):
            if np.abs(init[:, end] - ref).max(initial=0.0) > ON_CURVE_CHECK_TOL:
                raise GeometryError(f"initial_path: its {'first' if end == 0 else 'last'} "
                                    f"curves differ from {nm}")
        init[:, 0] = a
        init[:, t_steps] = b
        init[:, 1:t_steps] = project_to_curves(
            init[:, 1:t_steps], tol=p.projection_tol, name="initial_path",
            w=None if wts is None else kw[:, None, :])
        paths = init
    elif store_path:
        paths = np.empty((count, t_steps + 1, n, 3))
    else:
        paths = np.empty((0, t_steps + 1, n, 3))
    cols = int(p.max_iter) + 1
    energies = np.empty((count, cols))
    grads = np.empty((count, cols))
    lengths = np.empty(count)
    init_lengths = np.empty(count)
    iters = np.zeros(count, dtype=np.int64)
    status = np.zeros(count, dtype=np.int64)
    if count:
        kern.geodesic_batch(a, b, kw, t_steps, float(p.step), bool(p.momentum), float(p.tol),
                            int(p.max_iter),
                            int(p.max_halvings), float(p.projection_tol),
                            int(p.projection_max_iter), bool(store_path), use_init, paths,
                            lengths, energies, grads, iters, status, init_lengths)
    if (status == kern.STOP_PROJECTION).any():
        bad = int(np.flatnonzero(status == kern.STOP_PROJECTION)[0])
        raise GeometryError(f"geodesic: projection onto C failed along the path of pair "
                            f"{np.unravel_index(bad, lead) if lead else ()}")
    used = int(iters.max(initial=0)) + 1
    return CurveGeodesic(
        length=lengths.reshape(lead),
        path=paths.reshape(lead + (t_steps + 1, n, 3)) if store_path else None,
        energy=energies[:, :used].reshape(lead + (used,)),
        gradient=grads[:, :used].reshape(lead + (used,)),
        iterations=iters.reshape(lead),
        status=status.reshape(lead),
        converged=(status <= kern.STOP_ENERGY).reshape(lead),
        initial_length=init_lengths.reshape(lead),
        params=p,
        weights=None if wts is None else np.array(wts))


def distance(v0, v1, T: int | None = None, step: float | None = None, tol: float | None = None,
             max_iter: int | None = None, *, params: GeodesicParams | dict | None = None,
             w=None) -> np.ndarray:
    """Geodesic distances ``d_C(v0, v1)``, (...,) float, without keeping the paths.

    Same parameters as `geodesic` (`w`: per-sample weights of the metric).
    """
    return geodesic(v0, v1, T=T, step=step, tol=tol, max_iter=max_iter, params=params,
                    store_path=False, w=w).length


def masked_geodesic(v0, v1, mask, w=None, *, params: GeodesicParams | dict | None = None,
                    store_path: bool = True, names=("v0", "v1")) -> CurveGeodesic:
    """Geodesics between curve pairs compared on the samples valid in both (``mask``;
    docs/method.md section 7, partial levels): each valid sample follows its own great circle.

    Under the metric ``<f, g>_{w m} = int w m f . g ds`` (``m = 0`` at the samples invalid in
    either curve) the invalid samples move at no cost, and no path is shorter than the one
    whose valid samples each turn at constant speed along their great circles, of length
    ``sqrt(int w m theta^2 ds)`` (``theta``: the angle between the two curves' samples). When
    the invalid samples can close every curve of that path (`close_with_free_samples`) it lies
    in C and is the geodesic of C under ``w m``; otherwise the limit of C's geodesics as the
    invalid samples' weight falls to 0 bends the valid samples a little and is a little longer
    (0.1% on the pair the tests measure). We take the pointwise path in both cases: on a
    partial level the seen arcs are open curves, and this is their distance in the space of
    open curves (``(S^2)^N`` on the valid samples, the same metric; no closure condition binds
    arcs with a gap between them). It needs no path straightening, is symmetric, is 0 between
    curves that differ only at invalid samples, and gives the shifted circle of docs/method.md
    section 3 exactly. The stored path's invalid samples close each curve
    (`close_with_free_samples`, else `project_to_curves` under `masked_weights`), so the path
    lies in C.

    Parameters
    ----------
    v0, v1 : (B, N, 3) float
        Curves on C.
    mask : (B, N) bool
        Samples valid in both curves (one at least per pair).
    w : (B, N) or (N,) float, optional
        The metric's own weights (default 1).
    params : GeodesicParams or dict, optional
        ``T`` and the closure tolerance of the stored path.
    store_path : bool
        Keep the paths.
    names : (str, str)

    Returns
    -------
    CurveGeodesic
        ``length``: ``sqrt(int w m theta^2 ds)`` (not renormalised: times
        ``sqrt(masked_weights(w, mask)[1])`` for that); ``weights``: `masked_weights` (the
        positive weights that stand for ``w m`` in projections and shooting vectors);
        ``iterations`` 0, ``status`` 0.
    """
    from facegeo.geometry import _curve_kernels as kern

    p = resolve_params(params)
    a = check_curves(v0, names[0])
    b = check_curves(v1, names[1])
    _same_shape(a, b, names[0], names[1])
    if a.ndim != 3:
        raise GeometryError(f"masked_geodesic: curves must have shape (B, N, 3), got {a.shape}")
    count, n = a.shape[0], a.shape[1]
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (count, n):
        raise GeometryError(f"masked_geodesic: mask must have shape {(count, n)}, "
                            f"got {mask.shape}")
    base = np.ones((count, n)) if w is None else np.array(
        np.broadcast_to(check_weights(w, n, "masked_geodesic weights"), (count, n)))
    wts, _ = masked_weights(base, mask, n)
    theta = sphere_angle(a, b)
    length = np.sqrt(np.sum(base * mask * theta ** 2, axis=-1) * (TWO_PI / n))
    t_steps = int(p.T)
    paths = None
    if store_path:
        paths = np.empty((count, t_steps + 1, n, 3))
        paths[:, 0], paths[:, t_steps] = a, b
        log_ab = sphere_log(a, b)
        for tau in range(1, t_steps):
            cur, ok = close_with_free_samples(sphere_exp(a, (tau / t_steps) * log_ab), mask,
                                              tol=p.projection_tol)
            if not ok.all():
                cur[~ok] = project_to_curves(cur[~ok], tol=p.projection_tol,
                                             name="masked geodesic path", w=wts[~ok])
            paths[:, tau] = cur
    energy = (0.5 * length ** 2)[:, None]
    return CurveGeodesic(length=length, path=paths, energy=energy, gradient=np.zeros((count, 1)),
                         iterations=np.zeros(count, dtype=np.int64),
                         status=np.full(count, kern.STOP_GRADIENT, dtype=np.int64),
                         converged=np.ones(count, dtype=bool), initial_length=length.copy(),
                         params=p, weights=wts)


def masked_distance(v0, v1, mask, w=None) -> np.ndarray:
    """``d`` (B,) on the samples valid in both curves (`masked_geodesic`), renormalised:
    ``sqrt(int w ds / int w m ds * int w m theta^2 ds)``. For the shifted circle of
    docs/method.md section 3 it is ``theta sqrt(int w ds)`` whatever the mask.

    Parameters
    ----------
    v0, v1 : (B, N, 3) float
    mask : (B, N) bool
        Samples valid in both curves (one at least per pair).
    w : (B, N) or (N,) float, optional
    """
    a = check_curves(v0, "v0")
    b = check_curves(v1, "v1")
    _same_shape(a, b, "v0", "v1")
    mask = np.asarray(mask, dtype=bool)
    n = a.shape[-2]
    if mask.shape != a.shape[:-1]:
        raise GeometryError(f"masked_distance: mask must have shape {a.shape[:-1]}, "
                            f"got {mask.shape}")
    base = np.ones(mask.shape) if w is None else np.broadcast_to(
        check_weights(w, n, "masked_distance weights"), mask.shape)
    _, factor = masked_weights(base, mask, n)
    sq = np.sum(base * mask * sphere_angle(a, b) ** 2, axis=-1) * (TWO_PI / n)
    return np.sqrt(factor * sq)


def log_map(v0, v1, T: int | None = None, step: float | None = None, tol: float | None = None,
            max_iter: int | None = None, *, params: GeodesicParams | dict | None = None,
            w=None) -> np.ndarray:
    """Inverse exponential map of C: the shooting vector from `v0` towards `v1`, (..., N, 3).

    The initial velocity of the straightened path, of norm ``d_C(v0, v1)``. The path is
    straightened to ``tol = CURVE_LOG_TOL`` unless `tol` (or ``params``) says otherwise: the
    direction needs a tighter convergence than the length.
    """
    if tol is None and not (isinstance(params, dict) and "tol" in params):
        tol = CURVE_LOG_TOL if not isinstance(params, GeodesicParams) else params.tol
    return geodesic(v0, v1, T=T, step=step, tol=tol, max_iter=max_iter,
                    params=params, w=w).shooting_vector()


def _constrained_step(x: np.ndarray, a: np.ndarray, tol: float, max_iter: int = 60,
                      w: np.ndarray | None = None) -> np.ndarray:
    """``exp_x(a + sum_j c_j b_j(x) / w)`` pointwise, with ``c`` (..., 3) chosen so that the
    result is closed: one step of the discrete geodesic equation of C (the normal force of
    the closure constraint acts along the w-normal directions ``b_j / w`` at the base curve
    `x`, as in SHAKE)."""
    ginv = np.linalg.inv(_gram(x, w))
    c = np.zeros(x.shape[:-2] + (3,))
    for _ in range(max_iter):
        y = sphere_exp(x, a + _normal_field(x, c, w))
        rho = y.mean(axis=-2)
        if np.linalg.norm(rho, axis=-1).max(initial=0.0) <= tol:
            return y
        c = c - np.einsum("...jk,...k->...j", ginv, rho)
    return project_to_curves(y, tol=tol, name="exp_map step", w=w)


def exp_map(v, f, n_steps: int = 20, tol: float = CLOSURE_TOL, w=None) -> np.ndarray:
    """Exponential map of C by small projected steps: the curve reached at time 1 along the
    geodesic from `v` with initial velocity `f`.

    Steps of the discrete geodesic equation of C: ``v_1 = exp_v(f / n + n_0)``, then each
    sample continues along its great circle, ``v_{k+1} = exp_{v_k}(-log_{v_k}(v_{k-1}) + n_k)``,
    where the normal correction ``n_k = sum_j c_j b_j(v_k)`` is solved for so that
    ``v_{k+1}`` is closed. This is the same discretisation as the straightened paths of
    `geodesic` (their fixed point satisfies it), so
    ``exp_map(v0, log_map(v0, v1), n_steps=T)`` retraces the path to `v1`; it is
    second-order accurate in ``1 / n_steps``.

    Parameters
    ----------
    v : (..., N, 3) float
        Curves on C.
    f : (..., N, 3) float
        Tangent vectors at `v` (projected onto ``T_v C`` first).
    n_steps : int
        Number of steps.
    tol : float
        Closure tolerance ``|sum v| / N`` of each step.
    w : (..., N) float, optional
        Per-sample weights of the metric (default 1): the normal corrections are
        w-normal, so the curve follows the geodesic of ``<., .>_w``.

    Returns
    -------
    (..., N, 3) float
        Curves on C.
    """
    v = check_curves(v, "v")
    f = _as_curves(f, "f")
    _same_shape(v, f, "v", "f")
    if int(n_steps) != n_steps or n_steps < 1:
        raise GeometryError(f"exp_map: n_steps must be a positive integer, got {n_steps}")
    w = check_weights(w, v.shape[-2])
    if w is not None:
        w = np.broadcast_to(w, v.shape[:-1])
    v = project_to_curves(v, tol=tol, w=w)
    f = project_tangent(v, f, w)
    prev = v
    cur = _constrained_step(v, f / n_steps, tol, w=w)
    for _ in range(int(n_steps) - 1):
        nxt = _constrained_step(cur, -sphere_log(cur, prev), tol, w=w)
        prev, cur = cur, nxt
    return cur
