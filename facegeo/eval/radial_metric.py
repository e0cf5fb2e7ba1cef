"""Fitted per-angle weights of the radial face distance, learned on training identities.

The radial face distance (`facegeo.geometry.radial_face`) is ``d^2 = sum_k w_k d_k^2``
(renormalised over the curves valid in both faces), ``d_k`` the elastic distance of the two
faces' curves at angle ``alpha_k``. As for the level curves' fitted metric
(`facegeo.eval.metric_learning`, docs/fitted-metric.md), the weights are those of a
non-negative logistic regression of genuine against impostor training pairs on the features
``d_k^2`` (each divided by the mean over impostor pairs of their sum), pulled toward equal
weights with the strength chosen by cross-validation over subjects (held-out partial AUC of
the ROC at FAR <= 0.01), then refitted on every pair. A curve missing in either face of a
pair takes the pair's mean ``d^2`` over its common curves, as the renormalised distance
treats it; a pair with no common curve is left out.

The features are the per-curve matrices of ``radial_distance_block(..., per_curve=True)``,
so the fit costs one elastic distance per curve pair of the training set.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from facegeo.core.errors import MetricError
from facegeo.eval.metric_learning import LAMBDA_GRID, _cross_validated_fit
from facegeo.geometry.radial_face import RadialFace, RadialMetric, radial_distance_block

__all__ = ["fit_radial_metric", "radial_pair_features"]


def radial_pair_features(per_curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared per-curve distances of training pairs, unknown curves filled.

    Parameters
    ----------
    per_curve : (P, K) float, radians
        Elastic distance of each pair's curves, NaN where a curve is not valid in both.

    Returns
    -------
    features : (Q, K) float, rad^2
        ``d_k^2``, a NaN entry replaced by the mean of its pair's finite ones.
    kept : (P,) bool
        The pairs with at least one common curve (the rows of `features`).
    """
    d = np.asarray(per_curve, dtype=np.float64)
    if d.ndim != 2:
        raise MetricError(f"per_curve must have shape (P, K), got {d.shape}")
    known = np.isfinite(d)
    kept = known.any(axis=1)
    d2 = np.where(known, d, 0.0) ** 2
    mean = d2.sum(axis=1, keepdims=True) / np.maximum(known.sum(axis=1, keepdims=True), 1)
    return np.where(known, d2, mean)[kept], kept


def fit_radial_metric(faces: Sequence[RadialFace], subjects: Sequence[str], *,
                      lambdas: Sequence[float] = LAMBDA_GRID, n_folds: int = 4, seed: int = 0,
                      per_curve: np.ndarray | None = None, name: str = "fitted",
                      **elastic_options) -> tuple[RadialMetric, dict[str, Any]]:
    """Fit per-angle weights on training faces (genuine against impostor pairs).

    Parameters
    ----------
    faces : sequence of RadialFace
        Training faces (same ``K``, ``N`` and angles); identities never used for testing.
    subjects : sequence of str
        Subject of each face.
    lambdas : sequence of float
        Penalty strengths tried by cross-validation.
    n_folds, seed : int
        Folds over subjects (at least 2 subjects each) and their shuffling seed.
    per_curve : (F, F, K) float, optional
        The faces' per-curve distance matrix, when already computed; else computed here
        (`radial_distance_block` with `elastic_options`).
    name : str
        The metric's name.

    Returns
    -------
    metric : RadialMetric
        The weights, summing to 1 (uniform weights are ``1 / K`` each).
    record : dict
        JSON-ready: the chosen strength, the cross-validation grid, the training counts.

    Raises
    ------
    MetricError
        Fewer than 2 subjects, no genuine pair, mismatched inputs, or no weight left.
    """
    faces = list(faces)
    subjects = np.asarray([str(s) for s in subjects])
    if len(subjects) != len(faces):
        raise MetricError(f"radial fit: {len(faces)} faces but {len(subjects)} subject labels")
    n_sub = len(set(subjects.tolist()))
    if n_sub < 2:
        raise MetricError(f"radial fit: needs at least 2 training subjects, got {n_sub}")
    if per_curve is None:
        per_curve = radial_distance_block(faces, per_curve=True, **elastic_options)
    per_curve = np.asarray(per_curve, dtype=np.float64)
    k = faces[0].n_curves
    if per_curve.shape != (len(faces), len(faces), k):
        raise MetricError(f"radial fit: per_curve must have shape {(len(faces), len(faces), k)}"
                          f", got {per_curve.shape}")
    i, j = np.triu_indices(len(faces), k=1)
    feat, kept = radial_pair_features(per_curve[i, j])
    i, j = i[kept], j[kept]
    y = subjects[i] == subjects[j]
    if not y.any():
        raise MetricError("radial fit: no genuine pairs (every training subject has one scan)")
    scale2 = float(feat[~y].sum(axis=1).mean())
    if not (np.isfinite(scale2) and scale2 > 0):
        raise MetricError(f"radial fit: the curve distances do not vary over impostor pairs "
                          f"(mean {scale2})")
    sel = _cross_validated_fit(feat / scale2, y, np.zeros(k, dtype=int), subjects, i, j,
                               lambdas, n_folds, seed)
    beta = np.asarray(sel["beta"], dtype=np.float64)
    if not beta.sum() > 0:
        raise MetricError("radial fit: every weight came out 0 (no curve separates the "
                          "training subjects)")
    weights = beta / beta.sum()
    record = {
        "criterion": "class-balanced logistic regression of genuine against impostor pairs on "
                     "the squared per-curve elastic distances, weights >= 0, pulled toward "
                     "equal weights",
        "lambda": float(sel["lambda"]),
        "cross_validation": {"folds": len(sel["folds"]), "by": "subject", "seed": int(seed),
                             "grid": sel["cv"]},
        "intercept": float(sel["b"]),
        "scale": scale2,
        "training": {"n_scans": len(faces), "n_subjects": n_sub,
                     "n_pairs": int(len(y)), "n_genuine": int(y.sum()),
                     "n_impostor": int((~y).sum()),
                     "pairs_without_common_curves": int((~kept).sum()),
                     "incomplete_faces": [str(f.attrs.get("scan_id", n))
                                          for n, f in enumerate(faces) if not f.all_valid]},
    }
    return RadialMetric(weights, name=name, info=record), record
