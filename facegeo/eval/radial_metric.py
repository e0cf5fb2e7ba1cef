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

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from facegeo.core.errors import MetricError
from facegeo.eval.metric_learning import LAMBDA_GRID, _cross_validated_fit
from facegeo.geometry.radial_face import (RadialFace, RadialMetric, combine_curve_distances,
                                          radial_distance_block, radial_pair_distances)

__all__ = ["fit_radial_metric", "radial_pair_features", "impostor_stats", "training_pairs",
           "fit_radial_metric_file", "write_radial_metric", "read_radial_metric",
           "RADIAL_FORMAT"]

#: ``format`` of a radial metric file (`write_radial_metric`).
RADIAL_FORMAT = "facegeo-radial-metric"
RADIAL_VERSION = 1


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
                      per_curve: np.ndarray | None = None, pairs: np.ndarray | None = None,
                      name: str = "fitted", **elastic_options
                      ) -> tuple[RadialMetric, dict[str, Any]]:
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
        (`radial_distance_block` with `elastic_options`). With `pairs`: (P, K), the
        per-curve distances of those pairs.
    pairs : (P, 2) int, optional
        Fit on these pairs of faces only (`training_pairs`), default every pair.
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
    k = faces[0].n_curves
    if pairs is not None:
        i, j = _check_pairs(pairs, len(faces))
        if per_curve is None:
            per_curve = radial_pair_distances(faces, np.stack([i, j], axis=1),
                                              **elastic_options)
        per_pair = np.asarray(per_curve, dtype=np.float64)
        if per_pair.shape != (len(i), k):
            raise MetricError(f"radial fit: per_curve must have shape {(len(i), k)} for "
                              f"{len(i)} pairs, got {per_pair.shape}")
    else:
        if per_curve is None:
            per_curve = radial_distance_block(faces, per_curve=True, **elastic_options)
        per_curve = np.asarray(per_curve, dtype=np.float64)
        if per_curve.shape != (len(faces), len(faces), k):
            raise MetricError(f"radial fit: per_curve must have shape "
                              f"{(len(faces), len(faces), k)}, got {per_curve.shape}")
        i, j = np.triu_indices(len(faces), k=1)
        per_pair = per_curve[i, j]
    feat, kept = radial_pair_features(per_pair)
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


def impostor_stats(distances: np.ndarray, subjects: Sequence[str]) -> dict[str, float]:
    """Mean and standard deviation of a face distance over the impostor pairs of a set.

    Parameters
    ----------
    distances : (F, F) float
        Symmetric; NaN entries (no common curve) are left out.
    subjects : (F,) str

    Returns
    -------
    dict
        ``mean``, ``std`` (ddof 1) and ``n_pairs``: the z-normalisation of a score-level
        fusion (`facegeo.eval.recognition.fuse`).
    """
    d = np.asarray(distances, dtype=np.float64)
    subjects = np.asarray([str(s) for s in subjects])
    if d.shape != (len(subjects), len(subjects)):
        raise MetricError(f"impostor_stats: distances must be ({len(subjects)}, "
                          f"{len(subjects)}), got {d.shape}")
    i, j = np.triu_indices(len(subjects), k=1)
    return _impostor_stats(d[i, j][subjects[i] != subjects[j]])


def _impostor_stats(values: np.ndarray) -> dict[str, float]:
    """`impostor_stats` of the distances of impostor pairs (NaN left out)."""
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) < 2 or not float(x.std(ddof=1)) > 0:
        raise MetricError(f"impostor_stats: needs at least 2 impostor pairs whose distances "
                          f"vary, got {len(x)}")
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)), "n_pairs": int(len(x))}


def _check_pairs(pairs, n: int) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pairs)
    if p.ndim != 2 or p.shape[1] != 2 or not np.issubdtype(p.dtype, np.integer):
        raise MetricError(f"radial fit: pairs must be (P, 2) integers, got {p.shape} {p.dtype}")
    if len(p) and not ((p >= 0).all() and (p < n).all() and (p[:, 0] != p[:, 1]).all()):
        raise MetricError(f"radial fit: pairs must index 2 distinct faces of {n}")
    return p[:, 0].astype(np.int64), p[:, 1].astype(np.int64)


def training_pairs(subjects: Sequence[str], max_pairs: int | None = None,
                   seed: int = 0) -> np.ndarray:
    """The training pairs a radial fit computes: every genuine pair, and impostor pairs up to
    `max_pairs` in all (every one when they fit, else a uniform sample drawn with `seed`).

    Each pair costs one elastic distance per curve: at FRGC-like training sizes the
    impostor pairs are far more than the fit needs.

    Returns
    -------
    (P, 2) int
        ``i < j``, in row-major order.
    """
    subjects = np.asarray([str(s) for s in subjects])
    i, j = np.triu_indices(len(subjects), k=1)
    genuine = subjects[i] == subjects[j]
    keep = genuine.copy()
    impostors = np.flatnonzero(~genuine)
    room = len(impostors) if max_pairs is None else max(int(max_pairs) - int(genuine.sum()), 0)
    if room >= len(impostors):
        keep[impostors] = True
    else:
        keep[np.random.default_rng(seed).choice(impostors, size=room, replace=False)] = True
    return np.stack([i[keep], j[keep]], axis=1)


def fit_radial_metric_file(faces: Sequence[RadialFace], subjects: Sequence[str], *,
                           n_folds: int = 4, seed: int = 0, max_pairs: int | None = None,
                           **elastic_options) -> dict[str, Any]:
    """Everything a run needs from its training faces, as one JSON-ready document: the
    fitted per-angle weights (`fit_radial_metric`) and, for the fusions, the impostor
    statistics (`impostor_stats`) of the equal-weight and of the fitted radial distance.

    One set of per-curve distances of the training pairs (`training_pairs`: every genuine
    pair, impostor pairs up to `max_pairs` in all, drawn with `seed`) serves all three; its
    cost is one elastic distance per curve pair.
    """
    faces = list(faces)
    subjects = [str(s) for s in subjects]
    pairs = training_pairs(subjects, max_pairs, seed)
    per_pair = radial_pair_distances(faces, pairs, **elastic_options)
    metric, record = fit_radial_metric(faces, subjects, n_folds=n_folds, seed=seed,
                                       per_curve=per_pair, pairs=pairs)
    sub = np.asarray(subjects)
    impostor = sub[pairs[:, 0]] != sub[pairs[:, 1]]
    record["training"]["max_pairs"] = None if max_pairs is None else int(max_pairs)
    record["impostor_stats"] = {
        "radial": _impostor_stats(combine_curve_distances(per_pair)[impostor]),
        "radial_fitted": _impostor_stats(combine_curve_distances(per_pair, metric)[impostor])}
    return radial_metric_document(metric, faces[0].angles, record)


def radial_metric_document(metric: RadialMetric, angles, record: dict | None = None
                           ) -> dict[str, Any]:
    """The JSON document of a radial metric over curves at `angles` (radians)."""
    from facegeo import __version__

    doc = {"format": RADIAL_FORMAT, "version": RADIAL_VERSION, **metric.as_dict(),
           "angles": [float(a) for a in np.asarray(angles)], "facegeo_version": __version__}
    doc.pop("info", None)
    doc.update(record or {})
    return doc


def write_radial_metric(path: str | os.PathLike, doc: dict[str, Any]) -> Path:
    """Write a radial metric document (`radial_metric_document`) atomically."""
    from facegeo.core.atomic import write_text

    read_radial_metric_doc(doc, str(path))  # refuse to write what could not be read back
    write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return Path(path)


def read_radial_metric_doc(doc: dict, where: str = "radial metric"
                           ) -> tuple[RadialMetric, np.ndarray, dict]:
    """(metric, angles (K,) radians, the document) from a parsed radial metric file."""
    if not isinstance(doc, dict) or doc.get("format") != RADIAL_FORMAT:
        raise MetricError(f"{where}: not a facegeo radial metric file (format must be "
                          f"{RADIAL_FORMAT!r})")
    if doc.get("version") != RADIAL_VERSION:
        raise MetricError(f"{where}: radial metric file version {doc.get('version')!r} is not "
                          f"supported (expected {RADIAL_VERSION})")
    try:
        weights = np.array(doc["weights"], dtype=np.float64)
        angles = np.array(doc["angles"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise MetricError(f"{where}: missing or malformed key ({type(exc).__name__}: {exc})") \
            from None
    if angles.shape != weights.shape or not np.isfinite(angles).all():
        raise MetricError(f"{where}: 'angles' must list one angle per weight "
                          f"({weights.shape[0] if weights.ndim else 0})")
    try:
        metric = RadialMetric(weights, name=str(doc.get("name", "fitted")),
                              info={k: doc[k] for k in ("training", "criterion", "lambda")
                                    if k in doc})
    except Exception as exc:  # the metric's own checks, named here
        raise MetricError(f"{where}: {exc}") from None
    return metric, angles, doc


def read_radial_metric(path: str | os.PathLike) -> tuple[RadialMetric, np.ndarray, dict]:
    """Read a radial metric file: (metric, angles (K,) radians, the whole document)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise MetricError(f"{path}: cannot read radial metric file ({exc.strerror or exc})") \
            from None
    except json.JSONDecodeError as exc:
        raise MetricError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    return read_radial_metric_doc(doc, str(path))
