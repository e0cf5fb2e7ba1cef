"""Tests of facegeo.eval.radial_metric: fitted per-angle weights of the radial distance."""

from __future__ import annotations

import numpy as np
import pytest

from facegeo.core.errors import MetricError
from facegeo.eval.radial_metric import fit_radial_metric, radial_pair_features
from facegeo.eval.recognition import equal_error_rate, roc_curve
from facegeo.geometry.radial_face import RadialFace, combine_curve_distances

K = 8


def _per_curve(n_subjects: int, per_subject: int, seed: int):
    """A per-curve distance matrix where curves 0-3 tell subjects apart (genuine 0.15,
    impostor 0.30) and curves 4-7 only carry an expression's noise (0.3 +- 0.3, any pair)."""
    rng = np.random.default_rng(seed)
    subjects = np.repeat([f"s{k}" for k in range(n_subjects)], per_subject)
    n = len(subjects)
    same = subjects[:, None] == subjects[None]
    d = np.empty((n, n, K))
    d[..., :4] = np.where(same[..., None], 0.15, 0.30) + 0.05 * rng.standard_normal((n, n, 4))
    d[..., 4:] = 0.30 + 0.30 * rng.standard_normal((n, n, 4))
    d = np.abs(0.5 * (d + d.transpose(1, 0, 2)))
    d[np.arange(n), np.arange(n)] = 0.0
    return d, subjects


def _faces(n: int) -> list[RadialFace]:
    """Placeholder faces of K curves (the fit reads only K and validity from them when the
    per-curve matrix is given)."""
    t = np.linspace(0.0, 1.0, 12)
    curve = np.stack([t, t ** 2, 0.1 * t], axis=1) * 50.0
    return [RadialFace(angles=2 * np.pi * np.arange(K) / K, points=np.repeat(curve[None], K, 0),
                       max_length=80.0, attrs={"scan_id": f"f{k}"}) for k in range(n)]


def test_pair_features_fill_a_missing_curve_with_the_pairs_mean():
    d = np.array([[0.1, 0.2, np.nan, 0.3], [np.nan] * 4, [0.5, 0.5, 0.5, 0.5]])
    feat, kept = radial_pair_features(d)
    np.testing.assert_array_equal(kept, [True, False, True])
    np.testing.assert_allclose(feat[0], [0.01, 0.04, (0.01 + 0.04 + 0.09) / 3, 0.09])
    # with uniform weights the features sum to the renormalised squared distance
    w = np.full(4, 0.25)
    assert (w * feat[0]).sum() == pytest.approx(combine_curve_distances(d[0], w) ** 2,
                                                rel=1e-12)


def test_fit_weights_the_curves_that_tell_subjects_apart():
    train, subjects = _per_curve(10, 4, seed=1)
    metric, record = fit_radial_metric(_faces(len(subjects)), subjects, per_curve=train,
                                       lambdas=(1e-2, 1e-4, 1e-6), n_folds=3)
    assert metric.weights.sum() == pytest.approx(1.0)
    assert metric.weights[:4].sum() > 0.8, metric.weights
    assert record["training"]["n_subjects"] == 10 and record["lambda"] in (1e-2, 1e-4, 1e-6)
    # on other identities the fitted weights separate better than uniform ones
    test, test_subjects = _per_curve(8, 4, seed=2)
    i, j = np.triu_indices(len(test_subjects), k=1)
    y = test_subjects[i] == test_subjects[j]
    eer = {name: equal_error_rate(roc_curve(combine_curve_distances(test[i, j], w), y))
           for name, w in (("fitted", metric), ("uniform", None))}
    assert eer["fitted"] < 0.5 * eer["uniform"], eer


def test_fit_refuses_too_little():
    train, subjects = _per_curve(3, 2, seed=3)
    with pytest.raises(MetricError, match="2 training subjects"):
        fit_radial_metric(_faces(6), ["a"] * 6, per_curve=train)
    with pytest.raises(MetricError, match="no genuine pairs"):
        fit_radial_metric(_faces(6), [f"s{k}" for k in range(6)], per_curve=train)
    with pytest.raises(MetricError, match="per_curve must have shape"):
        fit_radial_metric(_faces(6), subjects, per_curve=train[:, :, :4])
    # the distances computed here from the faces (radial_distance_block); 3 subjects leave
    # no fold with both genuine and impostor pairs held out
    with pytest.raises(MetricError, match="too few training subjects"):
        fit_radial_metric(_faces(6), subjects)
