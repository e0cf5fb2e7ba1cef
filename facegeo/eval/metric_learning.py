"""Fitted face metrics: features, the fit on training identities, and the metric file format.

A `facegeo.geometry.face_space.FaceMetric` weighs every level ``k``, every arc of the curve parameter
``s`` and each of the three parts (start point, velocity, length). This module chooses those
weights on a *training* data set (identities that are never tested) and saves them as a JSON
file that a later run reads (docs/method.md section 7).

Features (per unordered pair of training faces)
-----------------------------------------------
For each level ``k`` (``dlambda = L / K``):

- start: ``dlambda |p_a - p_b|^2`` (mm^3);
- velocity, per arc ``j`` of ``n_arcs`` equal arcs of ``s`` (arc 0 centred on the start point,
  the forehead; arc ``n_arcs / 2`` on the chin): ``dlambda (2 pi / N) sum_{i in arc j}
  theta_i^2``, with ``theta_i`` the great-circle angle between the two curves' velocity
  samples. This is the squared length of the pointwise great-circle path under weights that
  are 1 on the arc and 0 elsewhere; the geodesic of C is at most 0.13% shorter on facial curves
  (docs/method.md section 3), so ``sum_j beta_kj x_kj`` is the squared ``d_C`` of level ``k`` under
  arc weights ``beta_kj`` to that accuracy;
- length: ``dlambda (l_a - l_b)^2`` (mm^3).

Each part is divided by its scale ``sigma_part^2``: the mean over training impostor pairs of
that part's sum over levels (and arcs), so that the three parts have comparable magnitudes
(mm^3 against mm rad^2) and the uniform weights of a part are its paper weights.

Criterion and regulariser
-------------------------
Genuine against impostor pairs by logistic regression on the squared distance:
``P(genuine | x) = sigmoid(b - sum_j beta_j x_j)`` with ``beta >= 0`` (so that
``d^2 = sum_j beta_j x_j`` is the squared distance of a Riemannian metric: non-negative
weights), the classes weighed equally (there are about 20 impostor pairs per genuine one),
plus an L2 penalty toward uniform weights within each part,
``(lambda / 2) (sum_part sum_{j in part} (beta_j - u_part)^2 + RIDGE sum_j beta_j^2)`` with
the three ``u_part`` free: as ``lambda`` grows the fit tends to the paper's metric with three
tuned part weights, and with ``lambda = 0`` every level and arc is free. The small ridge term
(`RIDGE`) keeps the problem bounded when the training pairs are separable (the scale of the
squared distance would otherwise grow without end). ``lambda`` is chosen by cross-validation over
training *subjects* (folds of whole identities, so that a fold's genuine pairs are never seen)
on the regularisation path `LAMBDA_GRID`, solved from the largest strength down, each fit
warm-started from the previous one with at most `PATH_MAX_ITER` L-BFGS-B iterations (exact
gradients). The selection criterion is the verification the metric is for: the held-out
partial AUC of the ROC at FAR <= `SELECTION_MAX_FAR` (the held-out log-loss, EER and VR are
recorded beside it). As ``lambda`` goes to 0 the logistic fit tends to the maximum-margin
non-negative separator of the training pairs (Rosset, Zhu and Hastie 2004), set by the
hardest genuine and impostor pairs: the regime that decides the verification rate at a low
FAR, and the one that cross-validation picks once there are enough training identities (a few
tens). With 8 identities it picked ``lambda = 1e-5``; with 40, ``1e-9`` or ``1e-10``.

The velocity weights of level ``k`` become ``b_k = mean_j beta_kj`` and the per-sample weights
``w_k(s_i) = beta_{k, arc(i)} / b_k``, floored at `ARC_FLOOR` (a sample of weight 0 would make
the normal space of C singular: the projection divides by ``w``) and renormalised to mean 1;
a level whose arcs all have weight 0 gets ``b_k = 0`` and its curve geodesics are skipped.

File format (JSON, ``format: facegeo-metric``, version 1)
--------------------------------------------------------
``weights``, ``scale``, ``level`` (per part, ``K`` numbers), ``arc`` (``K x N`` or null),
``levels`` (the ``lambda_k`` of the training faces, mm), ``n_samples``, ``n_arcs``,
``arc_coefficients`` (``K x n_arcs``, the raw ``beta``), ``criterion``, ``regulariser``,
``lambda``, ``cross_validation``, ``training`` (what the training set was: a description
given by the caller, number of scans, subjects, expressions, pairs), ``impostor_stats``
(mean and standard deviation of the fitted distance over training impostor pairs, for score
normalisation), ``facegeo_version``, ``fit_seconds``.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from facegeo.core.errors import FacegeoError, MetricError
from facegeo.geometry.face import Face

__all__ = [
    "ARC_FLOOR",
    "FORMAT",
    "LAMBDA_GRID",
    "PATH_MAX_ITER",
    "SELECTION_MAX_FAR",
    "MetricFit",
    "arc_index",
    "cv_folds",
    "fit_fusion",
    "fit_metric",
    "metric_from_dict",
    "metric_to_dict",
    "pair_features",
    "read_metric",
    "write_metric",
]

FORMAT = "facegeo-metric"
VERSION = 1

#: Smallest per-sample weight of C's metric, relative to the level's mean weight.
ARC_FLOOR = 0.05

#: Relative weight of the ridge term (toward 0) beside the penalty toward uniform weights.
RIDGE = 0.01

#: Regularisation strengths tried by cross-validation (penalty on the mean loss), solved
#: from the largest down, each fit warm-started from the previous one (a regularisation path).
LAMBDA_GRID = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)

#: Penalty strength of the fusion weights (`fit_fusion`).
FUSION_LAMBDA = 1e-3

#: L-BFGS-B iterations at most per strength of the path.
PATH_MAX_ITER = 200

#: The cross-validation criterion: held-out partial AUC of the ROC up to this false-accept
#: rate (normalised to [0, 1]).
SELECTION_MAX_FAR = 0.01

CRITERION = ("class-balanced logistic regression, genuine against impostor pairs of the "
             "training set, on per-level, per-arc, per-part squared differences "
             "(P(genuine) = sigmoid(b - sum_j beta_j x_j), beta >= 0)")
REGULARISER = ("L2 toward uniform weights within each part: (lambda / 2) (sum_part "
               "sum_j (beta_j - u_part)^2 + 0.01 sum_j beta_j^2), u_part free; lambda on a "
               "warm-started path from 1e-2 down to 1e-10 (at most 200 L-BFGS-B iterations "
               "each), chosen by cross-validation over training subjects: the largest "
               "held-out partial AUC of the ROC at FAR <= 0.01")


# --------------------------------------------------------------------------------------------
# features

def arc_index(n_samples: int, n_arcs: int) -> np.ndarray:
    """Arc of each sample ``s_i``, (N,) int: ``n_arcs`` equal arcs, arc 0 centred on ``s = 0``
    (the start point on the symmetry plane, forehead side), numbered along the curve."""
    if n_arcs < 1 or n_arcs > n_samples:
        raise MetricError(f"n_arcs must lie in [1, N = {n_samples}], got {n_arcs}")
    i = np.arange(n_samples)
    return (np.floor((i + 0.5 * n_samples / n_arcs) * n_arcs / n_samples).astype(np.int64)
            % n_arcs)


def _stack(faces: Sequence[Face]):
    faces = list(faces)
    if len(faces) < 2:
        raise MetricError(f"a fit needs at least 2 faces, got {len(faces)}")
    for i, f in enumerate(faces[1:], start=1):
        fs.check_compatible(faces[0], f, fs._face_name(faces[0], 0), fs._face_name(f, i))
    return (np.stack([f.start for f in faces]), np.stack([f.velocity for f in faces]),
            np.stack([f.length for f in faces]))


def pair_features(faces: Sequence[Face], pairs: np.ndarray, n_arcs: int = 8,
                  chunk: int = 2000) -> dict[str, np.ndarray]:
    """Per-level (and per-arc) squared differences of face pairs, unscaled.

    Parameters
    ----------
    faces : sequence of Face
        Faces with the same levels, ``K`` and ``N``.
    pairs : (P, 2) int
        Index pairs into `faces`.
    n_arcs : int
        Arcs of ``s`` for the velocity part (`arc_index`).
    chunk : int
        Pairs per vectorised step (a memory bound).

    Returns
    -------
    dict
        ``start (P, K)`` mm^3, ``velocity (P, K, n_arcs)`` mm rad^2, ``length (P, K)`` mm^3,
        each already multiplied by ``dlambda`` (see the module notes).
    """
    start, vel, length = _stack(faces)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    n_faces, k_levels, n = vel.shape[:3]
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n_faces):
        raise MetricError(f"pairs must index the {n_faces} faces")
    dl = fs.level_step(faces[0])
    arcs = arc_index(n, n_arcs)
    onehot = np.zeros((n, n_arcs))
    onehot[np.arange(n), arcs] = 1.0
    a, b = pairs[:, 0], pairs[:, 1]
    valid = np.stack([np.asarray(f.valid, dtype=bool) for f in faces])
    smask, partial = fs._sample_masks(faces)
    if smask is not None or not valid.all():
        return _masked_features(start, vel, length, valid, smask, partial, a, b, dl, onehot,
                                int(chunk))
    out_v = np.empty((len(pairs), k_levels, n_arcs))
    for s in range(0, len(pairs), int(chunk)):
        e = min(s + int(chunk), len(pairs))
        ang = cs.sphere_angle(vel[a[s:e]], vel[b[s:e]])               # (c, K, N)
        out_v[s:e] = (ang * ang) @ onehot * (dl * cs.TWO_PI / n)
    return {"start": dl * np.sum((start[a] - start[b]) ** 2, axis=-1),
            "velocity": out_v,
            "length": dl * (length[a] - length[b]) ** 2}


def _impute_levels(x: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Each pair's unknown entries (P, K, ...) replaced by the mean of its known ones over the
    levels (axis 1), per trailing index; 0 where none is known."""
    k = known.reshape(known.shape + (1,) * (x.ndim - known.ndim))
    total = np.where(k, x, 0.0).sum(axis=1, keepdims=True)
    count = np.broadcast_to(k, x.shape).sum(axis=1, keepdims=True)
    mean = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return np.where(k, x, mean)


def _masked_features(start, vel, length, valid, smask, partial, a, b, dl, onehot, chunk):
    """`pair_features` of faces with missing levels or partial levels, as the distance
    renormalises them (`facegeo.geometry.face_space`): an unknown entry takes the mean of the
    known ones of its pair, so that a feature is what it would be with every sample there.

    A level counts for a pair where it is valid in both faces (with at least
    ``PARTIAL_MIN_VALID_FRACTION N`` samples valid in both where partial); within it, the
    velocity of a sample invalid in either face is the mean over its level's common samples;
    a level that does not count takes, per part and arc, the mean over the pair's levels that
    do; the length part also treats a level partial in either face as unknown.
    """
    n_pairs, (k_levels, n) = len(a), vel.shape[1:3]
    n_arcs = onehot.shape[1]
    common = fs._pair_common(valid, smask, partial, a, b)               # (P, K)
    out_v = np.empty((n_pairs, k_levels, n_arcs))
    for s0 in range(0, n_pairs, chunk):
        e = min(s0 + chunk, n_pairs)
        ang2 = cs.sphere_angle(vel[a[s0:e]], vel[b[s0:e]]) ** 2            # (c, K, N)
        if smask is not None:
            both = smask[a[s0:e]] & smask[b[s0:e]]
            cnt = both.sum(axis=-1, keepdims=True)
            mean = np.where(both, ang2, 0.0).sum(axis=-1, keepdims=True) / np.maximum(cnt, 1)
            ang2 = np.where(both, ang2, mean)
        out_v[s0:e] = ang2 @ onehot * (dl * cs.TWO_PI / n)
    closed = common if partial is None else common & ~(partial[a] | partial[b])
    return {"start": dl * _impute_levels(np.sum((start[a] - start[b]) ** 2, axis=-1), common),
            "velocity": _impute_levels(out_v, common),
            "length": dl * _impute_levels((length[a] - length[b]) ** 2, closed)}


def _design(feat: dict[str, np.ndarray], scale2: np.ndarray) -> np.ndarray:
    """Columns: start (K), velocity (K * n_arcs, level-major), length (K); scaled by part."""
    p = feat["start"].shape[0]
    return np.concatenate([feat["start"] / scale2[0],
                           feat["velocity"].reshape(p, -1) / scale2[1],
                           feat["length"] / scale2[2]], axis=1)


# --------------------------------------------------------------------------------------------
# the penalised, non-negative logistic regression

def _fit_logistic(x: np.ndarray, y: np.ndarray, groups: np.ndarray, lam: float,
                  init: np.ndarray | None = None, max_iter: int = 500):
    """Minimise the class-balanced logistic loss of ``sigmoid(b - x beta)`` plus the L2
    penalty toward per-group uniform weights. Returns (b, beta (F,), u (G,), loss)."""
    from scipy.optimize import minimize

    n_feat = x.shape[1]
    n_groups = int(groups.max()) + 1
    sw = np.where(y, 0.5 / max(int(y.sum()), 1), 0.5 / max(int((~y).sum()), 1))
    sign = np.where(y, 1.0, -1.0)

    def fun(theta):
        b, beta, u = theta[0], theta[1:1 + n_feat], theta[1 + n_feat:]
        z = b - x @ beta
        m = sign * z                                 # margin: large when correct
        loss_i = np.logaddexp(0.0, -m)
        dev = beta - u[groups]
        f = float(sw @ loss_i) + 0.5 * lam * (float(dev @ dev) + RIDGE * float(beta @ beta))
        r = -sw * sign * (1.0 / (1.0 + np.exp(np.clip(m, -700, 700))))   # d loss / d z
        g_b = r.sum()
        g_beta = -(x.T @ r) + lam * (dev + RIDGE * beta)
        g_u = -lam * np.bincount(groups, weights=dev, minlength=n_groups)
        return f, np.concatenate([[g_b], g_beta, g_u])

    if init is None:
        # start from uniform weights with the intercept at the median score
        beta0 = np.full(n_feat, 1.0 / n_feat * 3.0)
        z = x @ beta0
        init = np.concatenate([[float(np.median(z))], beta0, np.full(n_groups, beta0[0])])
    bounds = [(None, None)] + [(0.0, None)] * n_feat + [(0.0, None)] * n_groups
    res = minimize(fun, init, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": int(max_iter), "ftol": 1e-12, "gtol": 1e-9})
    th = res.x
    return th[0], th[1:1 + n_feat], th[1 + n_feat:], float(res.fun), th


def _balanced_logloss(x, y, b, beta) -> float:
    sign = np.where(y, 1.0, -1.0)
    loss = np.logaddexp(0.0, -sign * (b - x @ beta))
    return 0.5 * float(loss[y].mean()) + 0.5 * float(loss[~y].mean())


def cv_folds(subjects, n_folds: int, seed: int) -> list[np.ndarray]:
    """The cross-validation folds of `fit_metric` over training subjects: lists of subjects.

    ``max(2, min(n_folds, n_subjects // 2))`` folds (at least 2 subjects each, so that a
    held-out fold has impostor pairs), subjects shuffled by `seed`."""
    subjects = np.asarray([str(x) for x in subjects])
    n_sub = len(set(subjects.tolist()))
    return _subject_folds(subjects, max(2, min(int(n_folds), n_sub // 2)), seed)


def _subject_folds(subjects: np.ndarray, n_folds: int, seed: int) -> list[np.ndarray]:
    uniq = np.array(sorted(set(subjects.tolist())))
    rng = np.random.default_rng(seed)
    order = uniq[rng.permutation(len(uniq))]
    return [order[f::n_folds] for f in range(n_folds)]


# --------------------------------------------------------------------------------------------
# the fit

class MetricFit:
    """Result of `fit_metric`: the metric and everything the file records."""

    def __init__(self, metric: fs.FaceMetric, record: dict[str, Any]):
        self.metric = metric
        self.record = record


def fit_metric(faces: Sequence[Face], subjects: Sequence[str], expressions: Sequence[str] | None
               = None, *, n_arcs: int = 8, lambdas: Sequence[float] = LAMBDA_GRID,
               n_folds: int = 4, seed: int = 0, training: dict | None = None,
               impostor_sample: int = 400, params=None, name: str = "fitted",
               icp: dict | None = None) -> MetricFit:
    """Fit a `FaceMetric` on training faces (genuine against impostor pairs).

    Parameters
    ----------
    faces : sequence of Face
        Training faces (same levels, ``K``, ``N``); identities never used for testing.
    subjects : sequence of str
        Subject of each face (genuine pairs: same subject).
    expressions : sequence of str, optional
        Expression of each face (recorded only).
    n_arcs : int
        Arcs of ``s`` with a weight of their own at each level.
    lambdas : sequence of float
        Regularisation strengths tried (`LAMBDA_GRID`).
    n_folds : int
        Cross-validation folds over subjects (at most the number of subjects; needs >= 2).
    seed : int
        Seed of the fold assignment and of the impostor subsample.
    training : dict, optional
        Description of the training set to record (data set keys, store path ...).
    impostor_sample : int
        Training impostor pairs whose fitted distance (true geodesics) gives the mean and
        standard deviation recorded for score normalisation (fusion); 0 skips.
    params : GeodesicParams or dict, optional
        Path straightening for those distances.
    name : str
    icp : dict, optional
        ICP distances of training pairs, for a fusion rule fitted on training pairs:
        ``pairs`` (list of ``{"a": scan_id, "b": scan_id, "distance": mm}``), ``mean`` and
        ``std`` (over its impostor pairs). The pairs with both scans in one held-out fold
        of the cross-validation (every genuine pair; see `cv_folds`) get an out-of-fold
        fitted distance; `fit_fusion` weighs the two z-scores on them. Recorded as
        ``fusion``.

    Returns
    -------
    MetricFit

    Raises
    ------
    MetricError
        With fewer than 2 subjects, no genuine pairs, or no impostor pairs.
    """
    from threadpoolctl import threadpool_limits

    # the fit is many small matrix-vector products: one BLAS thread is several times faster
    # than a pool of them, which only contend (measured: 10 s against 270 s on 2 loaded cores)
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit_metric(faces, subjects, expressions, n_arcs=n_arcs, lambdas=lambdas,
                           n_folds=n_folds, seed=seed, training=training,
                           impostor_sample=impostor_sample, params=params, name=name, icp=icp)


def _fit_metric(faces, subjects, expressions, *, n_arcs, lambdas, n_folds, seed, training,
                impostor_sample, params, name, icp) -> MetricFit:
    t0 = time.perf_counter()
    faces = list(faces)
    subjects = np.asarray([str(s) for s in subjects])
    if len(subjects) != len(faces):
        raise MetricError(f"fit: {len(faces)} faces but {len(subjects)} subject labels")
    # a training face with missing or partial levels takes part: its pairs' unknown features
    # are filled as the distance renormalises them (`_masked_features`)
    incomplete = [str(f.attrs.get("scan_id", i)) for i, f in enumerate(faces)
                  if not (bool(np.all(f.valid)) and not f.partial_levels.any())]
    n_sub = len(set(subjects.tolist()))
    if n_sub < 2:
        raise MetricError(f"fit: needs at least 2 training subjects, got {n_sub}")
    i, j = np.triu_indices(len(faces), k=1)
    pairs = np.stack([i, j], axis=1)
    y = subjects[i] == subjects[j]
    if not y.any():
        raise MetricError("fit: no genuine pairs (every training subject has one scan)")
    feat = pair_features(faces, pairs, n_arcs=n_arcs)
    k_levels = feat["start"].shape[1]
    n = faces[0].n_samples
    imp = ~y
    scale2 = np.array([feat["start"][imp].sum(axis=1).mean(),
                       feat["velocity"][imp].sum(axis=(1, 2)).mean(),
                       feat["length"][imp].sum(axis=1).mean()])
    if not (np.isfinite(scale2).all() and (scale2 > 0).all()):
        raise MetricError(f"fit: a part does not vary over impostor pairs (spreads {scale2})")
    x = _design(feat, scale2)
    groups = np.concatenate([np.zeros(k_levels, int), np.ones(k_levels * n_arcs, int),
                             np.full(k_levels, 2)])

    sel = _cross_validated_fit(x, y, groups, subjects, i, j, lambdas, n_folds, seed)
    lam, b, beta, u, loss = sel["lambda"], sel["b"], sel["beta"], sel["u"], sel["loss"]
    cv, folds, oof = sel["cv"], sel["folds"], sel["oof"]

    # the metric
    beta_s = beta[:k_levels]
    beta_v = beta[k_levels:k_levels * (1 + n_arcs)].reshape(k_levels, n_arcs)
    beta_l = beta[k_levels * (1 + n_arcs):]
    b_k = beta_v.mean(axis=1)
    arcs = arc_index(n, n_arcs)
    arc_w = np.ones((k_levels, n))
    for k in range(k_levels):
        if b_k[k] > 0:
            rel = np.maximum(beta_v[k] / b_k[k], ARC_FLOOR)
            per_sample = rel[arcs]
            arc_w[k] = per_sample / per_sample.mean()
    scale = tuple(float(math.sqrt(s)) for s in scale2)
    record = {
        "criterion": CRITERION,
        "regulariser": REGULARISER,
        "lambda": float(lam),
        "cross_validation": {"folds": len(folds), "by": "subject", "seed": int(seed),
                             "criterion": f"held-out partial AUC at FAR <= {SELECTION_MAX_FAR}",
                             "path_max_iter": PATH_MAX_ITER, "grid": cv},
        "intercept": float(b),
        "uniform_values": {p: float(v) for p, v in zip(fs.PARTS, u)},
        "training_loss": loss,
        "n_parameters": int(x.shape[1]),
        "n_arcs": int(n_arcs),
        "arc_floor": ARC_FLOOR,
        "arc_coefficients": beta_v.tolist(),
        "training": {**(training or {}), "n_scans": len(faces), "n_subjects": n_sub,
                     "expressions": sorted(set(map(str, expressions))) if expressions
                     is not None else None,
                     "incomplete_faces": incomplete,
                     "n_pairs": int(len(y)), "n_genuine": int(y.sum()),
                     "n_impostor": int((~y).sum())},
    }
    metric = fs.FaceMetric(weights=(1.0, 1.0, 1.0),
                           level=np.stack([beta_s, b_k, beta_l]), arc=arc_w, scale=scale,
                           name=name, info={})
    if impostor_sample:
        rng = np.random.default_rng(seed)
        imp_idx = np.flatnonzero(~y)
        pick = np.sort(rng.choice(imp_idx, size=min(int(impostor_sample), len(imp_idx)),
                                  replace=False))
        d = _pair_distances(faces, pairs[pick], metric, params)
        record["impostor_stats"] = {"mean": float(d.mean()), "std": float(d.std(ddof=1)),
                                    "n_pairs": int(len(pick)),
                                    "sample": "uniform random training impostor pairs"}
    if icp is not None:
        ids = [str(f.attrs.get("scan_id", k)) for k, f in enumerate(faces)]
        record["fusion"] = _fusion_from_icp(icp, ids, pairs, y, oof[lam], record)
    record["fit_seconds"] = time.perf_counter() - t0
    return MetricFit(metric, record)


def _cross_validated_fit(x: np.ndarray, y: np.ndarray, groups: np.ndarray,
                         subjects: np.ndarray, i: np.ndarray, j: np.ndarray, lambdas,
                         n_folds: int, seed: int) -> dict[str, Any]:
    """`_fit_logistic` over the regularisation path with the strength chosen by
    cross-validation over subjects, then refitted on every pair.

    Parameters
    ----------
    x : (P, F) float
        Scaled features of the training pairs ``(i[p], j[p])``.
    y : (P,) bool
        Genuine pairs.
    groups : (F,) int
        The group of each feature (the penalty pulls a group toward equal weights).
    subjects : (n,) str
        Subject of each training face.
    i, j : (P,) int
        The pairs' faces.
    lambdas : sequence of float
    n_folds, seed : int

    Returns
    -------
    dict
        ``lambda``, ``b``, ``beta`` (F,), ``u``, ``loss`` of the final fit; ``cv`` (the
        grid's held-out scores), ``folds``; ``oof``: per strength, each within-fold pair's
        out-of-fold distance z-scored on the fold's impostor pairs (NaN elsewhere).
    """
    n_sub = len(set(subjects.tolist()))
    # cross-validation over subjects: folds of at least 2 subjects each (so that every
    # held-out fold has impostor pairs); in each fold the regularisation path from the largest
    # strength down, warm-started
    from facegeo.eval.recognition import equal_error_rate, partial_auc, roc_curve, vr_at_far

    lambdas = sorted((float(v) for v in lambdas), reverse=True)
    if not lambdas or min(lambdas) < 0:
        raise MetricError(f"fit: lambdas must be a non-empty list of numbers >= 0, got {lambdas}")
    folds = _subject_folds(subjects, max(2, min(int(n_folds), n_sub // 2)), seed)
    scores: dict[float, list] = {lam: [] for lam in lambdas}
    # out-of-fold fitted distance of each within-fold pair, z-normalised on the fold's
    # impostor pairs (for the fusion rule)
    oof = {lam: np.full(len(y), np.nan) for lam in lambdas}
    for held in folds:
        test_s = np.isin(subjects, held)
        tr = ~test_s[i] & ~test_s[j]
        te = test_s[i] & test_s[j]
        if not (y[tr].any() and (~y[tr]).any() and y[te].any() and (~y[te]).any()):
            continue
        init = None
        for lam in lambdas:
            b, beta, _u, _f, init = _fit_logistic(x[tr], y[tr], groups, lam, init=init,
                                                  max_iter=PATH_MAX_ITER)
            d_te = np.sqrt(np.maximum(x[te] @ beta, 0.0))
            imp_te = d_te[~y[te]]
            oof[lam][te] = (d_te - imp_te.mean()) / max(float(imp_te.std(ddof=1)), 1e-300)
            roc = roc_curve(x[te] @ beta, y[te])
            scores[lam].append((partial_auc(roc, SELECTION_MAX_FAR), equal_error_rate(roc),
                                vr_at_far(roc, 0.001),
                                _balanced_logloss(x[te], y[te], b, beta)))
    cv = []
    for lam in lambdas:
        m = np.mean(scores[lam], axis=0) if scores[lam] else np.full(4, np.nan)
        cv.append({"lambda": lam, "heldout_partial_auc": float(m[0]),
                   "heldout_eer": float(m[1]), "heldout_vr_at_far_0.001": float(m[2]),
                   "heldout_logloss": float(m[3]), "folds": len(scores[lam])})
    valid = [c for c in cv if math.isfinite(c["heldout_partial_auc"])]
    if not valid:
        raise MetricError("fit: no cross-validation fold has both genuine and impostor pairs "
                          "(too few training subjects)")
    # the largest held-out partial AUC; ties go to the stronger regularisation
    best = max(valid, key=lambda c: (c["heldout_partial_auc"], c["lambda"]))
    lam = best["lambda"]
    init = None
    for lam_path in [v for v in lambdas if v >= lam]:
        b, beta, u, loss, init = _fit_logistic(x, y, groups, lam_path, init=init,
                                               max_iter=PATH_MAX_ITER)

    return {"lambda": lam, "b": b, "beta": beta, "u": u, "loss": loss, "cv": cv,
            "folds": folds, "oof": oof}


def _fusion_from_icp(icp: dict, ids, pairs, y, oof_z, record) -> dict:
    """The fusion rule on the ICP training pairs that have an out-of-fold fitted z-score."""
    try:
        icp_mean, icp_std = float(icp["mean"]), float(icp["std"])
        listed = [(str(p["a"]), str(p["b"]), float(p["distance"])) for p in icp["pairs"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise MetricError(f"fit: ICP training pairs malformed ({type(exc).__name__}: {exc})") \
            from None
    pos = {s: k for k, s in enumerate(ids)}
    # pair index of (a, b), a < b, in the upper-triangle order of `pairs`
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(pairs)}
    z_fit, z_icp, gen = [], [], []
    for a, b, d in listed:
        if a not in pos or b not in pos:
            continue
        ia, ib = sorted((pos[a], pos[b]))
        k = index.get((ia, ib))
        if k is None or not np.isfinite(oof_z[k]):
            continue
        z_fit.append(oof_z[k])
        z_icp.append((d - icp_mean) / icp_std)
        gen.append(bool(y[k]))
    if "impostor_stats" not in record:
        raise MetricError("fit: a fusion rule needs the fitted impostor statistics "
                          "(impostor_sample > 0)")
    rule = fit_fusion(np.stack([z_fit, z_icp], axis=1) if z_fit else np.zeros((0, 2)),
                      np.array(gen, dtype=bool))
    st = record["impostor_stats"]
    rule.update({"scores": ["fitted", "icp"],
                 "stats": [[st["mean"], st["std"]], [icp_mean, icp_std]]})
    return rule


def fit_fusion(z: np.ndarray, genuine: np.ndarray) -> dict[str, Any]:
    """Weights of a score-level fusion ``sum_m w_m z_m`` fitted on training pairs.

    Class-balanced logistic regression ``P(genuine) = sigmoid(b - sum_m w_m z_m)`` with
    ``w >= 0``, a weak pull toward equal weights and a small ridge (`FUSION_LAMBDA` times
    ``(w - u)^2 + 0.01 w^2``, the metric's penalty) that keeps separable pairs bounded; the
    weights are
    rescaled to sum to the number of scores, so that equal weights are the plain sum of the
    z-scores (docs/method.md section 7).

    Parameters
    ----------
    z : (P, M) float
        z-normalised distances of the training pairs, one column per score.
    genuine : (P,) bool

    Returns
    -------
    dict
        ``weights`` (M,), ``criterion``, ``n_genuine``, ``n_impostor``.

    Raises
    ------
    MetricError
        Without genuine or impostor pairs, or with non-finite scores.
    """
    z = np.asarray(z, dtype=np.float64)
    genuine = np.asarray(genuine, dtype=bool)
    if z.ndim != 2 or len(z) != len(genuine):
        raise MetricError(f"fusion fit: z must be (P, M) with P = {len(genuine)} pairs")
    if not np.isfinite(z).all():
        raise MetricError("fusion fit: non-finite z-scores")
    n_gen, n_imp = int(genuine.sum()), int((~genuine).sum())
    if n_gen == 0 or n_imp == 0:
        raise MetricError(f"fusion fit: needs genuine and impostor training pairs with both "
                          f"scores, got {n_gen} genuine and {n_imp} impostor")
    groups = np.zeros(z.shape[1], dtype=int)
    b, w, _u, _loss, _th = _fit_logistic(z, genuine, groups, FUSION_LAMBDA, max_iter=1000)
    if not (w > 0).any():
        w = np.ones(z.shape[1])
    w = w * (z.shape[1] / w.sum())
    return {"weights": [float(v) for v in w],
            "criterion": ("class-balanced logistic regression on the z-scores of training "
                          "pairs (the fitted distance out of fold), weights >= 0, pulled "
                          f"toward equal weights (lambda {FUSION_LAMBDA:g}); rescaled to sum to "
                          f"{z.shape[1]}"),
            "n_genuine": n_gen, "n_impostor": n_imp}


def _pair_distances(faces, pairs, metric, params=None) -> np.ndarray:
    """``d_H`` under `metric` of the listed index pairs (all curve pairs in one batch)."""
    vel = np.stack([f.velocity for f in faces])
    start = np.stack([f.start for f in faces])
    length = np.stack([f.length for f in faces])
    a, b = pairs[:, 0], pairs[:, 1]
    k_levels = vel.shape[1]
    need = np.flatnonzero(metric.level[1] > 0)
    p = cs.resolve_params(params)
    dc = np.full((len(pairs), k_levels), np.nan)
    if len(need):
        ka = np.broadcast_to(need, (len(pairs), len(need)))
        dc[:, need] = cs.distance(vel[a][:, need], vel[b][:, need], params=p,
                                  w=None if metric.arc is None else metric.arc[ka]
                                  ).reshape(len(pairs), len(need))
    total, *_ = fs._combine(fs.level_step(faces[0]), np.sum((start[a] - start[b]) ** 2, -1),
                            dc ** 2, (length[a] - length[b]) ** 2, metric)
    return total


# --------------------------------------------------------------------------------------------
# the file format

def metric_to_dict(metric: fs.FaceMetric, levels: np.ndarray, record: dict | None = None
                   ) -> dict[str, Any]:
    """The JSON document of a metric fitted on faces with levels `levels` (mm)."""
    from facegeo import __version__

    doc = {"format": FORMAT, "version": VERSION, **metric.as_dict(),
           "levels": [float(x) for x in np.asarray(levels)],
           "n_levels": metric.n_levels,
           "n_samples": metric.n_samples,
           "facegeo_version": __version__}
    doc.pop("info", None)
    doc.update(record or {})
    return doc


def write_metric(path: str | os.PathLike, metric: fs.FaceMetric, levels,
                 record: dict | None = None) -> Path:
    """Write the metric file atomically (a temporary file beside it, then renamed)."""
    from facegeo.core.atomic import write_text

    doc = metric_to_dict(metric, levels, record)
    write_text(path, json.dumps(doc, indent=1, sort_keys=False, allow_nan=False) + "\n")
    return Path(path)


def metric_from_dict(doc: dict, where: str = "metric") -> tuple[fs.FaceMetric, np.ndarray, dict]:
    """(metric, levels (K,) mm, the whole document) from a parsed metric file."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise MetricError(f"{where}: not a facegeo metric file (format must be {FORMAT!r})")
    if doc.get("version") != VERSION:
        raise MetricError(f"{where}: metric file version {doc.get('version')!r} is not "
                          f"supported (expected {VERSION})")
    try:
        level = np.array([doc["level"][p] for p in fs.PARTS], dtype=np.float64)
        weights = tuple(float(doc["weights"][p]) for p in fs.PARTS)
        scale = tuple(float(doc["scale"][p]) for p in fs.PARTS)
        arc = None if doc.get("arc") is None else np.array(doc["arc"], dtype=np.float64)
        levels = np.array(doc["levels"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise MetricError(f"{where}: missing or malformed key ({type(exc).__name__}: {exc})") \
            from None
    try:
        metric = fs.FaceMetric(weights=weights, level=level, arc=arc, scale=scale,
                               name=str(doc.get("name", "fitted")),
                               info={k: doc[k] for k in ("training", "criterion", "lambda")
                                     if k in doc})
    except FacegeoError as exc:
        raise MetricError(f"{where}: {exc}") from None
    if levels.shape != (metric.n_levels,) or not np.isfinite(levels).all():
        raise MetricError(f"{where}: 'levels' must list the {metric.n_levels} levels (mm)")
    return metric, levels, doc


def read_metric(path: str | os.PathLike) -> tuple[fs.FaceMetric, np.ndarray, dict]:
    """Read a metric file: (metric, levels (K,) mm, the whole document)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MetricError(f"{path}: cannot read metric file ({exc.strerror or exc})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MetricError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    return metric_from_dict(doc, str(path))


def check_levels(metric_levels: np.ndarray, face: Face, where: str = "metric") -> None:
    """Raise `MetricError` unless the faces have the levels the metric was fitted on."""
    lv = np.asarray(metric_levels)
    if lv.shape != face.levels.shape or not np.allclose(lv, face.levels, rtol=1e-9, atol=1e-9):
        raise MetricError(
            f"{where}: fitted on faces with levels {lv[:3].round(3).tolist()}... "
            f"(K = {lv.size}, L = {lv[-1] if lv.size else 'none'} mm), but these faces have "
            f"K = {face.n_levels}, L = {face.max_level} mm")
