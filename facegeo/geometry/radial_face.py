"""Faces as radial curves from the nose tip, compared under the elastic metric (Drira, Ben
Amor, Srivastava, Daoudi and Slama, "3D Face Recognition under Expressions, Occlusions, and
Pose Variations", IEEE TPAMI 2013).

Pure numpy and `facegeo.geometry.elastic`: arrays in, arrays out.

A `RadialFace` is ``K`` open curves ``c_k`` at angles ``alpha_k`` around the tip's normal
axis, each of ``N`` points from the nose tip outwards (`facegeo.curves.radial` extracts them
from a mesh in the canonical frame). A curve may be missing (``valid[k]`` False: it broke
off at a hole or the rim); its points are then finite placeholders that mean nothing.

Distance
--------
Two faces with the same angles are compared curve by curve with the elastic open-curve
distance ``d_e`` of `facegeo.geometry.elastic.distance` (radians), over the curves valid in
both, with per-angle weights ``w_k >= 0`` (`RadialMetric`; default uniform, ``1 / K``)::

    d(a, b)^2 = (sum_{k in V} w_k d_e(c_k^a, c_k^b)^2) * (sum_k w_k / sum_{k in V} w_k),

``V`` the angles valid in both faces. The factor renormalises for the missing curves exactly
as `facegeo.geometry.face_space` does for missing levels, so that with every curve valid it
is 1 and the distance is the plain weighted one; with uniform weights ``d`` is the root mean
square of the curve distances over ``V``. When the curves valid in both carry no weight
(``sum_{k in V} w_k = 0``: no common curve, or only curves of weight 0) the distance is
undefined and is returned as NaN (not raised, so that one such pair does not stop a block).

``d_e`` is invariant to translation, rotation (each curve separately), reparametrisation and
scale: the curves are scaled to unit length, their SRVFs lying on the unit sphere of L2 (the
pre-shape sphere). That is Drira et al.'s choice (their shape space of radial curves is that
sphere modulo rotations and reparametrisations); since every valid radial curve has the same
arc length ``L``, scaling loses little, and the distance is the same in mm or in m. The
curve distance is symmetric to within its optimisation (`facegeo.geometry.elastic`,
``ElasticParams.symmetric`` makes it exact); the block function computes each unordered
pair of faces once, so its matrices are exactly symmetric.

Karcher mean
------------
`radial_karcher_mean`: per angle, the elastic Karcher mean (`facegeo.geometry.elastic.
karcher_mean`) of the curves valid at that angle, scaled to the mean length of those curves
and started at the origin (the nose tip). The face distance's renormalisation makes the
face variance depend on which curves each face has, but the per-angle means are what
Drira et al. use, and with every curve valid they minimise the face variance exactly
(the squared distance is a weighted sum over angles).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from facegeo.core.errors import GeometryError
from facegeo.core.tolerances import (
    ELASTIC_KARCHER_TOL,
    ELASTIC_MIN_LENGTH_REL,
    RADIAL_ANGLE_TOL,
)
from facegeo.geometry import elastic

__all__ = [
    "FAMILY",
    "RESTORED",
    "RadialFace",
    "RadialMetric",
    "combine_curve_distances",
    "radial_distance",
    "radial_distance_block",
    "radial_karcher_mean",
    "radial_pair_distances",
    "resolve_radial_metric",
]

#: The ``family`` attribute of every radial face (and of its stores).
FAMILY = "radial"

#: Values of `RadialFace.restored`: as extracted, restored from the mirror curve, restored
#: from a PCA model (`facegeo.curves.restore`).
RESTORED = ("", "mirror", "pca")


def _polyline_lengths(points: np.ndarray) -> np.ndarray:
    """Arc lengths (...,) of open polylines (..., N, 3)."""
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


@dataclass
class RadialFace:
    """A face as ``K`` radial open curves of ``N`` points each, in the canonical frame.

    Parameters
    ----------
    angles : (K,) float, radians
        Angle ``alpha_k`` of each curve's half-plane (`facegeo.curves.radial`: 0 up the nose
        bridge, counter-clockwise seen from ``+z``).
    points : (K, N, 3) float, mm
        Curve ``k`` from the tip outwards, in the canonical frame (tip at the origin),
        ``N >= 3``. Finite everywhere, placeholders where a curve is missing.
    valid : (K,) bool, optional
        Which curves the scan has (default: all). A valid curve must have positive length.
    max_length : float, mm
        ``L``, the arc length of every valid curve as extracted.
    attrs : dict
        Metadata (``scan_id``, ``subject``, ``expression``, provenance, parameters);
        JSON-serialisable. ``family`` is set to ``"radial"`` (another value is refused). The
        dict is copied.
    restored : list of str, optional
        Per curve one of `RESTORED`: ``""`` as extracted, ``"mirror"`` or ``"pca"`` for a
        missing curve filled in by `facegeo.curves.restore` (and then valid). Default all
        ``""``.

    Raises
    ------
    GeometryError
        Wrong shapes, non-finite values, a degenerate valid curve, bad `restored` entries or
        a foreign ``family``.
    """

    angles: np.ndarray
    points: np.ndarray
    valid: np.ndarray | None = None
    max_length: float = 0.0
    attrs: dict[str, Any] = field(default_factory=dict)
    restored: list[str] | None = None

    def __post_init__(self) -> None:
        try:
            self.angles = np.asarray(self.angles, dtype=np.float64)
            self.points = np.asarray(self.points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise GeometryError(f"radial face: angles and points must be numeric arrays "
                                f"({exc})") from None
        if self.points.ndim != 3 or self.points.shape[2] != 3:
            raise GeometryError(f"radial face: points must have shape (K, N, 3), got "
                                f"{self.points.shape}")
        k, n, _ = self.points.shape
        if k < 1 or n < 3:
            raise GeometryError(f"radial face: needs K >= 1 curves of N >= 3 points, got "
                                f"K = {k}, N = {n}")
        if self.angles.shape != (k,):
            raise GeometryError(f"radial face: angles must have shape {(k,)}, got "
                                f"{self.angles.shape}")
        if not np.isfinite(self.angles).all():
            raise GeometryError("radial face: angles must be finite")
        if not np.isfinite(self.points).all():
            bad = int(np.flatnonzero(~np.isfinite(self.points).all(axis=(1, 2)))[0])
            raise GeometryError(f"radial face: points of curve {bad} are not finite (missing "
                                f"curves need finite placeholders)")
        if self.valid is None:
            self.valid = np.ones(k, dtype=bool)
        else:
            valid = np.asarray(self.valid)
            if valid.shape != (k,):
                raise GeometryError(f"radial face: valid must have shape {(k,)}, got "
                                    f"{valid.shape}")
            if valid.dtype != bool and not np.all(np.isin(valid, (0, 1))):
                raise GeometryError("radial face: valid must hold booleans (or 0/1)")
            self.valid = valid.astype(bool)
        try:
            self.max_length = float(self.max_length)
        except (TypeError, ValueError):
            raise GeometryError(f"radial face: max_length must be a number (mm), got "
                                f"{self.max_length!r}") from None
        if not (math.isfinite(self.max_length) and self.max_length > 0):
            raise GeometryError(f"radial face: max_length must be finite and > 0 mm, got "
                                f"{self.max_length!r}")
        if not isinstance(self.attrs, dict):
            raise GeometryError(f"radial face: attrs must be a dict, got "
                                f"{type(self.attrs).__name__}")
        self.attrs = dict(self.attrs)
        family = self.attrs.setdefault("family", FAMILY)
        if family != FAMILY:
            raise GeometryError(f"radial face: attrs['family'] is {family!r}, not {FAMILY!r}")
        restored = [""] * k if self.restored is None else list(self.restored)
        if len(restored) != k or any(r not in RESTORED for r in restored):
            raise GeometryError(f"radial face: restored must be {k} entries out of "
                                f"{list(RESTORED)}, got {self.restored!r}")
        bad = [i for i, r in enumerate(restored) if r and not self.valid[i]]
        if bad:
            raise GeometryError(f"radial face: restored curves {bad} are marked invalid")
        self.restored = restored
        length = _polyline_lengths(self.points)
        extent = np.abs(self.points).max(axis=(1, 2))
        degenerate = self.valid & ~(length > ELASTIC_MIN_LENGTH_REL * np.maximum(extent, 1.0))
        if degenerate.any():
            raise GeometryError(f"radial face: valid curves {np.flatnonzero(degenerate).tolist()} "
                                f"have no length (all their points coincide)")

    @property
    def n_curves(self) -> int:
        """``K``."""
        return int(self.points.shape[0])

    @property
    def n_samples(self) -> int:
        """``N``."""
        return int(self.points.shape[1])

    @property
    def n_valid(self) -> int:
        """Number of valid curves."""
        return int(np.count_nonzero(self.valid))

    @property
    def all_valid(self) -> bool:
        """True when every curve is present."""
        return bool(np.all(self.valid))

    def lengths(self) -> np.ndarray:
        """(K,) float, mm: the arc length of each curve's polyline (placeholders included)."""
        return _polyline_lengths(self.points)


# --------------------------------------------------------------------------------------------
# the metric

@dataclass(frozen=True, eq=False)
class RadialMetric:
    """Per-angle weights of the radial face distance (module docstring).

    Attributes
    ----------
    weights : (K,) float
        ``w_k >= 0``, finite, with a positive sum; read-only copy.
    name : str
        A label (``uniform``, ``fitted``, ...).
    info : dict
        Provenance (training set, criterion, ...), JSON-ready; not used in computations.
    """

    weights: np.ndarray
    name: str = "custom"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            w = np.array(self.weights, dtype=np.float64)
        except (TypeError, ValueError):
            raise GeometryError(f"radial metric {self.name!r}: weights must be numbers") from None
        if w.ndim != 1 or w.shape[0] < 1:
            raise GeometryError(f"radial metric {self.name!r}: weights must have shape (K,), "
                                f"got {w.shape}")
        if not (np.isfinite(w).all() and (w >= 0).all()):
            raise GeometryError(f"radial metric {self.name!r}: weights must be finite and >= 0")
        if not w.sum() > 0:
            raise GeometryError(f"radial metric {self.name!r}: weights must not all be 0")
        w.setflags(write=False)
        object.__setattr__(self, "weights", w)

    @classmethod
    def uniform(cls, n_curves: int) -> "RadialMetric":
        """Every angle weighted ``1 / K``: the distance is the root mean square of the curve
        distances."""
        if not (isinstance(n_curves, (int, np.integer)) and n_curves >= 1):
            raise GeometryError(f"n_curves must be an integer >= 1, got {n_curves!r}")
        return cls(np.full(int(n_curves), 1.0 / int(n_curves)), name="uniform")

    @property
    def n_curves(self) -> int:
        """``K``."""
        return int(self.weights.shape[0])

    def check(self, n_curves: int, name: str = "faces") -> None:
        """Raise `GeometryError` unless the metric fits faces of ``K`` curves."""
        if self.n_curves != n_curves:
            raise GeometryError(f"radial metric {self.name!r} is for K = {self.n_curves} "
                                f"curves, but {name} have {n_curves}")

    def as_dict(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "family": FAMILY,
                "weights": [float(x) for x in self.weights], "info": self.info}


def resolve_radial_metric(metric, n_curves: int, name: str = "faces") -> RadialMetric:
    """A `RadialMetric` from None (uniform over ``K``), a metric (checked against ``K``) or
    ``(K,)`` weights."""
    if metric is None:
        return RadialMetric.uniform(n_curves)
    if not isinstance(metric, RadialMetric):
        metric = RadialMetric(metric)
    metric.check(n_curves, name)
    return metric


def combine_curve_distances(per_curve, metric=None) -> np.ndarray:
    """Face distances from per-curve elastic distances (module docstring).

    Parameters
    ----------
    per_curve : (..., K) float, radians
        Curve distances, NaN where the curve is not valid in both faces (as
        ``radial_distance_block(..., per_curve=True)`` returns them).
    metric : RadialMetric or (K,) weights, optional
        Default uniform.

    Returns
    -------
    (...,) float, radians
        ``sqrt(sum_V w d^2 * sum w / sum_V w)``, ``V`` the finite entries; NaN where the
        finite entries carry no weight.
    """
    d = np.asarray(per_curve, dtype=np.float64)
    if d.ndim < 1:
        raise GeometryError(f"per_curve must have shape (..., K), got {d.shape}")
    m = resolve_radial_metric(metric, d.shape[-1], "per_curve")
    w = m.weights
    mask = np.isfinite(d)
    sq = np.where(mask, w * np.where(mask, d, 0.0) ** 2, 0.0).sum(axis=-1)
    valid = np.where(mask, w, 0.0).sum(axis=-1)
    full = w.sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(valid > 0, sq * (full / np.where(valid > 0, valid, 1.0)), np.nan)
    return np.sqrt(out)


# --------------------------------------------------------------------------------------------
# distances

def _check_faces(faces: Sequence[RadialFace], where: str) -> list[RadialFace]:
    faces = list(faces)
    for i, f in enumerate(faces):
        if not isinstance(f, RadialFace):
            raise GeometryError(f"{where}: face {i} is a {type(f).__name__}, not a RadialFace")
    return faces


def _check_compatible(faces: list[RadialFace], where: str) -> None:
    """Same K and N, angles within `RADIAL_ANGLE_TOL`."""
    if not faces:
        return
    ref = faces[0]
    for i, f in enumerate(faces[1:], 1):
        if f.points.shape != ref.points.shape:
            raise GeometryError(f"{where}: face {_name(f, i)} has K x N = {f.points.shape[:2]} "
                                f"curves and samples, face {_name(ref, 0)} "
                                f"{ref.points.shape[:2]}")
        diff = np.abs(np.angle(np.exp(1j * (f.angles - ref.angles))))
        if diff.max() > RADIAL_ANGLE_TOL:
            raise GeometryError(f"{where}: face {_name(f, i)} has other curve angles than face "
                                f"{_name(ref, 0)} (up to {diff.max():.3g} rad apart)")


def _name(face: RadialFace, index: int) -> str:
    sid = face.attrs.get("scan_id")
    return f"{index} ({sid!r})" if sid is not None else str(index)


def radial_distance_block(faces_a: Sequence[RadialFace],
                          faces_b: Sequence[RadialFace] | None = None, metric=None, *,
                          per_curve: bool = False, params: elastic.ElasticParams | None = None,
                          chunk: int | None = None, **overrides) -> np.ndarray:
    """Radial face distances between every face of `faces_a` and every face of `faces_b`.

    Every curve pair needed (each unordered pair of distinct faces once, times the angles
    valid in both and, unless `per_curve`, of positive weight) is stacked and sent to
    `facegeo.geometry.elastic.distance` in one batched call. A face met twice (the same
    object in both lists, or `faces_b` omitted) is at distance 0 from itself without a
    computation, and a pair met in both orders is computed once, so that the all-pairs
    matrix is exactly symmetric (only its upper triangle is computed).

    Parameters
    ----------
    faces_a : sequence of RadialFace
        ``A`` faces.
    faces_b : sequence of RadialFace, optional
        ``B`` faces (default: `faces_a`, all pairs). All faces must have the same ``K``,
        ``N`` and angles.
    metric : RadialMetric or (K,) weights, optional
        Per-angle weights (default uniform, ``1 / K``).
    per_curve : bool
        Return the per-curve distances instead of the face distances.
    params : ElasticParams, optional
        Numerical parameters of the elastic alignment; keyword `overrides` replace fields.
    chunk : int, optional
        At most this many curve pairs per call of `elastic.distance` (a memory bound: each
        pair holds a few ``N x 3`` arrays); default one call for all. The kernel treats
        pairs independently, so chunking does not change the result.

    Returns
    -------
    (A, B) float, radians
        Face distances; NaN for a pair whose curves valid in both carry no weight.
        With `per_curve`: (A, B, K) float, radians, the elastic distance of each curve pair,
        NaN where the curve is not valid in both faces (for every such curve, whatever its
        weight); `combine_curve_distances` turns it into the face distances under any
        metric.

    Raises
    ------
    GeometryError
        Not radial faces, faces that disagree in ``K``, ``N`` or angles, a metric of another
        ``K``, bad elastic parameters.
    """
    faces_a = _check_faces(faces_a, "radial_distance_block")
    faces_b = faces_a if faces_b is None else _check_faces(faces_b, "radial_distance_block")
    unique, pairs, inverse = elastic.block_pairs(faces_a, faces_b)
    _check_compatible(unique, "radial_distance_block")
    n_a, n_b = len(faces_a), len(faces_b)
    if not unique:
        return np.zeros((n_a, n_b, 0) if per_curve else (n_a, n_b))
    K = unique[0].n_curves
    m = resolve_radial_metric(metric, K)
    per = elastic.curve_pair_distances(
        np.stack([f.points for f in unique]), np.stack([f.valid for f in unique]), pairs,
        closed=False, need=None if per_curve else m.weights > 0, params=params, chunk=chunk,
        where="radial_distance_block", **overrides)
    block = per[inverse]                                                 # (A, B, K)
    if per_curve:
        return block
    return combine_curve_distances(block, m)


def radial_pair_distances(faces: Sequence[RadialFace], pairs, *,
                          params: elastic.ElasticParams | None = None, chunk: int | None = None,
                          **overrides) -> np.ndarray:
    """Per-curve elastic distances of listed pairs of faces (not a block of all pairs).

    Parameters
    ----------
    faces : sequence of RadialFace
        With the same ``K``, ``N`` and angles.
    pairs : (P, 2) int
        Indices into `faces`.
    params, chunk, overrides
        As `radial_distance_block`.

    Returns
    -------
    (P, K) float, radians
        NaN where a curve is not valid in both faces; 0 for a face paired with itself.
    """
    faces = _check_faces(faces, "radial_pair_distances")
    _check_compatible(faces, "radial_pair_distances")
    p = np.asarray(pairs)
    if p.ndim != 2 or p.shape[1] != 2 or not np.issubdtype(p.dtype, np.integer) or (
            len(p) and not ((p >= 0).all() and (p < len(faces)).all())):
        raise GeometryError(f"radial_pair_distances: pairs must be (P, 2) indices into the "
                            f"{len(faces)} faces, got shape {p.shape}")
    if not faces or not len(p):
        return np.zeros((len(p), faces[0].n_curves if faces else 0))
    return elastic.curve_pair_distances(
        np.stack([f.points for f in faces]), np.stack([f.valid for f in faces]), p,
        closed=False, params=params, chunk=chunk, where="radial_pair_distances", **overrides)


def radial_distance(a: RadialFace, b: RadialFace, metric=None, *, per_curve: bool = False,
                    params: elastic.ElasticParams | None = None, **overrides):
    """The radial face distance between two faces (module docstring).

    Parameters
    ----------
    a, b : RadialFace
        With the same ``K``, ``N`` and angles.
    metric : RadialMetric or (K,) weights, optional
        Per-angle weights (default uniform, ``1 / K``).
    per_curve : bool
        Return the (K,) per-curve elastic distances (NaN where not valid in both).
    params : ElasticParams, optional
        Numerical parameters of the elastic alignment (curves of `b` are aligned onto
        those of `a`).

    Returns
    -------
    float, radians
        NaN when the curves valid in both faces carry no weight. With `per_curve`:
        (K,) float, radians.
    """
    out = radial_distance_block([a], [b], metric, per_curve=per_curve, params=params,
                                **overrides)
    return out[0, 0] if per_curve else float(out[0, 0])


# --------------------------------------------------------------------------------------------
# Karcher mean

def radial_karcher_mean(faces: Sequence[RadialFace], metric=None, *,
                        tol: float = ELASTIC_KARCHER_TOL, max_iter: int = 200,
                        step: float = 1.0, params: elastic.ElasticParams | None = None,
                        **overrides) -> RadialFace:
    """The Karcher mean of radial faces, angle by angle (module docstring).

    At each angle, `facegeo.geometry.elastic.karcher_mean` of the curves valid there (those
    of at least one face; an angle no face has is invalid in the mean, with the first face's
    placeholder points); the mean curve, of unit length in the elastic module, is scaled to
    the mean arc length of those curves and starts at the origin (the nose tip). Its
    orientation is that of the first face's curve at the angle (the elastic mean is kept in
    a fixed orientation; the distance does not see it).

    Parameters
    ----------
    faces : sequence of RadialFace
        At least one; same ``K``, ``N`` and angles.
    metric : RadialMetric or (K,) weights, optional
        Per-angle weights: they do not move the per-angle means; they weigh the distances of
        the faces to the mean recorded in the attributes.
    tol : float, radians
        Each angle's mean stops when an iteration moves it by less than this
        (`facegeo.geometry.elastic.karcher_mean`).
    max_iter : int
        Safety bound on each angle's iterations.
    step : float
        Initial step along the mean tangent, in (0, 1].
    params : ElasticParams, optional
        Numerical parameters of the elastic alignment.

    Returns
    -------
    RadialFace
        The mean: the angles of the first face, ``max_length`` the mean of the faces', all
        curves as computed (``restored`` all ``""``). ``attrs``: ``family``, ``mean_of``
        (the faces' ``scan_id`` where they have one, else their indices), ``n_faces``,
        ``karcher`` (per angle ``n_curves``, ``iterations``, ``converged``; ``tol``,
        ``max_iter``), ``converged`` (every angle's mean converged), ``distances`` (each
        face's radial distance to the mean under `metric`, radians), ``variance`` (their
        sum of squares, rad^2), ``metric`` (`RadialMetric.as_dict`).

    Raises
    ------
    GeometryError
        No faces, incompatible faces, no valid curve at any angle, bad parameters.
    """
    faces = _check_faces(faces, "radial_karcher_mean")
    if not faces:
        raise GeometryError("radial_karcher_mean: no faces")
    _check_compatible(faces, "radial_karcher_mean")
    K, N = faces[0].n_curves, faces[0].n_samples
    m = resolve_radial_metric(metric, K)
    valid = np.stack([f.valid for f in faces])                           # (n, K)
    if not valid.any():
        raise GeometryError("radial_karcher_mean: no face has a valid curve")
    points = np.stack([f.points for f in faces])                         # (n, K, N, 3)
    mean = points[0].copy()
    per = np.full((len(faces), K), np.nan)
    iterations = [0] * K
    converged = [True] * K
    for k in range(K):
        use = np.flatnonzero(valid[:, k])
        if not len(use):
            continue
        curves = points[use, k]
        res = elastic.karcher_mean(curves, tol=tol, max_iter=max_iter, step=step,
                                   params=params, **overrides)
        curve = res.curve * float(_polyline_lengths(curves).mean())
        mean[k] = curve - curve[0]
        per[use, k] = res.distances
        iterations[k] = int(res.iterations)
        converged[k] = bool(res.converged)
    dist = combine_curve_distances(per, m)
    ids = [f.attrs.get("scan_id") for f in faces]
    attrs = {
        "family": FAMILY,
        "mean_of": ids if all(i is not None for i in ids) else list(range(len(faces))),
        "n_faces": len(faces),
        "karcher": {"n_curves": valid.sum(axis=0).astype(int).tolist(),
                    "iterations": iterations, "converged": converged, "tol": float(tol),
                    "max_iter": int(max_iter)},
        "converged": bool(all(converged)),
        "distances": [float(x) for x in dist],
        "variance": float(np.nansum(dist ** 2)),
        "metric": m.as_dict(),
    }
    return RadialFace(angles=faces[0].angles.copy(), points=mean, valid=valid.any(axis=0),
                      max_length=float(np.mean([f.max_length for f in faces])), attrs=attrs)
