"""The face space H: faces as indexed collections of closed curves (docs/method.md section 4).

A face is ``alpha(lambda) = (p_lambda, v_lambda, l_lambda)`` sampled at ``K`` levels
(`facegeo.geometry.face.Face`). By Proposition 1 a geodesic in H is, level by level, a straight line
in the start point ``p`` (mm), a straight line in the length ``l`` (mm) and a geodesic in C
for the velocity ``v`` (radians, path straightening, `facegeo.geometry.curve_space`); so

    d_H(a, b)^2 = sum_k dlambda (w_p |p_a - p_b|^2 + w_v d_C(v_a, v_b)^2 + w_l (l_a - l_b)^2),

with ``dlambda = L / K``. The three terms carry different units (mm, rad, mm; the squared
distance is in mm^3 for the start and length terms and mm rad^2 for the velocity term); the
paper weighs them equally (``weights = (1, 1, 1)``), the weights are parameters here and every
result records the ones used.

A `FaceMetric` generalises this product metric (docs/method.md section 7, ours): per-level weights
``a_k, b_k, c_k >= 0`` of the three parts, per-(level, sample) weights ``w_k(s) > 0`` of the
metric of C (``<f, g>_w = int w f . g ds``, with ``s = 0`` at the start point on the
symmetry plane, forehead side), and a per-part scale ``sigma`` (the unit each part is
measured in):

    d_H^2 = sum_part W_part / sigma_part^2 * part^2,
    start^2 = sum_k dlambda a_k |p_a - p_b|^2,  velocity^2 = sum_k dlambda b_k d_{C,w_k}^2,
    length^2 = sum_k dlambda c_k (l_a - l_b)^2,

with ``W = weights`` (the three numbers above). Proposition 1 still gives the geodesic (the
metric is a product over levels and parts), with each level's curve geodesic taken under its
own ``w_k``. The paper's metric is ``FaceMetric.paper(K, N)``: every weight 1, no scale; with it
every number is the same as without a metric.

Partial levels (``Face.sample_valid``, docs/method.md section 7): at a level valid in both faces
where a sample is invalid in either, the curve distance is taken under ``w_k m`` (``m = 0``
where either face's sample is invalid): `curve_space.masked_geodesic`, each valid sample along
its own great circle (the distance of the seen arcs as open curves), and its square
renormalised by ``int w_k ds / int w_k m ds``, as a missing level's part is renormalised over
the levels. The start point term is unchanged (the extraction keeps a level only when its
start point is valid); the length term skips the levels partial in either face (their
length holds the bridge's, an estimate of the missing arc's) and is renormalised over the
others as over missing levels. A level with fewer than ``PARTIAL_MIN_VALID_FRACTION N``
samples valid in both counts as missing for that pair. Faces without invalid samples give
exactly the numbers of faces without masks (the same calls).

Pure numpy: arrays in, arrays out. No I/O, mesh or workflow code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from facegeo.geometry import curve_space as cs
from facegeo.geometry.curve_space import CurveGeodesic, GeodesicParams, resolve_params
from facegeo.core.errors import GeometryError
from facegeo.geometry.face import Face
from facegeo.core.progress import progress
from facegeo.core.tolerances import CURVE_LOG_TOL, PARTIAL_MIN_VALID_FRACTION

__all__ = [
    "DEFAULT_WEIGHTS",
    "Face",
    "FaceMetric",
    "FaceDistance",
    "FaceGeodesic",
    "PairDistances",
    "PairwiseDistances",
    "check_compatible",
    "deformation_field",
    "effective_coefficients",
    "distance",
    "face_mesh",
    "geodesic",
    "level_step",
    "pair_distances",
    "pairwise_distances",
    "resolve_metric",
    "surfaces_along",
]

#: The paper's choice: the three terms of the metric weighed equally.
DEFAULT_WEIGHTS = (1.0, 1.0, 1.0)

_LEVEL_RTOL = 1e-9


def _face_name(face: Face, index: int | None = None) -> str:
    attrs = face.attrs or {}
    for key in ("scan_id", "name", "id"):
        if key in attrs:
            return f"face {attrs[key]!r}"
    return f"face {index}" if index is not None else "face"


def _weights(weights) -> tuple[float, float, float]:
    try:
        w = tuple(float(x) for x in weights)
    except TypeError:
        raise GeometryError(f"weights must be three numbers (start, velocity, length), "
                            f"got {weights!r}") from None
    if len(w) != 3 or not all(math.isfinite(x) and x >= 0 for x in w):
        raise GeometryError(f"weights must be three finite numbers >= 0 (start, velocity, "
                            f"length), got {weights!r}")
    return w


PARTS = ("start", "velocity", "length")


@dataclass(frozen=True, eq=False)
class FaceMetric:
    """A Riemannian metric on H with weights over levels, curve samples and parts.

    Attributes
    ----------
    weights : (3,) float
        ``W``: weights of the start (mm), velocity (rad) and length (mm) parts in the total
        (today's ``distance.weights``), >= 0.
    level : (3, K) float
        ``a_k, b_k, c_k``: per-level weights of the three parts, >= 0.
    arc : (K, N) float or None
        ``w_k(s_i)``: per-sample weights of the metric of C at each level, > 0; None: 1.
    scale : (3,) float
        ``sigma``: each part is divided by its scale before weighting (for instance its spread
        over impostor pairs of a training set), > 0.
    name : str
        A label (``paper``, ``fitted``, ...).
    info : dict
        Provenance (training set, criterion, ...), JSON-ready; not used in computations.
    """

    weights: tuple[float, float, float]
    level: np.ndarray
    arc: np.ndarray | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    name: str = "custom"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", _weights(self.weights))
        level = np.array(self.level, dtype=np.float64)
        if level.ndim != 2 or level.shape[0] != 3 or level.shape[1] < 1:
            raise GeometryError(f"metric {self.name!r}: level weights must have shape (3, K), "
                                f"got {level.shape}")
        if not (np.isfinite(level).all() and (level >= 0).all()):
            raise GeometryError(f"metric {self.name!r}: level weights must be finite and >= 0")
        level.setflags(write=False)
        object.__setattr__(self, "level", level)
        if self.arc is not None:
            arc = np.array(self.arc, dtype=np.float64)
            if arc.ndim != 2 or arc.shape[0] != level.shape[1] or arc.shape[1] < 3:
                raise GeometryError(f"metric {self.name!r}: arc weights must have shape "
                                    f"(K, N) = ({level.shape[1]}, N), got {arc.shape}")
            cs.check_weights(arc, arc.shape[1], f"metric {self.name!r} arc weights")
            arc.setflags(write=False)
            object.__setattr__(self, "arc", arc)
        try:
            scale = tuple(float(x) for x in self.scale)
        except TypeError:
            raise GeometryError(f"metric {self.name!r}: scale must be three numbers") from None
        if len(scale) != 3 or not all(math.isfinite(x) and x > 0 for x in scale):
            raise GeometryError(f"metric {self.name!r}: scale must be three finite numbers > 0, "
                                f"got {self.scale!r}")
        object.__setattr__(self, "scale", scale)

    @classmethod
    def paper(cls, n_levels: int, n_samples: int | None = None,
              weights=DEFAULT_WEIGHTS) -> FaceMetric:
        """The paper's metric (every level and sample weighted 1, no scale), with the three
        part weights `weights`."""
        return cls(weights=weights, level=np.ones((3, int(n_levels))), arc=None,
                   name="paper")

    @property
    def n_levels(self) -> int:
        return int(self.level.shape[1])

    @property
    def n_samples(self) -> int | None:
        return None if self.arc is None else int(self.arc.shape[1])

    def coefficients(self) -> np.ndarray:
        """``W_part level_part,k / sigma_part^2``, (3, K): the factor of each level's squared
        part (times ``dlambda``) in ``d_H^2``."""
        return (np.asarray(self.weights)[:, None] * self.level
                / np.asarray(self.scale)[:, None] ** 2)

    def check(self, n_levels: int, n_samples: int, name: str = "faces") -> None:
        """Raise `GeometryError` unless the metric fits faces with ``K`` levels, ``N`` samples."""
        if self.n_levels != n_levels or (self.arc is not None and self.n_samples != n_samples):
            raise GeometryError(
                f"metric {self.name!r} is for K x N = {self.n_levels} x "
                f"{self.n_samples if self.arc is not None else 'any'}, but {name} have "
                f"{n_levels} x {n_samples}")

    def as_dict(self) -> dict:
        """JSON-ready description (the file format of `facegeo.eval.metric_learning` builds on it)."""
        return {"name": self.name,
                "weights": dict(zip(PARTS, self.weights)),
                "scale": dict(zip(PARTS, self.scale)),
                "level": {p: [float(x) for x in self.level[i]] for i, p in enumerate(PARTS)},
                "arc": None if self.arc is None else [[float(x) for x in row]
                                                      for row in self.arc],
                "info": self.info}


def resolve_metric(weights, n_levels: int, n_samples: int, name: str = "faces") -> FaceMetric:
    """A `FaceMetric` from a metric (checked against ``K`` and ``N``) or three part weights
    (the paper's metric with those weights)."""
    if isinstance(weights, FaceMetric):
        weights.check(n_levels, n_samples, name)
        return weights
    return FaceMetric.paper(n_levels, n_samples, weights)


def check_compatible(a: Face, b: Face, name_a: str | None = None,
                     name_b: str | None = None) -> None:
    """Raise `GeometryError` unless `a` and `b` have the same levels, ``K`` and ``N``."""
    na = name_a or _face_name(a)
    nb = name_b or _face_name(b)
    if a.velocity.shape != b.velocity.shape:
        raise GeometryError(f"{na} and {nb} differ in shape: K x N = "
                            f"{a.n_levels} x {a.n_samples} against {b.n_levels} x {b.n_samples}")
    scale = max(abs(a.max_level), abs(b.max_level), 1e-300)
    if not np.allclose(a.levels, b.levels, rtol=0, atol=_LEVEL_RTOL * scale):
        k = int(np.argmax(np.abs(a.levels - b.levels)))
        raise GeometryError(f"{na} and {nb} have different levels (level {k}: "
                            f"{a.levels[k]:.6g} mm against {b.levels[k]:.6g} mm)")


def level_step(face: Face) -> float:
    """``dlambda = L / K``, mm: the weight of each level in the integrals over lambda."""
    if face.n_levels == 0:
        raise GeometryError(f"{_face_name(face)} has no levels")
    step = face.max_level / face.n_levels
    if not step > 0:
        raise GeometryError(f"{_face_name(face)}: largest level must be positive, "
                            f"got {face.max_level}")
    return step


# --------------------------------------------------------------------------------------------
# distances

@dataclass(frozen=True)
class FaceDistance:
    """``d_H`` between two faces and its three parts.

    Attributes
    ----------
    total : float
        ``sqrt(W_p start^2 / sigma_p^2 + W_v velocity^2 / sigma_v^2 + W_l length^2 /
        sigma_l^2)`` (``sigma = 1`` for the paper's metric).
    start : float
        ``sqrt(sum_k dlambda a_k |p_a - p_b|^2)``, mm^(3/2) (start points in mm; ``a_k = 1``
        for the paper's metric).
    velocity : float
        ``sqrt(sum_k dlambda b_k d_C^2)``, mm^(1/2) rad (curve shapes in radians; ``d_C``
        under the level's weights ``w_k(s)``).
    length : float
        ``sqrt(sum_k dlambda c_k (l_a - l_b)^2)``, mm^(3/2) (lengths in mm).
    weights : (float, float, float)
        ``(W_p, W_v, W_l)`` used for `total`.
    curve_distances : (K,) float
        ``d_C`` at each level, radians (``sqrt(2 pi)`` scale); NaN at levels whose velocity
        weight ``b_k`` is 0 or that are missing in either face (not computed).
    metric : str
        Name of the metric (``paper`` for three part weights).
    levels_used : int or None
        Levels valid in both faces (``Face.valid``): each part sums over those only and is
        rescaled by its total level weight over its weight on them (all valid: no change).
    """

    total: float
    start: float
    velocity: float
    length: float
    weights: tuple[float, float, float]
    curve_distances: np.ndarray
    metric: str = "paper"
    levels_used: int | None = None

    def as_dict(self) -> dict:
        """JSON-ready dict (units named)."""
        return {"total": self.total, "start": self.start, "velocity": self.velocity,
                "length": self.length, "weights": {"start": self.weights[0],
                                                   "velocity": self.weights[1],
                                                   "length": self.weights[2]},
                "metric": self.metric, "levels_used": self.levels_used,
                "units": {"start": "mm", "velocity": "rad", "length": "mm",
                          "level_step": "mm"},
                "curve_distances": [float(x) if math.isfinite(x) else None
                                    for x in self.curve_distances]}


def _combine(dl: float, dp2: np.ndarray, dc2: np.ndarray, dlen2: np.ndarray,
             metric: FaceMetric, mask: np.ndarray | None = None,
             length_mask: np.ndarray | None = None):
    """Sum over the last (level) axis; returns total, start, velocity, length parts.

    `mask` (..., K) bool: the levels valid in both faces. Each part sums over them only and
    is rescaled by (its total level weight) / (its level weight over the valid levels), so
    that with every level valid the numbers are exactly the unmasked ones; a part with no
    weight on any valid level contributes 0. `length_mask` (..., K): the levels the length
    part uses instead (the levels closed in both faces, when some are partial).
    """
    lv = metric.level
    wp, wv, wl = metric.weights
    sp, sv, sl = metric.scale
    if mask is None:
        mask = np.ones(dp2.shape[-1], dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    masks = (mask, mask, mask if length_mask is None else np.asarray(length_mask, dtype=bool))
    parts = []
    for i, term in enumerate((dp2, np.where(lv[1] > 0, dc2, 0.0), dlen2)):
        mask = masks[i]
        use = mask & (lv[i] > 0)
        sq = dl * np.where(use, lv[i] * np.where(use, term, 0.0), 0.0).sum(axis=-1)
        if not mask.all():
            full = lv[i].sum()
            valid = np.where(mask, lv[i], 0.0).sum(axis=-1)
            with np.errstate(invalid="ignore", divide="ignore"):
                sq = np.where(valid > 0, sq * (full / np.where(valid > 0, valid, 1.0)), 0.0)
        parts.append(sq)
    s2, v2, l2 = parts
    total = np.sqrt(wp / (sp * sp) * s2 + wv / (sv * sv) * v2 + wl / (sl * sl) * l2)
    return total, np.sqrt(s2), np.sqrt(v2), np.sqrt(l2)


def effective_coefficients(metric: FaceMetric, mask: np.ndarray | None = None,
                           length_mask: np.ndarray | None = None) -> np.ndarray:
    """Per-level factors of ``dlambda * term`` in ``d_H^2`` under `metric` when only the
    levels in `mask` (..., K) are used (the length part: those in `length_mask`, when
    given): ``coefficients() * mask * full / valid`` per part (see `_combine`), shape
    (..., 3, K). All valid: exactly ``metric.coefficients()``."""
    coef = metric.coefficients()
    if mask is None:
        return coef
    mask = np.asarray(mask, dtype=bool)
    if length_mask is not None:
        length_mask = np.broadcast_to(np.asarray(length_mask, dtype=bool), mask.shape)
        if not np.array_equal(length_mask, mask):
            per_part = np.stack([mask, mask, length_mask], axis=-2)         # (..., 3, K)
            return _part_coefficients(metric, per_part)
    if mask.all():
        return np.broadcast_to(coef, mask.shape[:-1] + coef.shape).copy()
    lv = metric.level
    full = lv.sum(axis=-1)                                            # (3,)
    valid = np.where(mask[..., None, :], lv, 0.0).sum(axis=-1)        # (..., 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(valid > 0, full / np.where(valid > 0, valid, 1.0), 0.0)
    return np.where(mask[..., None, :], coef * factor[..., None], 0.0)


def _part_coefficients(metric: FaceMetric, masks: np.ndarray) -> np.ndarray:
    """`effective_coefficients` with one level mask per part, masks (..., 3, K)."""
    coef = metric.coefficients()
    lv = metric.level
    full = lv.sum(axis=-1)                                            # (3,)
    valid = np.where(masks, lv, 0.0).sum(axis=-1)                     # (..., 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(valid > 0, full / np.where(valid > 0, valid, 1.0), 0.0)
    return np.where(masks, coef * factor[..., None], 0.0)


def _closed_in_both(a: Face, b: Face, mask: np.ndarray) -> np.ndarray | None:
    """The levels of `mask` that neither face has partial (the length part's levels), or
    None when that is all of them."""
    partial = a.partial_levels | b.partial_levels
    if not (partial & mask).any():
        return None
    return mask & ~partial


def _sample_masks(faces: Sequence[Face]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Sample masks (F, K, N) bool and partial-level flags (F, K) bool of `faces`, or
    ``(None, None)`` when no face has a partial level (the unmasked code path)."""
    partial = np.stack([f.partial_levels for f in faces])
    if not partial.any():
        return None, None
    return np.stack([f.sample_mask() for f in faces]), partial


#: Curve pairs whose common sample masks are formed at once (memory: this times N bytes).
_MASK_CHUNK = 65536


def _min_common(n_samples: int) -> float:
    """Fewest samples valid in both faces for a level to count
    (``PARTIAL_MIN_VALID_FRACTION N``)."""
    return PARTIAL_MIN_VALID_FRACTION * n_samples


def _pair_common(valid: np.ndarray, smask: np.ndarray | None, partial: np.ndarray | None,
                 pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Levels valid in both faces of each pair ``(pa[q], pb[q])``, (P, K) bool: with partial
    levels, also at least `_min_common` samples valid in both."""
    common = valid[pa] & valid[pb]
    if partial is None:
        return common
    q, k = np.nonzero(common & (partial[pa] | partial[pb]))
    for s0 in range(0, len(q), _MASK_CHUNK):                  # (chunk, N) masks at a time
        qq, kk = q[s0:s0 + _MASK_CHUNK], k[s0:s0 + _MASK_CHUNK]
        both = (smask[pa[qq], kk] & smask[pb[qq], kk]).sum(axis=-1)
        low = both < _min_common(smask.shape[-1])
        common[qq[low], kk[low]] = False
    return common


def _common_samples(a: Face, b: Face, mask: np.ndarray) -> np.ndarray | None:
    """Samples valid in both faces at the levels in `mask` (K, N) bool (True at the other
    levels), or None when there is no invalid one."""
    if not (a.partial_levels[mask].any() or b.partial_levels[mask].any()):
        return None
    both = a.sample_mask() & b.sample_mask()
    both[~mask] = True
    return both


def _common_valid(a: Face, b: Face) -> np.ndarray:
    """Levels valid in both faces, (K,) bool (with partial levels: at least `_min_common`
    samples valid in both); GeometryError when there is none."""
    mask = np.asarray(a.valid, dtype=bool) & np.asarray(b.valid, dtype=bool)
    if a.partial_levels.any() or b.partial_levels.any():
        both = (a.sample_mask() & b.sample_mask()).sum(axis=-1)
        mask &= both >= _min_common(a.n_samples)
    if not mask.any():
        raise GeometryError(f"{_face_name(a)} and {_face_name(b)} have no level valid in both")
    return mask


def _curve_distances(va: np.ndarray, vb: np.ndarray, metric: FaceMetric, p: GeodesicParams,
                     levels: np.ndarray | None = None, both: np.ndarray | None = None
                     ) -> np.ndarray:
    """``d_C`` of curve pairs (B, N, 3) at the given levels (B,) (default: one per level)
    under the metric's weights ``w_k``; NaN (not computed) where ``b_k = 0``. `both` (B, N)
    bool: the samples valid in both curves (rows with an invalid one are measured on the
    valid ones, `curve_space.masked_distance`)."""
    k_levels = metric.n_levels
    if levels is None:
        levels = np.arange(k_levels)
    out = np.full(len(levels), np.nan)
    need = metric.level[1][levels] > 0
    if both is not None:
        masked = need & ~both.all(axis=-1)
        need = need & ~masked
        if masked.any():
            arc = None if metric.arc is None else metric.arc[levels[masked]]
            out[masked] = cs.masked_distance(va[masked], vb[masked], both[masked], arc)
    if need.any():
        w = None if metric.arc is None else metric.arc[levels[need]]
        out[need] = cs.distance(va[need], vb[need], params=p, w=w)
    return out


def distance(a: Face, b: Face, weights=DEFAULT_WEIGHTS, *, params=None, T=None, tol=None,
             max_iter=None) -> FaceDistance:
    """Geodesic distance in H between two faces, with its three parts.

    All ``K`` curve pairs are straightened in one batched call.

    Parameters
    ----------
    a, b : Face
        Faces with the same levels, ``K`` and ``N``.
    weights : (W_p, W_v, W_l) or FaceMetric
        Weights of the start-point (mm), velocity (rad) and length (mm) terms (the paper's
        metric with those weights), or a whole metric.
    params : GeodesicParams or dict, optional
        Path-straightening parameters; `T`, `tol`, `max_iter` override single fields.

    Returns
    -------
    FaceDistance

    Raises
    ------
    GeometryError
        When the faces have different levels, ``K`` or ``N``, bad velocity arrays, or a
        metric for other ``K`` or ``N``.
    """
    check_compatible(a, b)
    m = resolve_metric(weights, a.n_levels, a.n_samples)
    p = resolve_params(params, GeodesicParams().tol, T=T, tol=tol, max_iter=max_iter)
    mask = _common_valid(a, b)
    both = _common_samples(a, b, mask)
    dc = np.full(a.n_levels, np.nan)
    dc[mask] = _curve_distances(a.velocity[mask], b.velocity[mask], m, p,
                                np.flatnonzero(mask), None if both is None else both[mask])
    dl = level_step(a)
    total, s, v, ln = _combine(dl, np.sum((a.start - b.start) ** 2, axis=-1), dc ** 2,
                               (a.length - b.length) ** 2, m, mask, _closed_in_both(a, b, mask))
    return FaceDistance(float(total), float(s), float(v), float(ln), m.weights, dc, m.name,
                        int(mask.sum()))


def _pair_values(faces: Sequence[Face], pa: np.ndarray, pb: np.ndarray, metric: FaceMetric,
                 p: GeodesicParams, chunk: int, workers: int, show_progress: bool | None):
    """``d_H`` and its parts of the face pairs ``(pa[q], pb[q])`` (P,) each, and the levels
    valid in both (P, K) bool: every curve pair goes to the batched curve geodesic, in chunks
    of `chunk` curve pairs (threads with ``workers > 1``). Pairs stop individually, so a
    pair's numbers do not depend on which other pairs share its call."""
    vel = np.stack([f.velocity for f in faces])           # (F, K, N, 3)
    start = np.stack([f.start for f in faces])            # (F, K, 3)
    length = np.stack([f.length for f in faces])          # (F, K)
    valid = np.stack([np.asarray(f.valid, dtype=bool) for f in faces])   # (F, K)
    k_levels = vel.shape[1]
    smask, partial = _sample_masks(faces)
    common = _pair_common(valid, smask, partial, pa, pb)             # (P, K)
    if len(pa) and not common.any(axis=1).all():
        q = int(np.flatnonzero(~common.any(axis=1))[0])
        raise GeometryError(f"{_face_name(faces[pa[q]], int(pa[q]))} and "
                            f"{_face_name(faces[pb[q]], int(pb[q]))} have no level valid in both")
    need = common & (metric.level[1] > 0)[None, :]                   # d_C used
    pair_i, level_k = np.nonzero(need)
    all_a, all_b = pa[pair_i], pb[pair_i]
    flat_a, flat_b, flat_k = all_a, all_b, level_k
    total_pairs = len(flat_a)
    bounds = [(s, min(s + int(chunk), total_pairs)) for s in range(0, total_pairs, int(chunk))]
    arc = metric.arc

    def run(bound):
        s, e = bound
        return cs.distance(vel[flat_a[s:e], flat_k[s:e]], vel[flat_b[s:e], flat_k[s:e]],
                           params=p, w=None if arc is None else arc[flat_k[s:e]])

    masked = None
    if partial is not None:
        # curve pairs with a sample invalid in either face: measured on the common samples
        # (`curve_space.masked_distance`, no path straightening), the others as always
        flagged = np.flatnonzero(partial[all_a, level_k] | partial[all_b, level_k])
        found, values = [], []
        for s0 in range(0, len(flagged), _MASK_CHUNK):
            idx = flagged[s0:s0 + _MASK_CHUNK]
            both = smask[all_a[idx], level_k[idx]] & smask[all_b[idx], level_k[idx]]
            partly = ~both.all(axis=-1)
            if partly.any():
                sel = idx[partly]
                found.append(sel)
                values.append(cs.masked_distance(
                    vel[all_a[sel], level_k[sel]], vel[all_b[sel], level_k[sel]],
                    both[partly], None if arc is None else arc[level_k[sel]]))
        if found:
            masked, out_masked = np.concatenate(found), np.concatenate(values)
            keep = np.ones(total_pairs, dtype=bool)
            keep[masked] = False
            plain = np.flatnonzero(keep)
            flat_a, flat_b, flat_k = all_a[plain], all_b[plain], level_k[plain]
            total_pairs = len(plain)
            bounds = [(s, min(s + int(chunk), total_pairs))
                      for s in range(0, total_pairs, int(chunk))]

    out = np.empty(total_pairs)
    if workers == 1 or len(bounds) <= 1:
        for bound in progress(bounds, desc="curve geodesics", enabled=show_progress):
            out[bound[0]:bound[1]] = run(bound)
    else:
        with ThreadPoolExecutor(max_workers=int(workers)) as pool:
            for bound, res in zip(bounds, progress(pool.map(run, bounds), desc="curve geodesics",
                                                   total=len(bounds), enabled=show_progress)):
                out[bound[0]:bound[1]] = res
    if masked is not None:
        full_out = np.empty(len(level_k))
        full_out[plain] = out
        full_out[masked] = out_masked
        out = full_out
    dc = np.full((len(pa), k_levels), np.nan)
    dc[pair_i, level_k] = out

    dl = level_step(faces[0])
    tot_u, s_u, v_u, l_u = _combine(
        dl, np.sum((start[pa] - start[pb]) ** 2, axis=-1), dc ** 2,
        (length[pa] - length[pb]) ** 2, metric, common,
        None if partial is None else common & ~(partial[pa] | partial[pb]))
    return tot_u, s_u, v_u, l_u, common


def _check_faces(faces: Sequence[Face], where: str) -> list[Face]:
    faces = list(faces)
    if not faces:
        raise GeometryError(f"{where}: no faces")
    for i, f in enumerate(faces[1:], start=1):
        check_compatible(faces[0], f, _face_name(faces[0], 0), _face_name(f, i))
    return faces


@dataclass(frozen=True)
class PairDistances:
    """``d_H`` of a list of face pairs: entry ``q`` is ``d_H(faces[pairs[q, 0]],
    faces[pairs[q, 1]])``; the three parts as in `FaceDistance`.

    Attributes
    ----------
    pairs : (P, 2) int
        Indices into the list of faces.
    total, start, velocity, length : (P,) float
    levels_used : (P,) int
        Levels valid in both faces of each pair.
    metric : FaceMetric
    params : GeodesicParams
    """

    pairs: np.ndarray
    total: np.ndarray
    start: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    levels_used: np.ndarray
    metric: FaceMetric
    params: GeodesicParams


def pair_distances(faces: Sequence[Face], pairs, weights=DEFAULT_WEIGHTS, *, params=None,
                   T=None, tol=None, max_iter=None, chunk: int = 4096, workers: int = 1,
                   show_progress: bool | None = None) -> PairDistances:
    """Distances in H between the listed pairs of `faces`.

    The same computation as `pairwise_distances` (one batched curve geodesic per curve pair,
    each pair stopping on its own): a pair's numbers are the ones `pairwise_distances` gives
    it, bit for bit in the tests' runs, and to about 1e-12 relative between workflow jobs
    that batch other pairs with it (sums in another order). A pair ``(i, i)`` is 0.

    Parameters
    ----------
    faces : sequence of Face
        All with the same levels, ``K`` and ``N``.
    pairs : (P, 2) int
        Index pairs into `faces`.
    weights, params, T, tol, max_iter, chunk, workers, show_progress
        As in `pairwise_distances`.

    Returns
    -------
    PairDistances
    """
    faces = _check_faces(faces, "pair_distances")
    metric = resolve_metric(weights, faces[0].n_levels, faces[0].n_samples)
    pairs = np.asarray(pairs, dtype=np.int64)
    if pairs.size == 0:
        pairs = pairs.reshape(0, 2)
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        raise GeometryError(f"pair_distances: pairs must have shape (P, 2), got {pairs.shape}")
    n_faces = len(faces)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n_faces):
        raise GeometryError(f"pair_distances: pairs must index the {n_faces} faces")
    p = resolve_params(params, GeodesicParams().tol, T=T, tol=tol, max_iter=max_iter)
    if int(chunk) < 1 or int(workers) < 1:
        raise GeometryError("pair_distances: chunk and workers must be >= 1")
    lo = np.minimum(pairs[:, 0], pairs[:, 1])
    hi = np.maximum(pairs[:, 0], pairs[:, 1])
    off = lo != hi
    keys, inverse = np.unique(lo[off] * n_faces + hi[off], return_inverse=True)
    pa, pb = keys // n_faces, keys % n_faces
    vals = _pair_values(faces, pa, pb, metric, p, chunk, workers, show_progress)
    out = []
    for v in vals[:4]:
        full = np.zeros(len(pairs))
        full[off] = v[inverse.ravel()]
        out.append(full)
    valid = np.stack([np.asarray(f.valid, dtype=bool) for f in faces])
    smask, partial = _sample_masks(faces)
    used = _pair_common(valid, smask, partial, pairs[:, 0], pairs[:, 1]).sum(
        axis=-1).astype(np.int64)
    return PairDistances(pairs, *out, used, metric, p)


@dataclass(frozen=True)
class PairwiseDistances:
    """A block of the distance matrix: entry ``[r, c]`` is ``d_H(faces[rows[r]],
    faces[cols[c]])``; the three parts as in `FaceDistance`.

    Attributes
    ----------
    total, start, velocity, length : (R, C) float
    rows, cols : (R,), (C,) int
        Indices into the list of faces.
    weights : (float, float, float)
    params : GeodesicParams
    metric : FaceMetric
    levels_used : (R, C) int
        Levels valid in both faces of each pair (``K`` when every level is valid; the
        diagonal holds the face's own count).
    """

    total: np.ndarray
    start: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    weights: tuple[float, float, float]
    params: GeodesicParams
    metric: FaceMetric | None = None
    levels_used: np.ndarray | None = None


def pairwise_distances(faces: Sequence[Face], rows=None, cols=None, weights=DEFAULT_WEIGHTS,
                       *, params=None, T=None, tol=None, max_iter=None,
                       chunk: int = 4096, workers: int = 1,
                       show_progress: bool | None = None) -> PairwiseDistances:
    """Distances in H between all pairs of `faces`, or a block of rows and columns.

    Every curve pair of the block (each unordered pair of faces once, the diagonal skipped,
    times ``K`` levels) goes to the batched curve geodesic together, in chunks of `chunk`
    curve pairs (a memory bound; with ``workers > 1`` chunks run in parallel threads, the
    compiled kernel releases the GIL). Pairs stop individually, so chunking does not change
    the result.

    Parameters
    ----------
    faces : sequence of Face
        All with the same levels, ``K`` and ``N``.
    rows, cols : sequence of int, optional
        Indices of the block (default: all faces).
    weights : (W_p, W_v, W_l) or FaceMetric
        Part weights of the paper's metric, or a whole metric (levels with ``b_k = 0`` skip
        their curve geodesics).
    params : GeodesicParams or dict, optional
    chunk : int
        Curve pairs per kernel call.
    workers : int
        Threads.
    show_progress : bool, optional
        Progress bar over chunks (default: only on a terminal).

    Returns
    -------
    PairwiseDistances
    """
    faces = _check_faces(faces, "pairwise_distances")
    metric = resolve_metric(weights, faces[0].n_levels, faces[0].n_samples)
    w = metric.weights
    n_faces = len(faces)
    rows = np.arange(n_faces) if rows is None else np.asarray(rows, dtype=np.int64).ravel()
    cols = np.arange(n_faces) if cols is None else np.asarray(cols, dtype=np.int64).ravel()
    for name, idx in (("rows", rows), ("cols", cols)):
        if idx.size and (idx.min() < 0 or idx.max() >= n_faces):
            raise GeometryError(f"pairwise_distances: {name} must index the {n_faces} faces")
    p = resolve_params(params, GeodesicParams().tol, T=T, tol=tol, max_iter=max_iter)
    if int(chunk) < 1 or int(workers) < 1:
        raise GeometryError("pairwise_distances: chunk and workers must be >= 1")

    # the unordered pairs needed
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    lo = np.minimum(rr, cc).ravel()
    hi = np.maximum(rr, cc).ravel()
    off = lo != hi
    keys = np.unique(lo[off] * n_faces + hi[off])
    pa, pb = keys // n_faces, keys % n_faces

    tot_u, s_u, v_u, l_u, _ = _pair_values(faces, pa, pb, metric, p, chunk, workers,
                                           show_progress)
    valid = np.stack([np.asarray(f.valid, dtype=bool) for f in faces])   # (F, K)
    result = {name: np.zeros((len(rows), len(cols))) for name in ("total", "start", "velocity",
                                                                  "length")}
    if len(keys):
        mask = rr != cc
        index = np.searchsorted(keys, np.minimum(rr, cc) * n_faces + np.maximum(rr, cc))
        for name, vals in (("total", tot_u), ("start", s_u), ("velocity", v_u),
                           ("length", l_u)):
            result[name][mask] = vals[index[mask]]
    smask, partial = _sample_masks(faces)
    used = _pair_common(valid, smask, partial, rr.ravel(), cc.ravel()).sum(
        axis=-1).astype(np.int64).reshape(rr.shape)
    return PairwiseDistances(result["total"], result["start"], result["velocity"],
                             result["length"], rows, cols, w, p, metric, used)


# --------------------------------------------------------------------------------------------
# geodesics, surfaces, deformations

@dataclass
class FaceGeodesic:
    """A geodesic in H between two faces (Proposition 1).

    Attributes
    ----------
    a, b : Face
        The end faces.
    curves : CurveGeodesic
        The ``K`` curve geodesics (path ``(K, T + 1, N, 3)``), one batched call, each under
        its level's weights ``w_k``.
    metric : FaceMetric or None
        The metric the geodesic was computed under (None: the paper's).
    sample_factor : (K,) float or None
        With partial levels: each level's ``int w ds / int w m ds`` (1 where every sample
        is valid in both; `curve_space.masked_weights`), the factor of its squared curve
        distance and energy; the curve geodesics are then taken under ``w m``. None: no
        invalid sample.
    """

    a: Face
    b: Face
    curves: CurveGeodesic
    metric: FaceMetric | None = None
    sample_factor: np.ndarray | None = None

    def _metric(self, weights) -> FaceMetric:
        if weights is None:
            weights = self.metric if self.metric is not None else DEFAULT_WEIGHTS
        m = resolve_metric(weights, self.a.n_levels, self.a.n_samples)
        own = self.metric.arc if self.metric is not None else None
        if not ((m.arc is None and own is None) or (m.arc is not None and own is not None
                                                    and np.array_equal(m.arc, own))):
            raise GeometryError(f"metric {m.name!r} weighs the curve samples differently from "
                                "the one this geodesic was computed under")
        return m

    @property
    def T(self) -> int:
        return int(self.curves.params.T)

    @property
    def times(self) -> np.ndarray:
        """``(T + 1,)`` times of the path's samples, ``tau / T``."""
        return np.arange(self.T + 1) / self.T

    def at(self, t: float) -> Face:
        """The face at time `t` in [0, 1]: ``p`` and ``l`` interpolated linearly, ``v`` from
        the straightened path (between its samples: pointwise great circles, projected onto
        C)."""
        t = float(t)
        if not 0.0 <= t <= 1.0:
            raise GeometryError(f"geodesic time must lie in [0, 1], got {t}")
        path = self.curves.path
        x = t * self.T
        i = min(int(math.floor(x)), self.T - 1)
        frac = x - i
        if frac <= 1e-12:
            v = path[:, i]
        elif frac >= 1.0 - 1e-12:
            v = path[:, i + 1]
        else:
            v = cs.project_to_curves(cs.sphere_exp(path[:, i], frac * cs.sphere_log(
                path[:, i], path[:, i + 1])), w=self.curves.weights)
        start = (1.0 - t) * self.a.start + t * self.b.start
        length = (1.0 - t) * self.a.length + t * self.b.length
        face = Face(levels=self.a.levels.copy(), start=start, velocity=v, length=length,
                    attrs={"geodesic_time": t},
                    valid=np.asarray(self.a.valid, bool) & np.asarray(self.b.valid, bool))
        face.points = face.curve_points()
        return face

    def distance(self, weights=None) -> FaceDistance:
        """``d_H`` from the straightened paths (see `distance`); `weights`: part weights or a
        metric with the same curve weights (default: the geodesic's own metric)."""
        m = self._metric(weights)
        mask = _common_valid(self.a, self.b)
        dl = level_step(self.a)
        length = self.curves.length
        if self.sample_factor is not None:
            length = length * np.sqrt(self.sample_factor)
        dc = np.where(mask, length, np.nan)
        total, s, v, ln = _combine(dl, np.sum((self.a.start - self.b.start) ** 2, axis=-1),
                                   dc ** 2, (self.a.length - self.b.length) ** 2, m, mask,
                                   _closed_in_both(self.a, self.b, mask))
        return FaceDistance(float(total), float(s), float(v), float(ln), m.weights, dc, m.name,
                            int(mask.sum()))

    def energy(self, weights=None) -> np.ndarray:
        """Path energy in H at each straightening iteration, ``(I + 1,)``:
        ``sum_k dlambda (A_k |dp|^2 / 2 + B_k E_C,k + C_k dl^2 / 2)`` (``A, B, C``: the
        metric's coefficients, ``W`` for the paper's), where a level that stopped keeps its
        final curve energy ``E_C,k``."""
        m = self._metric(weights)
        mask = _common_valid(self.a, self.b)
        coef = effective_coefficients(m, mask, _closed_in_both(self.a, self.b, mask))
        e = self.curves.energy.copy()                     # (K, I + 1), NaN after stopping
        if self.sample_factor is not None:
            e *= self.sample_factor[:, None]
        for k in range(e.shape[0]):
            last = int(self.curves.iterations[k])
            e[k, last + 1:] = e[k, last]
        dl = level_step(self.a)
        fixed = 0.5 * (coef[0] * np.sum((self.a.start - self.b.start) ** 2, axis=-1)
                       + coef[2] * (self.a.length - self.b.length) ** 2)
        e = np.where(coef[1][:, None] > 0, e, 0.0)
        return dl * (np.sum(fixed) + (coef[1][:, None] * e).sum(axis=0))


def geodesic(a: Face, b: Face, *, params=None, T=None, tol=None, max_iter=None,
             metric=None) -> FaceGeodesic:
    """The geodesic in H from face `a` to face `b` (Proposition 1).

    Straight lines in ``p`` and ``l``; the ``K`` velocity curves straightened in one batched
    call. The default stopping tolerance is ``CURVE_LOG_TOL`` (the paths and their initial
    velocities are wanted, not only the lengths).

    Parameters
    ----------
    a, b : Face
        Faces with the same levels, ``K`` and ``N``.
    params : GeodesicParams or dict, optional
        `T`, `tol`, `max_iter` override single fields.
    metric : FaceMetric, optional
        Each level's curve geodesic is taken under its weights ``w_k`` (default: the paper's
        metric). Every level is straightened, whatever its weight: the path is wanted.
        With partial levels, under ``w_k m`` (the samples valid in both; module docstring).

    Returns
    -------
    FaceGeodesic
    """
    check_compatible(a, b)
    m = None if metric is None else resolve_metric(metric, a.n_levels, a.n_samples)
    p = resolve_params(params, CURVE_LOG_TOL, T=T, tol=tol, max_iter=max_iter)
    w = None if m is None else m.arc
    names = (f"{_face_name(a)} velocity", f"{_face_name(b)} velocity")
    both = _common_samples(a, b, _common_valid(a, b)) if (
        a.partial_levels.any() or b.partial_levels.any()) else None
    if both is None:
        curves = cs.geodesic(a.velocity, b.velocity, params=p, names=names, w=w)
        return FaceGeodesic(a, b, curves, m)
    curves, factor = _level_geodesics(a.velocity, b.velocity, w, both, p, names)
    return FaceGeodesic(a, b, curves, m, factor)


def _level_geodesics(va: np.ndarray, vb: np.ndarray, arc: np.ndarray | None, both: np.ndarray,
                     p: GeodesicParams, names) -> tuple[CurveGeodesic, np.ndarray]:
    """The ``K`` curve geodesics of two faces with partial levels: path straightening at
    the levels whose samples are all valid in both, `curve_space.masked_geodesic` at the
    others; and each level's squared-distance factor (K,) (1 at the first kind)."""
    k_levels, n = both.shape
    base = np.ones((k_levels, n)) if arc is None else np.array(arc, dtype=np.float64)
    part = ~both.all(axis=-1)
    pieces = {}
    plain = np.flatnonzero(~part)
    if len(plain):
        pieces["plain"] = (plain, cs.geodesic(va[plain], vb[plain], params=p, names=names,
                                              w=None if arc is None else base[plain]))
    masked = np.flatnonzero(part)
    pieces["masked"] = (masked, cs.masked_geodesic(va[masked], vb[masked], both[masked],
                                                   base[masked], params=p, names=names))
    weights, factor = cs.masked_weights(base, both, n)
    cols = max(res.energy.shape[-1] for _, res in pieces.values())
    t_steps = int(p.T)
    out = {"length": np.empty(k_levels), "path": np.empty((k_levels, t_steps + 1, n, 3)),
           "energy": np.full((k_levels, cols), np.nan),
           "gradient": np.full((k_levels, cols), np.nan),
           "iterations": np.zeros(k_levels, dtype=np.int64),
           "status": np.zeros(k_levels, dtype=np.int64),
           "converged": np.zeros(k_levels, dtype=bool), "initial_length": np.empty(k_levels)}
    for idx, res in pieces.values():
        for key in ("length", "path", "iterations", "status", "converged", "initial_length"):
            out[key][idx] = getattr(res, key)
        out["energy"][idx, :res.energy.shape[-1]] = res.energy
        out["gradient"][idx, :res.gradient.shape[-1]] = res.gradient
    return CurveGeodesic(params=p, weights=weights, **out), factor


def face_mesh(face: Face) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a face's curves: a ``(lambda, s)`` grid plus a fan to the nose tip.

    Vertex 0 is the nose tip (the origin); vertex ``1 + k N + i`` is sample ``i`` of level
    ``k`` (`Face.curve_points`). Triangles are oriented so that the normals point out of the
    face (the curves run counter-clockwise seen from outside).

    Returns
    -------
    vertices : (1 + K N, 3) float, mm
    triangles : (N + 2 (K - 1) N, 3) int32
    """
    pts = face.curve_points()
    vertices = np.concatenate([np.zeros((1, 3)), pts.reshape(-1, 3)])
    return vertices, ring_grid_triangles(*pts.shape[:2])


def ring_grid_triangles(n_rings: int, n_samples: int) -> np.ndarray:
    """Triangles (N + 2 (K - 1) N, 3) int32 of `n_rings` closed rings of `n_samples` points
    round a tip: vertex 0 is the tip, vertex ``1 + k N + i`` is sample ``i`` of ring ``k``;
    a fan from the tip to ring 0, then two triangles per grid cell, normals out of the face
    when the rings run counter-clockwise seen from outside."""
    i = np.arange(n_samples)
    j = (i + 1) % n_samples
    tris = [np.stack([np.zeros(n_samples, dtype=np.int64), 1 + i, 1 + j], axis=1)]
    for k in range(n_rings - 1):
        inner_i, inner_j = 1 + k * n_samples + i, 1 + k * n_samples + j
        outer_i, outer_j = inner_i + n_samples, inner_j + n_samples
        tris.append(np.stack([inner_i, outer_i, outer_j], axis=1))
        tris.append(np.stack([inner_i, outer_j, inner_j], axis=1))
    return np.concatenate(tris).astype(np.int32)


def surfaces_along(geo: FaceGeodesic, times=5) -> list[tuple[np.ndarray, np.ndarray]]:
    """Surfaces along a geodesic in H: at each time rebuild every curve and mesh them
    (`face_mesh`: a ``(lambda, s)`` grid plus a fan to the nose tip).

    Parameters
    ----------
    geo : FaceGeodesic
    times : int or sequence of float
        Times in [0, 1], or a count of equally spaced times from 0 to 1 (the paper shows 5).

    Returns
    -------
    list of (vertices (1 + K N, 3) float mm, triangles (M, 3) int32)
        One per time; all share the same triangles.
    """
    if np.ndim(times) == 0:
        count = int(times)
        if count < 2:
            raise GeometryError(f"surfaces_along needs at least 2 times, got {times}")
        times = np.linspace(0.0, 1.0, count)
    return [face_mesh(geo.at(float(t))) for t in times]


def deformation_field(geo: FaceGeodesic, vectors: bool = False) -> np.ndarray:
    """The deformation field ``|dPsi/dt (0)|`` at each point of the first face.

    ``Psi_lambda(t)(s_i) = p(t) + (l(t) / N) sum_{j<i} v_j(t)``, so
    ``dPsi/dt(0) = (p_b - p_a) + ((l_b - l_a) / N) sum_{j<i} v_j + (l_a / N) sum_{j<i} f_j``,
    with ``f`` the initial velocity (shooting vector) of each level's curve geodesic.

    Parameters
    ----------
    geo : FaceGeodesic
    vectors : bool
        Return the vectors ``dPsi/dt(0)`` instead of their magnitudes.

    Returns
    -------
    (K, N) float, mm per unit time (or (K, N, 3) with `vectors`)
        At the points ``geo.a.curve_points()`` (the nose tip does not move).
    """
    a, b = geo.a, geo.b
    n = a.n_samples
    f = geo.curves.shooting_vector()                                     # (K, N, 3)

    def cumulative(x):
        c = np.cumsum(x, axis=1)
        return np.concatenate([np.zeros_like(c[:, :1]), c[:, :-1]], axis=1)

    field = ((b.start - a.start)[:, None, :]
             + ((b.length - a.length) / n)[:, None, None] * cumulative(a.velocity)
             + (a.length / n)[:, None, None] * cumulative(f))
    return field if vectors else np.linalg.norm(field, axis=-1)
