"""The elastic metric on curves in R^3: square-root velocity functions (SRVFs), optimal
rotation and reparametrisation, geodesics and Karcher means (Srivastava, Klassen, Joshi and
Jermyn, IEEE TPAMI 2011; used for radial facial curves by Drira, Ben Amor, Srivastava, Daoudi
and Slama, IEEE TPAMI 2013).

Pure numpy; the dynamic programming and the alternation with Procrustes are compiled with
numba in `facegeo.geometry._elastic_kernels`, imported on first use.

Representation
--------------
A curve is given by its points ``c (..., N, 3)`` (any unit, e.g. mm), read as a polygon
parametrised uniformly on ``t in [0, 1]``: an open curve has ``n = N - 1`` segments
``[c_k, c_{k+1}]``; a closed curve (``closed=True``) has ``n = N`` segments, the last one from
``c_{N-1}`` back to ``c_0``. Inputs are meant to be arc-length parametrised (resampled to
equal spacing), but any parametrisation is accepted: the metric does not see it.

The SRVF of the polygon is exact: piecewise constant on the segments,
``q_k = d_k / sqrt(h |d_k|)`` with ``d_k`` the ``k``-th segment vector and ``h = 1 / n``
(`srvf`); ``|q|^2 = h sum_k |q_k|^2`` is the curve's length, and ``d_k = h |q_k| q_k`` inverts
it (`curve_from_srvf`). The inner product is ``<f, g> = h sum_k f_k . g_k`` (L2 on
``[0, 1]``).

What the distance removes
-------------------------
- translation: the SRVF sees only derivatives;
- scale: SRVFs are divided by their norm (curves scaled to unit length), so they lie on the
  unit sphere of L2, the pre-shape space; the arc length between two points of it is
  ``arccos <q1, q2>`` (radians, in ``[0, pi]``);
- rotation: ``R in SO(3)`` acting by ``R q``, optimal in closed form (Procrustes: the SVD of
  ``int q1 (q2, gamma)^T dt`` with the determinant correction that excludes reflections);
- reparametrisation: ``(q, gamma) = sqrt(gamma') q o gamma`` for warps ``gamma`` of
  ``[0, 1]``, searched by dynamic programming over piecewise-linear warps through the nodes
  of the ``(n + 1) x (n + 1)`` grid with steps ``(a, b)``, ``1 <= a, b <= M`` coprime
  (`ElasticParams.neighbourhood` = M), the edge costs integrated exactly;
- for closed curves also the start point: a search over cyclic shifts of the second curve's
  samples (`ElasticParams.n_seeds`: the shifts whose Procrustes score at ``gamma = id`` is a
  local maximum, best first; the DP then runs at each fixed seed).

The alignment maximises ``<q1, R (q2, gamma)>`` (equivalently minimises ``|q1 - R (q2,
gamma)|``): Procrustes at ``gamma = id``; then the DP at the current R gives a grid warp, which
is refined off the grid (damped Newton steps on a smoothed copy of the objective, kept only
where they raise the exact value: the DP's warps are confined to the grid nodes and its slopes
to the fractions ``b / a``, which leaves an error that does not shrink with N); Procrustes and
refinement then alternate until the value rises by less than `ElasticParams.tol`; a further DP
round runs at the new rotation, and the pair stops when a round gains nothing.

The distance is ``d(c1, c2) = arccos <q1, R (q2, gamma)>`` at the optimum found: the exact
inner product of the piecewise-constant SRVFs for that warp (a piecewise-linear warp, the
integrals evaluated exactly), so an upper bound of the quotient distance between the two
polygons that tends to it as the grid is refined. It is symmetric to within the optimisation
(on facial radial curves at N = 100: 1e-4 relative in the median, 4e-3 at most;
``ElasticParams.symmetric`` takes the smaller of both directions, exactly symmetric, twice
the time). Two polygons inscribed in one smooth curve at different points are different
polygons, ``O(h)`` apart (for a reparametrised copy at N = 100 about 1e-2 rad; it halves with
h).

`ElasticAlignment.grid_distance` measures on the common grid instead: the second curve,
rotated and warped, resampled at ``gamma(t_i)`` (linear interpolation on its polygon), and
``arccos <q1, q2*>`` with ``q2*`` its unit SRVF (`ElasticAlignment.aligned_srvf`). The
resampled curve is inscribed at (nearly) the first curve's points, so for a reparametrised
copy it gives about 1e-3 rad, but it is a subsampled copy of the second curve where the warp
stretches it (details between its samples are lost, and the measure is not symmetric: 3e-3
relative in the median, 4e-2 at most on facial radial curves). It is the length of the great
circle that `geodesic` returns.

Geodesics and means live on the pre-shape sphere after alignment: the geodesic is the great
circle between ``q1`` and ``q2*`` (`geodesic`), mapped back to curves by `curve_from_srvf`.
Karcher means (`karcher_mean`) minimise the sum of squared distances (whose gradient is
exact): every curve is aligned to the current mean, the inverse exponential maps
of the warped SRVFs (projected onto the grid) are averaged and the mean steps along it, kept at
unit speed and in a fixed orientation, until a step moves it by less than a tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from fractions import Fraction
from functools import lru_cache
from typing import Any

import numpy as np

from facegeo.core.errors import GeometryError
from facegeo.core.tolerances import (
    ELASTIC_ALIGN_TOL,
    ELASTIC_KARCHER_TOL,
    ELASTIC_MIN_LENGTH_REL,
)

#: Karcher means never step less than this fraction of the mean tangent.
MIN_KARCHER_STEP = 1.0 / 64.0

__all__ = [
    "ElasticAlignment",
    "ElasticGeodesic",
    "ElasticMean",
    "resample_polyline",
    "ElasticParams",
    "align",
    "curve_from_srvf",
    "distance",
    "block_pairs",
    "curve_pair_distances",
    "exp_map",
    "geodesic",
    "inner",
    "karcher_mean",
    "log_map",
    "preshape",
    "projected_warp",
    "srvf",
    "warp_curve",
]


# --------------------------------------------------------------------------------------------
# parameters

@dataclass(frozen=True)
class ElasticParams:
    """Numerical parameters of the elastic alignment.

    Attributes
    ----------
    neighbourhood : int
        ``M``: the DP's steps are ``(a, b)`` with ``1 <= a, b <= M`` and ``gcd(a, b) = 1``,
        so warps have slopes between ``1 / M`` and ``M`` (M = 7: 35 steps).
    max_alternations : int
        At most this many DP rounds per pair (and seed), and at most this many
        Procrustes/refinement alternations after each.
    tol : float
        A refinement, alternation or round that raises the inner product by less than this
        ends that loop.
    symmetric : bool
        `distance` aligns both ways (c2 onto c1, c1 onto c2) and keeps the better.
    n_seeds : int
        Closed curves: the DP runs at this many start-point shifts (the best local maxima of
        the Procrustes score at ``gamma = id``); ``n_seeds >= N`` tries every shift.
    max_newton : int
        At most this many damped Newton steps per refinement of a warp.
    """

    neighbourhood: int = 7
    max_alternations: int = 20
    tol: float = ELASTIC_ALIGN_TOL
    symmetric: bool = False
    n_seeds: int = 5
    max_newton: int = 30

    def validate(self) -> "ElasticParams":
        if not (isinstance(self.neighbourhood, (int, np.integer)) and 1 <= self.neighbourhood <= 30):
            raise GeometryError(f"ElasticParams.neighbourhood must be an integer in [1, 30], "
                                f"got {self.neighbourhood!r}")
        if not (isinstance(self.max_alternations, (int, np.integer)) and self.max_alternations >= 1):
            raise GeometryError(f"ElasticParams.max_alternations must be an integer >= 1, "
                                f"got {self.max_alternations!r}")
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol >= 0):
            raise GeometryError(f"ElasticParams.tol must be a finite number >= 0, got {self.tol!r}")
        if not (isinstance(self.max_newton, (int, np.integer)) and self.max_newton >= 0):
            raise GeometryError(f"ElasticParams.max_newton must be an integer >= 0, "
                                f"got {self.max_newton!r}")
        if not (isinstance(self.n_seeds, (int, np.integer)) and self.n_seeds >= 1):
            raise GeometryError(f"ElasticParams.n_seeds must be an integer >= 1, "
                                f"got {self.n_seeds!r}")
        return self


def _params(params: ElasticParams | None, overrides: dict[str, Any]) -> ElasticParams:
    p = ElasticParams() if params is None else params
    if not isinstance(p, ElasticParams):
        raise GeometryError(f"params must be an ElasticParams, got {type(p).__name__}")
    if overrides:
        names = set(ElasticParams.__dataclass_fields__)
        bad = sorted(set(overrides) - names)
        if bad:
            raise GeometryError(f"unknown elastic parameter(s) {bad}; known: {sorted(names)}")
        p = replace(p, **overrides)
    return p.validate()


@lru_cache(maxsize=None)
def _neighbourhood(m: int) -> tuple[np.ndarray, ...]:
    """The DP's step table for neighbourhood `m`: per step (a, b) the sub-intervals on which
    both ``t`` and ``gamma(t)`` stay in one segment, as ``(sqrt(b / a) len, du, dv)`` (length
    in grid units times the step's SRVF factor, segment offsets in ``t`` and ``gamma``);
    ``(1, 1)`` first (ties keep the diagonal)."""
    steps = [(1, 1)] + [(a, b) for a in range(1, m + 1) for b in range(1, m + 1)
                        if math.gcd(a, b) == 1 and (a, b) != (1, 1)]
    nb_a, nb_b, ptr, lws, dus, dvs = [], [], [0], [], [], []
    for a, b in steps:
        cuts = sorted({Fraction(u) for u in range(a + 1)} | {Fraction(k * a, b) for k in range(b + 1)})
        for u0, u1 in zip(cuts[:-1], cuts[1:]):
            mid = (u0 + u1) / 2
            lws.append(math.sqrt(b / a) * float(u1 - u0))
            dus.append(math.floor(mid))
            dvs.append(math.floor(mid * b / a))
        ptr.append(len(lws))
        nb_a.append(a)
        nb_b.append(b)
    return (np.array(nb_a, dtype=np.int64), np.array(nb_b, dtype=np.int64),
            np.array(ptr, dtype=np.int64), np.array(lws), np.array(dus, dtype=np.int64),
            np.array(dvs, dtype=np.int64))


def _kernels():
    from facegeo.geometry import _elastic_kernels

    return _elastic_kernels


# --------------------------------------------------------------------------------------------
# validation and the SRVF

def _as_points(c, name: str, closed: bool) -> np.ndarray:
    """`c` as float64 (..., N, 3), finite, N >= 3, every curve of positive length."""
    try:
        arr = np.asarray(c, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"{name} is not a numeric array: {exc}") from None
    if arr.ndim < 2 or arr.shape[-1] != 3:
        raise GeometryError(f"{name} must have shape (..., N, 3) (points of curves in R^3), "
                            f"got {arr.shape}")
    if arr.shape[-2] < 3:
        raise GeometryError(f"{name} needs at least 3 points per curve, got {arr.shape[-2]}")
    if not np.isfinite(arr).all():
        bad = np.unravel_index(int(np.flatnonzero(~np.isfinite(arr).all(axis=-1).ravel())[0]),
                               arr.shape[:-1])
        raise GeometryError(f"{name} has non-finite coordinates (first at curve/point {bad})")
    d = _segments(arr, closed)
    length = np.linalg.norm(d, axis=-1).sum(axis=-1)
    extent = np.abs(arr).max(axis=(-1, -2))
    degenerate = ~(length > ELASTIC_MIN_LENGTH_REL * np.maximum(extent, 1.0))
    if degenerate.any():
        idx = np.unravel_index(int(np.flatnonzero(degenerate.ravel())[0]), degenerate.shape)
        raise GeometryError(f"{name}: curve {idx if idx else ''} is degenerate (length "
                            f"{float(length[idx]):.3g}: all its points coincide)".replace(
                                "curve  is", "the curve is"))
    return arr


def _segments(points: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        return np.roll(points, -1, axis=-2) - points
    return np.diff(points, axis=-2)


def srvf(curves, *, closed: bool = False) -> np.ndarray:
    """The square-root velocity function of polygons parametrised uniformly on [0, 1].

    Parameters
    ----------
    curves : (..., N, 3) or (N, 3) float
        Curve points (e.g. mm).
    closed : bool
        Closed curves: the last point joins the first (``n = N`` segments); otherwise
        ``n = N - 1``.

    Returns
    -------
    (..., n, 3) float
        ``q_k = d_k / sqrt(h |d_k|)``, ``h = 1 / n`` (units of sqrt(length)); zero on a
        zero-length segment. ``h sum_k |q_k|^2`` is the curve's length.

    Raises
    ------
    GeometryError
        Wrong shape, non-finite coordinates, or a curve whose points all coincide.
    """
    return _srvf(_as_points(curves, "curves", closed), closed)


def _srvf(pts: np.ndarray, closed: bool) -> np.ndarray:
    """`srvf` of points already checked."""
    d = _segments(pts, closed)
    n = d.shape[-2]
    speed = np.linalg.norm(d, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(speed > 0, d / np.sqrt(np.where(speed > 0, speed, 1.0) / n), 0.0)


def _preshape(pts: np.ndarray, closed: bool) -> np.ndarray:
    """Unit SRVFs of points already checked."""
    q = _srvf(pts, closed)
    return q / np.sqrt(inner(q, q))[..., None, None]


def preshape(curves, *, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Unit-norm SRVFs (the curves scaled to unit length) and the curves' lengths.

    Returns
    -------
    q : (..., n, 3) float
        ``srvf(curves) / sqrt(length)``: ``<q, q> = 1``.
    length : (...,) float
        Curve lengths, in the units of `curves`.
    """
    q = srvf(curves, closed=closed)
    length = inner(q, q)
    return q / np.sqrt(length)[..., None, None], length


def inner(f, g) -> np.ndarray:
    """``<f, g> = h sum_k f_k . g_k`` for fields (..., n, 3) on the segments, (...,) float."""
    f = np.asarray(f, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    return np.einsum("...ij,...ij->...", f, g) / f.shape[-2]


def curve_from_srvf(q, start=None) -> np.ndarray:
    """The polygon whose SRVF is `q`: ``c_0 = start``, ``c_{k+1} = c_k + h |q_k| q_k``.

    Parameters
    ----------
    q : (..., n, 3) float
    start : (..., 3) float, optional
        First point (default the origin).

    Returns
    -------
    (..., n + 1, 3) float
        The points (for a closed curve the last equals the first, up to rounding).
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim < 2 or q.shape[-1] != 3 or q.shape[-2] < 1:
        raise GeometryError(f"q must have shape (..., n, 3), got {q.shape}")
    n = q.shape[-2]
    d = q * np.linalg.norm(q, axis=-1, keepdims=True) / n
    c = np.concatenate([np.zeros(q.shape[:-2] + (1, 3)), np.cumsum(d, axis=-2)], axis=-2)
    if start is not None:
        c = c + np.asarray(start, dtype=np.float64)[..., None, :]
    return c


def _unit_polygon(points: np.ndarray, closed: bool) -> np.ndarray:
    """Points scaled to unit length with the first point at the origin; closed curves get
    their first point appended (n + 1 points, the polygon's nodes at ``t = k h``)."""
    if closed:
        points = np.concatenate([points, points[..., :1, :]], axis=-2)
    d = np.diff(points, axis=-2)
    length = np.linalg.norm(d, axis=-1).sum(axis=-1)
    return (points - points[..., :1, :]) / length[..., None, None]


def warp_curve(nodes, gamma) -> np.ndarray:
    """Evaluate polygons given by their nodes at ``t = k h`` at the parameters `gamma`.

    Parameters
    ----------
    nodes : (..., n + 1, 3) float
        The polygon's nodes at ``t = k / n``.
    gamma : (..., m) float
        Parameters in [0, 1].

    Returns
    -------
    (..., m, 3) float
        ``c(gamma_i)`` by linear interpolation.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    gamma = np.asarray(gamma, dtype=np.float64)
    n = nodes.shape[-2] - 1
    x = np.clip(gamma, 0.0, 1.0) * n
    idx = np.clip(np.floor(x).astype(np.int64), 0, n - 1)
    frac = (x - idx)[..., None]
    shape = np.broadcast_shapes(nodes.shape[:-2], gamma.shape[:-1])
    nodes = np.broadcast_to(nodes, shape + nodes.shape[-2:])
    idx = np.broadcast_to(idx, shape + idx.shape[-1:])
    frac = np.broadcast_to(frac, shape + frac.shape[-2:])
    lo = np.take_along_axis(nodes, idx[..., None], axis=-2)
    hi = np.take_along_axis(nodes, idx[..., None] + 1, axis=-2)
    return (1.0 - frac) * lo + frac * hi


def projected_warp(q, rotation, gamma) -> np.ndarray:
    """The L2 projection of ``R (q, gamma)`` onto functions constant on the grid's segments.

    Parameters
    ----------
    q : (..., n, 3) float
        SRVFs, piecewise constant on the segments.
    rotation : (..., 3, 3) float
    gamma : (..., n + 1) float
        Piecewise-linear warps, increasing from 0 to 1, at the grid nodes.

    Returns
    -------
    (..., n, 3) float
        On segment i, ``(1 / h) int_{t_i}^{t_{i+1}} sqrt(gamma') R q(gamma(t)) dt
        = R (Q(gamma_{i+1}) - Q(gamma_i)) sqrt(n / (gamma_{i+1} - gamma_i))``, ``Q = int q``.
        Its inner product with any function constant on the segments is that of
        ``R (q, gamma)``.
    """
    q = np.asarray(q, dtype=np.float64)
    gamma = np.asarray(gamma, dtype=np.float64)
    n = q.shape[-2]
    Q = np.concatenate([np.zeros(q.shape[:-2] + (1, 3)), np.cumsum(q, axis=-2) / n], axis=-2)
    dQ = np.diff(warp_curve(Q, gamma), axis=-2)
    dg = np.diff(gamma, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(dg > 0, np.sqrt(n / np.where(dg > 0, dg, 1.0)), 0.0)
    return (dQ * f[..., None]) @ np.swapaxes(np.asarray(rotation, dtype=np.float64), -1, -2)


# --------------------------------------------------------------------------------------------
# alignment and distance

@dataclass
class ElasticAlignment:
    """The optimal rotation, warp (and start point) that bring the second curves onto the
    first, with the distance.

    Attributes
    ----------
    distance : (...,) float, radians
        ``arccos <q1, R (q2, gamma)>`` at the optimum found (exact for the warp found).
    grid_distance : (...,) float, radians
        ``arccos <q1, q2*>`` on the common grid (`aligned_srvf`; module docstring).
    rotation : (..., 3, 3) float
        ``R`` in SO(3), acting on the second curve's points.
    gamma : (..., n + 1) float
        The warp at the grid nodes ``t_k = k / n``: point ``t_k`` of the first curve is
        matched to parameter ``gamma_k`` of the second (after the shift, for closed curves).
    shift : (...,) int
        Closed curves: the second curve's samples were rolled by this many (its point
        ``shift`` became its start); 0 for open curves.
    alternations : (...,) int
        DP/Procrustes rounds run (summed over seeds for closed curves).
    aligned : (..., N, 3) float
        The second curve scaled to unit length, rotated, warped (resampled at ``gamma``) and
        started at the origin; for closed curves its N distinct points.
    aligned_srvf : (..., n, 3) float
        The unit-norm SRVF of `aligned` (the second end of `geodesic`).
    reference_srvf : (..., n, 3) float
        The first curve's unit-norm SRVF.
    """

    distance: np.ndarray
    grid_distance: np.ndarray
    rotation: np.ndarray
    gamma: np.ndarray
    shift: np.ndarray
    alternations: np.ndarray
    aligned: np.ndarray
    aligned_srvf: np.ndarray
    reference_srvf: np.ndarray


def _check_pair(c1, c2, closed: bool) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    a = _as_points(c1, "c1", closed)
    b = _as_points(c2, "c2", closed)
    if a.shape[-2] != b.shape[-2]:
        raise GeometryError(f"c1 and c2 must have the same number of points per curve, "
                            f"got {a.shape[-2]} and {b.shape[-2]}")
    try:
        batch = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    except ValueError:
        raise GeometryError(f"c1 and c2 have batch shapes {a.shape[:-2]} and {b.shape[:-2]} "
                            f"that do not broadcast") from None
    return a, b, batch


def _align_srvfs(q1: np.ndarray, q2: np.ndarray, closed: bool, p: ElasticParams):
    """Kernel call on flat batches q1, q2 (m, n, 3) of unit SRVFs: (inner, R, gamma, shift,
    alternations)."""
    kern = _kernels()
    table = _neighbourhood(int(p.neighbourhood))
    m, n, _ = q1.shape
    q1 = np.ascontiguousarray(q1)
    q2 = np.ascontiguousarray(q2)
    R = np.empty((m, 3, 3))
    gamma = np.empty((m, n + 1))
    ip = np.empty(m)
    it = np.empty(m, dtype=np.int64)
    shift = np.zeros(m, dtype=np.int64)
    if closed:
        kern.align_closed_batch(q1, q2, *table, int(p.max_alternations), float(p.tol),
                                int(p.max_newton), int(p.n_seeds), R, gamma,
                                ip, it, shift)
    else:
        kern.align_batch(q1, q2, *table, int(p.max_alternations), float(p.tol),
                         int(p.max_newton), R, gamma, ip, it)
    return np.clip(ip, -1.0, 1.0), R, gamma, shift, it


def _aligned_curves(pts2: np.ndarray, R: np.ndarray, gamma: np.ndarray, shift: np.ndarray,
                    closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Second curves (m, N, 3) rotated, rolled, warped: (points (m, N, 3), unit SRVF)."""
    if closed:
        idx = (np.arange(pts2.shape[-2])[None, :] + shift[:, None]) % pts2.shape[-2]
        pts2 = np.take_along_axis(pts2, idx[..., None], axis=-2)
    nodes = _unit_polygon(pts2, closed) @ np.swapaxes(R, -1, -2)
    warped = warp_curve(nodes, gamma)
    if closed:
        warped = warped[..., :-1, :]
    warped = warped - warped[..., :1, :]
    q = _srvf(warped, closed)
    length = inner(q, q)
    return warped / length[..., None, None], q / np.sqrt(length)[..., None, None]


def align(c1, c2, *, closed: bool = False, params: ElasticParams | None = None,
          **overrides) -> ElasticAlignment:
    """Align curves `c2` onto curves `c1` (rotation, reparametrisation, start point).

    Parameters
    ----------
    c1, c2 : (..., N, 3) float
        Curve points; the batch shapes broadcast.
    closed : bool
        Closed curves (the start point of `c2` is searched too).
    params : ElasticParams, optional
        Numerical parameters; keyword `overrides` replace single fields.

    Returns
    -------
    ElasticAlignment
        Arrays with the broadcast batch shape.

    Raises
    ------
    GeometryError
        Wrong shapes, non-finite or degenerate curves, bad parameters.
    """
    p = _params(params, overrides)
    a, b, batch = _check_pair(c1, c2, closed)
    N = a.shape[-2]
    a = np.broadcast_to(a, batch + (N, 3)).reshape(-1, N, 3)
    b = np.broadcast_to(b, batch + (N, 3)).reshape(-1, N, 3)
    q1 = _preshape(a, closed)
    q2 = _preshape(b, closed)
    ip, R, gamma, shift, it = _align_srvfs(q1, q2, closed, p)
    aligned, q2a = _aligned_curves(b, R, gamma, shift, closed)
    n = q1.shape[-2]
    grid = np.arccos(np.clip(inner(q1, q2a), -1.0, 1.0))
    return ElasticAlignment(
        distance=np.arccos(ip).reshape(batch), grid_distance=grid.reshape(batch),
        rotation=R.reshape(batch + (3, 3)), gamma=gamma.reshape(batch + (n + 1,)),
        shift=shift.reshape(batch), alternations=it.reshape(batch),
        aligned=aligned.reshape(batch + (N, 3)), aligned_srvf=q2a.reshape(batch + (n, 3)),
        reference_srvf=q1.reshape(batch + (n, 3)))


def distance(c1, c2, *, closed: bool = False, params: ElasticParams | None = None,
             **overrides) -> np.ndarray:
    """Elastic shape distance between curves (radians, in [0, pi]).

    ``arccos max <q1, R (q2, gamma)>`` over rotations, warps (and, for closed curves, start
    points) of the unit-norm SRVFs (see the module docstring): invariant to translation,
    scale, rotation and reparametrisation.

    Parameters
    ----------
    c1, c2 : (..., N, 3) float
        Curve points; the batch shapes broadcast (e.g. ``c1[:, None]`` and ``c2[None]`` for
        all pairs).
    closed : bool
    params : ElasticParams, optional
        ``symmetric=True`` aligns both ways and keeps the smaller distance.

    Returns
    -------
    (...,) float, radians
    """
    p = _params(params, overrides)
    a, b, batch = _check_pair(c1, c2, closed)
    N = a.shape[-2]
    a = np.broadcast_to(a, batch + (N, 3)).reshape(-1, N, 3)
    b = np.broadcast_to(b, batch + (N, 3)).reshape(-1, N, 3)
    q1 = _preshape(a, closed)
    q2 = _preshape(b, closed)
    ip = _align_srvfs(q1, q2, closed, p)[0]
    if p.symmetric:
        ip = np.maximum(ip, _align_srvfs(q2, q1, closed, p)[0])
    return np.arccos(ip).reshape(batch)


# --------------------------------------------------------------------------------------------
# faces of K curves: the curve pairs of a block, batched

def block_pairs(items_a, items_b) -> tuple[list, np.ndarray, np.ndarray]:
    """The work of a block of all pairs between `items_a` and `items_b` (faces), each
    unordered pair of distinct objects once, so that the block comes out exactly symmetric.

    Returns
    -------
    unique : list
        The distinct objects (by identity), in order of appearance.
    pairs : (P, 2) int
        Indices into `unique`, ``pairs[:, 0] <= pairs[:, 1]``, each unordered pair once.
    inverse : (A, B) int
        The row of `pairs` of each entry of the block.
    """
    index: dict[int, int] = {}
    unique: list = []
    for f in (*items_a, *items_b):
        if id(f) not in index:
            index[id(f)] = len(unique)
            unique.append(f)
    ua = np.array([index[id(f)] for f in items_a], dtype=np.int64)
    ub = np.array([index[id(f)] for f in items_b], dtype=np.int64)
    rr, cc = np.meshgrid(ua, ub, indexing="ij")
    n_u = max(1, len(unique))
    keys, inverse = np.unique(np.minimum(rr, cc) * n_u + np.maximum(rr, cc),
                              return_inverse=True)
    return unique, np.stack([keys // n_u, keys % n_u], axis=1), inverse.reshape(rr.shape)


def curve_pair_distances(points, valid, pairs, *, closed: bool, need=None,
                         params: ElasticParams | None = None, chunk: int | None = None,
                         where: str = "curve_pair_distances", **overrides) -> np.ndarray:
    """Per-curve elastic distances of listed pairs of faces of ``K`` curves each.

    Parameters
    ----------
    points : (U, K, N, 3) float
        The faces' curves.
    valid : (U, K) bool
        Which curves each face has.
    pairs : (P, 2) int
        Indices into the faces.
    closed : bool
    need : (K,) bool, optional
        The curves to compute between distinct faces (default all); the others are NaN.
    params, overrides
        As `distance`.
    chunk : int, optional
        At most this many curve pairs per call of `distance` (a memory bound; the pairs are
        independent, so the result is the same).
    where : str
        Names the caller in errors.

    Returns
    -------
    (P, K) float, radians
        NaN where a curve is not valid in both faces (or not needed); 0 for a face paired
        with itself, where the curve is valid. All curve pairs go to `distance` in one batched call (per chunk).
    """
    if chunk is not None and not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise GeometryError(f"{where}: chunk must be an integer >= 1, got {chunk!r}")
    valid = np.asarray(valid, dtype=bool)
    a, b = pairs[:, 0], pairs[:, 1]
    both = valid[a] & valid[b]
    per = np.full(both.shape, np.nan)
    per[both & (a == b)[:, None]] = 0.0
    compute = both & (a != b)[:, None]
    if need is not None:
        compute &= np.asarray(need, dtype=bool)
    pair_idx, k_idx = np.nonzero(compute)
    if len(pair_idx):
        c1, c2 = points[a[pair_idx], k_idx], points[b[pair_idx], k_idx]
        step = len(pair_idx) if chunk is None else int(chunk)
        per[pair_idx, k_idx] = np.concatenate([
            distance(c1[s:s + step], c2[s:s + step], closed=closed, params=params, **overrides)
            for s in range(0, len(pair_idx), step)])
    return per


# --------------------------------------------------------------------------------------------
# the sphere of unit SRVFs: exponential and inverse exponential maps, geodesics

def log_map(mu, q) -> np.ndarray:
    """Inverse exponential map on the unit sphere of L2 at `mu`: the tangent vector
    ``theta / sin(theta) (q - cos(theta) mu)``, ``theta = arccos <mu, q>``.

    Parameters
    ----------
    mu, q : (..., n, 3) float
        Unit-norm SRVFs (broadcastable).

    Returns
    -------
    (..., n, 3) float
    """
    mu = np.asarray(mu, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    c = np.clip(inner(mu, q), -1.0, 1.0)
    theta = np.arccos(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(theta > 1e-12, theta / np.sin(np.where(theta > 1e-12, theta, 1.0)), 1.0)
    return scale[..., None, None] * (q - c[..., None, None] * mu)


def exp_map(mu, v) -> np.ndarray:
    """Exponential map on the unit sphere of L2 at `mu`: ``cos|v| mu + sin|v| v / |v|``.

    Parameters
    ----------
    mu : (..., n, 3) float
        A unit-norm SRVF.
    v : (..., n, 3) float
        A tangent vector at `mu` (``<mu, v> = 0``).

    Returns
    -------
    (..., n, 3) float, unit norm
    """
    mu = np.asarray(mu, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    t = np.sqrt(np.maximum(inner(v, v), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        sinc = np.where(t > 1e-12, np.sin(t) / np.where(t > 1e-12, t, 1.0), 1.0)
    out = np.cos(t)[..., None, None] * mu + sinc[..., None, None] * v
    return out / np.sqrt(inner(out, out))[..., None, None]


@dataclass
class ElasticGeodesic:
    """The geodesic between two curves in the elastic shape space.

    Attributes
    ----------
    srvfs : (T + 1, ..., n, 3) float
        Unit-norm SRVFs along the great circle from the first curve to the aligned second.
    curves : (T + 1, ..., N, 3) float
        The same as unit-length curves starting at the origin.
    length : (...,) float, radians
        ``arccos <q1, q2*>`` between the grid SRVFs of the two ends
        (`ElasticAlignment.grid_distance`; within the resampling error of the distance).
    alignment : ElasticAlignment
        The alignment of the second curve onto the first.
    """

    srvfs: np.ndarray
    curves: np.ndarray
    length: np.ndarray
    alignment: ElasticAlignment


def _great_circle(q1: np.ndarray, q2: np.ndarray, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = np.clip(inner(q1, q2), -1.0, 1.0)
    theta = np.arccos(c)
    small = theta < 1e-12
    s = np.sin(np.where(small, 1.0, theta))
    path = []
    for tau in taus:
        w1 = np.where(small, 1.0 - tau, np.sin((1.0 - tau) * theta) / s)
        w2 = np.where(small, tau, np.sin(tau * theta) / s)
        alpha = w1[..., None, None] * q1 + w2[..., None, None] * q2
        path.append(alpha / np.sqrt(inner(alpha, alpha))[..., None, None])
    return np.stack(path), theta


def geodesic(c1, c2, n_steps: int = 10, *, params: ElasticParams | None = None,
             **overrides) -> ElasticGeodesic:
    """The geodesic between open curves: the great circle between the SRVF of `c1` and that
    of `c2` aligned onto it (rotation and reparametrisation), mapped back to curves.

    Parameters
    ----------
    c1, c2 : (..., N, 3) float
        Open curves; batch shapes broadcast.
    n_steps : int
        ``T``: the path has ``T + 1`` curves at ``tau = k / T``, equally spaced in arc length.

    Returns
    -------
    ElasticGeodesic
    """
    if not (isinstance(n_steps, (int, np.integer)) and n_steps >= 1):
        raise GeometryError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    al = align(c1, c2, closed=False, params=params, **overrides)
    taus = np.arange(n_steps + 1) / n_steps
    path, theta = _great_circle(al.reference_srvf, al.aligned_srvf, taus)
    return ElasticGeodesic(srvfs=path, curves=curve_from_srvf(path), length=theta,
                           alignment=al)


# --------------------------------------------------------------------------------------------
# Karcher means

@dataclass
class ElasticMean:
    """The Karcher mean of open curves in the elastic shape space.

    Attributes
    ----------
    curve : (N, 3) float
        The mean shape as a unit-length curve starting at the origin.
    srvf : (n, 3) float
        Its unit-norm SRVF.
    iterations : int
        Gradient steps taken.
    converged : bool
        The last step moved the mean by less than the tolerance.
    steps : list of float
        ``arccos <mu_k, mu_k+1>``, the distance moved at every iteration (radians).
    gradient_norms : list of float
        ``|v|``, the norm of the mean inverse exponential map at every iteration (radians);
        it levels off at the part of the gradient along the mean's orbit.
    distances : (m,) float, radians
        Elastic distance (`distance`) of every curve to the mean.
    aligned : (m, N, 3) float
        The curves aligned onto the mean (unit length, from the origin).
    """

    curve: np.ndarray
    srvf: np.ndarray
    iterations: int
    converged: bool
    steps: list[float] = field(default_factory=list)
    gradient_norms: list[float] = field(default_factory=list)
    distances: np.ndarray | None = None
    aligned: np.ndarray | None = None


def karcher_mean(curves, *, tol: float = ELASTIC_KARCHER_TOL, max_iter: int = 200,
                 step: float = 1.0, params: ElasticParams | None = None,
                 **overrides) -> ElasticMean:
    """Karcher mean of open curves: gradient descent on the elastic shape space.

    Minimises ``F(mu) = sum_i d_i(mu)^2`` over unit SRVFs ``mu`` on the grid, where
    ``cos d_i = max_{R, gamma} <mu, R (q_i, gamma)>`` is the alignment's exact objective.
    Its gradient is exact (the envelope theorem: the optimal R, gamma are held fixed):
    ``grad F = -2 sum_i d_i / sin d_i (P w_i - cos d_i mu)``, ``w_i = R (q_i, gamma)``, with
    ``P`` the L2 projection onto functions constant on the segments of the grid (the mean
    lives there, so ``<mu, P w_i> = <mu, w_i>``). Using the resampled aligned curves instead
    would move the fixed point by their discretisation error and stall the descent at that
    level (about 3e-4 rad on smooth curves at N = 80).

    The mean is a shape, an orbit of the rotations and warps, and on the grid the orbit is
    only nearly flat for F: the gradient keeps a small part along it (a few 1e-4 rad on
    smooth curves at N = 80) that never vanishes; followed, it slowly roughens the mean's
    speed (which the warps of the grid exploit) and turns its orientation. So after every
    step the representative is made canonical again, by moves along the orbit: the mean
    curve is resampled uniformly by arc length and rotated onto the previous mean
    (Procrustes). The test of convergence is then the step actually taken,
    ``arccos <mu_k, mu_k+1>`` between successive canonical means.

    Starts from the normalised average of the SRVFs aligned onto the first curve; each
    iteration aligns every curve onto the current mean, forms ``v = -grad F / (2 m)`` (the
    mean inverse exponential map), moves to ``exp_mu(step v)`` and resamples; the step is
    halved whenever the distance moved grows. It stops when the distance moved falls below
    `tol` (converged) or, failing that, after `max_iter` iterations (``converged=False``).

    Parameters
    ----------
    curves : (m, N, 3) float
        Open curves, m >= 1.
    tol : float, radians
        Stop when an iteration moves the mean by less than this.
    max_iter : int
        Safety bound on the iterations (not the stopping rule).
    step : float
        Initial step along the mean tangent, in (0, 1].

    Returns
    -------
    ElasticMean
    """
    p = _params(params, overrides)
    pts = _as_points(curves, "curves", False)
    if pts.ndim != 3:
        raise GeometryError(f"curves must have shape (m, N, 3), got {pts.shape}")
    if not (math.isfinite(tol) and tol > 0):
        raise GeometryError(f"tol must be a finite number > 0, got {tol!r}")
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise GeometryError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not (math.isfinite(step) and 0 < step <= 1):
        raise GeometryError(f"step must lie in (0, 1], got {step!r}")
    m = pts.shape[0]
    q, _ = preshape(pts)

    def aligned_to(mu):
        ip, R, gamma, _, _ = _align_srvfs(np.broadcast_to(mu, q.shape), q, False, p)
        return ip, R, gamma, projected_warp(q, R, gamma)

    _, _, _, w = aligned_to(q[0])
    mu = _canonical(w.mean(axis=0))
    norms: list[float] = []
    moves: list[float] = []
    converged = False
    it = 0
    h = float(step)
    while it < max_iter:
        ip, R, gamma, w = aligned_to(mu)
        theta = np.arccos(ip)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(theta > 1e-12, theta / np.sin(np.where(theta > 1e-12, theta, 1.0)), 1.0)
        v = (scale[:, None, None] * (w - ip[:, None, None] * mu)).mean(axis=0)
        norms.append(float(np.sqrt(max(inner(v, v), 0.0))))
        it += 1
        new = _canonical(exp_map(mu, h * v), mu)
        diff = new - mu
        moved = float(2.0 * np.arcsin(min(1.0, 0.5 * math.sqrt(max(inner(diff, diff), 0.0)))))
        if moves and moved > moves[-1]:
            h = max(0.5 * h, MIN_KARCHER_STEP)
        moves.append(moved)
        mu = new
        if moved < tol:
            converged = True
            break
    ip, R, gamma, _ = aligned_to(mu)
    curves_a, _ = _aligned_curves(pts, R, gamma, np.zeros(m, dtype=np.int64), False)
    dist = np.arccos(ip)
    return ElasticMean(curve=curve_from_srvf(mu), srvf=mu, iterations=it, converged=converged,
                       steps=moves, gradient_norms=norms, distances=dist, aligned=curves_a)


def resample_polyline(poly: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """An open polyline resampled to `n` points uniformly in arc length, ends kept.

    Parameters
    ----------
    poly : (m, 3) float
        Repeated consecutive points are dropped first.
    n : int

    Returns
    -------
    samples : (n, 3) float
        ``n`` copies of the first point when the polyline has no length.
    length : float
        Its arc length.
    """
    poly = poly[np.r_[True, np.linalg.norm(np.diff(poly, axis=0), axis=1) > 0]]
    if len(poly) < 2:
        return np.repeat(poly[:1], n, axis=0), 0.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    u = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(u, s, poly[:, j]) for j in range(3)], axis=-1), float(s[-1])


def _canonical(q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """The representative of the shape of `q` (n, 3) that the Karcher iteration keeps: its
    curve resampled uniformly by arc length (unit speed), as a unit SRVF, rotated onto
    `reference` (n, 3) by Procrustes when one is given. Both are moves along the orbit of
    rotations and warps: they change the representative, not the shape."""
    c = curve_from_srvf(q)
    resampled, _ = resample_polyline(c, len(c))
    out = preshape(resampled)[0]
    if reference is not None:
        U, _, Vt = np.linalg.svd(reference.T @ out)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        out = out @ (U @ D @ Vt).T
    return out
