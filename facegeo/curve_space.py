"""The space C of closed curves on the unit sphere, and its geodesics (method.md section 3).

A curve is stored by its velocity function sampled at ``N`` points, an array ``v`` of shape
``(..., N, 3)`` of unit vectors with ``sum_i v_i = 0`` (closure). Every function here is
batched over any number of leading axes: arrays in, arrays out, pure numpy (the hot loops of
`geodesic` are compiled with numba in `facegeo._curve_kernels`).

Conventions
-----------
- Samples ``s_i = 2 pi i / N``; integrals over ``s`` are ``(2 pi / N) sum_i``.
- Inner product ``<f, g> = (2 pi / N) sum_i f_i . g_i``; norms are L2 norms over ``s``
  (radians times ``sqrt(2 pi)`` scale: a rigid rotation of every sample by ``theta`` has norm
  ``theta sqrt(2 pi)``).
- ``T_v C = {f : f_i . v_i = 0, sum_i f_i = 0}``.
"""

from __future__ import annotations

import math

import numpy as np

from facegeo.errors import GeometryError
from facegeo.tolerances import CLOSURE_TOL, ON_CURVE_CHECK_TOL

TWO_PI = 2.0 * math.pi

__all__ = [
    "inner", "norm", "project_pointwise", "project_tangent", "project_to_curves",
    "sphere_exp", "sphere_log", "sphere_angle", "parallel_transport", "check_curves",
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

def inner(f, g) -> np.ndarray:
    """L2 inner product ``<f, g> = (2 pi / N) sum_i f_i . g_i``.

    Parameters
    ----------
    f, g : (..., N, 3) float
        Fields along curves (broadcastable).

    Returns
    -------
    (...,) float
    """
    f = np.asarray(f, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    n = f.shape[-2]
    return np.einsum("...ij,...ij->...", f, g) * (TWO_PI / n)


def norm(f) -> np.ndarray:
    """L2 norm ``sqrt(<f, f>)``, (...,) float, for fields `f` of shape (..., N, 3)."""
    return np.sqrt(np.maximum(inner(f, f), 0.0))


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


def _gram(v: np.ndarray) -> np.ndarray:
    """``J / (2 pi) = I - (1/N) sum_i v_i v_i^T``, (..., 3, 3): the Gram matrix of the normal
    basis ``b_j = e_j - (e_j . v) v`` divided by ``2 pi`` (exact for unit `v`)."""
    n = v.shape[-2]
    return np.eye(3) - np.einsum("...ij,...ik->...jk", v, v) / n


def _solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the batched 3 x 3 systems ``a x = b``; a (..., 3, 3), b (..., 3)."""
    return np.linalg.solve(a, b[..., None])[..., 0]


def project_tangent(v, f) -> np.ndarray:
    """Orthogonal projection of the field `f` onto the tangent space ``T_v C``.

    First ``f <- f - (f . v) v`` pointwise, then the normal part spanned by
    ``b_j = e_j - (e_j . v) v`` is removed by solving ``sum_k <b_j, b_k> c_k = <f, b_j>``.
    Since ``sum_j c_j b_j(s) = c - (c . v(s)) v(s)``, the correction is a constant vector
    ``c`` projected pointwise.

    Parameters
    ----------
    v : (..., N, 3) float
        A curve (unit vectors; closure is not required).
    f : (..., N, 3) float
        A field along `v`.

    Returns
    -------
    (..., N, 3) float
        The projected field: ``f_i . v_i = 0`` and ``sum_i f_i = 0``.
    """
    v = _as_curves(v, "v")
    f = _as_curves(f, "f")
    f = project_pointwise(v, f)
    c = _solve3(_gram(v), f.mean(axis=-2))
    return f - project_pointwise(v, np.broadcast_to(c[..., None, :], f.shape))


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


def parallel_transport(f, v_to) -> np.ndarray:
    """Approximate parallel transport: project `f` onto ``T_{v_to} C`` and rescale it to the
    norm it had (method.md section 3, step 2 of path straightening).

    Parameters
    ----------
    f : (..., N, 3) float
        A tangent vector (at a nearby curve).
    v_to : (..., N, 3) float
        The curve to transport to.

    Returns
    -------
    (..., N, 3) float
        A vector of ``T_{v_to} C`` with the norm of `f` (0 where the projection vanishes).
    """
    f = _as_curves(f, "f")
    g = project_tangent(v_to, f)
    n0 = norm(f)
    n1 = norm(g)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(n1 > 1e-300, n0 / np.where(n1 > 1e-300, n1, 1.0), 0.0)
    return g * scale[..., None, None]


def project_to_curves(v, tol: float = CLOSURE_TOL, max_iter: int = 100,
                      name: str = "v") -> np.ndarray:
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
    err = np.linalg.norm(flat.mean(axis=1), axis=-1)
    active = np.flatnonzero(err > tol)
    for _ in range(max_iter):
        if active.size == 0:
            break
        va = flat[active]
        rho = va.mean(axis=1)
        try:
            beta = -_solve3(_gram(va), rho)
        except np.linalg.LinAlgError:
            raise GeometryError(f"{name}: a curve has all samples along one direction and "
                                "cannot be closed") from None
        u = project_pointwise(va, np.broadcast_to(beta[:, None, :], va.shape))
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
