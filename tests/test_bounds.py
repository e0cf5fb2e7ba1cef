"""Tests of facegeo.geometry.bounds: lower bounds of d_H for blocks of face pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from facegeo.core.errors import GeometryError
from facegeo.geometry import bounds as bd
from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from helpers import synthetic_face

TWO_PI = 2.0 * math.pi
PARAMS = cs.GeodesicParams(T=10, max_iter=60)


@pytest.fixture(scope="module")
def faces():
    # subjects of two faces each: a perturbed copy (another amplitude) and a different seed
    out = []
    for s in range(4):
        out.append(synthetic_face(s, k_levels=5, n=40, amplitude=0.15))
        out.append(synthetic_face(s, k_levels=5, n=40, amplitude=0.17, name=f"copy-{s}"))
    return out


def fitted_metric(k: int, n: int, seed: int = 3) -> fs.FaceMetric:
    """A metric with uneven level and sample weights, one level without a velocity term."""
    rng = np.random.default_rng(seed)
    level = rng.uniform(0.2, 2.0, size=(3, k))
    level[1, 1] = 0.0
    level[0, 3] = 0.0
    arc = rng.uniform(0.3, 3.0, size=(k, n))
    return fs.FaceMetric(weights=(0.7, 1.3, 0.4), level=level, arc=arc, scale=(2.0, 0.5, 3.0),
                         name="fitted")


def with_missing(faces, seed: int = 5):
    """Copies of `faces` with the top levels of some faces missing (placeholders copied from
    the level below, as Face.fill_missing does)."""
    rng = np.random.default_rng(seed)
    out = []
    for f in faces:
        k = f.n_levels
        keep = int(rng.integers(2, k + 1))
        valid = np.arange(k) < keep
        vel, start, length = f.velocity.copy(), f.start.copy(), f.length.copy()
        vel[keep:], start[keep:], length[keep:] = vel[keep - 1], start[keep - 1], length[keep - 1]
        out.append(fs.Face(levels=f.levels, start=start, velocity=vel, length=length,
                           attrs=dict(f.attrs), valid=valid))
    return out


def reference(faces, metric, kind):
    """Per-pair loop: the formula of d_H with d_C^2 replaced by sum_s w theta^2 ds (angle,
    numpy's atan2 angle) or the chord |a - b|^2, through face_space._combine."""
    n = len(faces)
    out = np.zeros((n, n))
    k, m = faces[0].n_levels, faces[0].n_samples
    w = np.ones((k, m)) if metric.arc is None else metric.arc
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            a, b = faces[i], faces[j]
            va = cs.project_to_curves(a.velocity, w=metric.arc)
            vb = cs.project_to_curves(b.velocity, w=metric.arc)
            if kind == "angle":
                sq = cs.sphere_angle(va, vb) ** 2
            else:
                sq = np.sum((va - vb) ** 2, axis=-1)
            dc2 = np.sum(w * sq, axis=-1) * (TWO_PI / m)
            mask = np.asarray(a.valid) & np.asarray(b.valid)
            total, *_ = fs._combine(fs.level_step(a), np.sum((a.start - b.start) ** 2, -1), dc2,
                                    (a.length - b.length) ** 2, metric, mask)
            out[i, j] = total
    return out


@pytest.mark.parametrize("metric_kind", ["paper", "fitted"])
@pytest.mark.parametrize("missing", [False, True])
def test_bounds_below_exact_and_ordered(faces, metric_kind, missing):
    use = with_missing(faces) if missing else faces
    k, n = use[0].n_levels, use[0].n_samples
    metric = fs.FaceMetric.paper(k) if metric_kind == "paper" else fitted_metric(k, n)
    exact = fs.pairwise_distances(use, weights=metric, params=PARAMS).total
    angle = bd.lower_bounds(use, weights=metric, kind="angle", params=PARAMS)
    chord = bd.lower_bounds(use, weights=metric, kind="chord", params=PARAMS)
    off = ~np.eye(len(use), dtype=bool)
    assert (angle[off] > 0).all() and (chord[off] > 0).all()
    assert (angle <= exact).all()
    assert (chord <= angle).all()
    # tight: the geodesic is only a little longer than the pointwise path (on these bumpy
    # test curves by up to about 1%; on facial curves 0.13% at most), the chord a bit less
    ratio = exact[off] / angle[off]
    assert ratio.max() < 1.02
    assert np.median(chord[off] / angle[off]) < 1.0
    np.testing.assert_array_equal(np.diag(angle), 0.0)
    np.testing.assert_array_equal(np.diag(chord), 0.0)


@pytest.mark.parametrize("metric_kind", ["paper", "fitted"])
@pytest.mark.parametrize("missing", [False, True])
@pytest.mark.parametrize("kind", bd.KINDS)
def test_block_agrees_with_a_per_pair_loop(faces, metric_kind, missing, kind):
    use = with_missing(faces) if missing else faces
    k, n = use[0].n_levels, use[0].n_samples
    metric = fs.FaceMetric.paper(k) if metric_kind == "paper" else fitted_metric(k, n)
    ref = reference(use, metric, kind)
    full = bd.lower_bounds(use, weights=metric, kind=kind)
    np.testing.assert_allclose(full, ref, rtol=1e-9, atol=1e-12)
    rows, cols = [5, 0, 2], [1, 2, 7, 5]
    block = bd.lower_bounds(use, rows, cols, weights=metric, kind=kind)
    np.testing.assert_allclose(block, ref[np.ix_(rows, cols)], rtol=1e-9, atol=1e-12)
    assert block[2, 1] == 0.0 and block[0, 3] == 0.0       # (2, 2) and (5, 5)
    if kind == "angle":
        threads = bd.angle_bounds(bd._faces_inputs(use, metric, None), rows, cols, workers=2,
                                  chunk=1)
        np.testing.assert_array_equal(threads, block)
    else:
        small = bd.chord_bounds(bd._faces_inputs(use, metric, None), rows, cols, block=2)
        np.testing.assert_allclose(small, block, rtol=1e-12)


def test_missing_levels_change_the_bound_as_they_change_the_distance(faces):
    use = with_missing(faces)
    full = bd.lower_bounds(faces, kind="angle")
    part = bd.lower_bounds(use, kind="angle")
    both = np.array([[np.count_nonzero(a.valid & b.valid) for b in use] for a in use])
    k = faces[0].n_levels
    same = both == k
    np.testing.assert_allclose(part[same], full[same], rtol=1e-12)
    assert not np.allclose(part[~same], full[~same])
    # a pair whose placeholders differ but that shares only valid levels that agree
    exact = fs.pairwise_distances(use, params=PARAMS)
    np.testing.assert_array_equal(exact.levels_used, both)


def shifted_circles(k: int, n: int, thetas, seed: int = 0):
    """Two faces whose level-k curves are the planar unit circle and it shifted by
    thetas[k] (docs/method.md section 3): d_C = theta sqrt(int w ds) for every w."""
    rng = np.random.default_rng(seed)
    s = TWO_PI * np.arange(n) / n
    levels = 40.0 * np.arange(1, k + 1) / k
    v0 = np.stack([-np.sin(s), np.cos(s), np.zeros(n)], axis=-1)
    va = np.broadcast_to(v0, (k, n, 3)).copy()
    vb = np.stack([np.stack([-np.sin(s + t), np.cos(s + t), np.zeros(n)], axis=-1)
                   for t in thetas])
    sa = rng.normal(size=(k, 3)) * 5
    sb = sa + rng.normal(size=(k, 3))
    la = TWO_PI * levels
    lb = la + rng.normal(size=k)
    return (fs.Face(levels=levels, start=sa, velocity=va, length=la),
            fs.Face(levels=levels, start=sb, velocity=vb, length=lb))


@pytest.mark.parametrize("weighted", [False, True])
def test_equal_to_the_distance_on_shifted_circles(weighted):
    k, n = 4, 48
    thetas = np.array([0.3, 1.1, 2.0, 0.7])
    a, b = shifted_circles(k, n, thetas)
    rng = np.random.default_rng(1)
    metric = (fs.FaceMetric(weights=(1.0, 2.0, 0.5), level=rng.uniform(0.5, 2, (3, k)),
                            arc=rng.uniform(0.5, 2.0, (k, n)), name="w")
              if weighted else fs.FaceMetric.paper(k))
    w = np.ones((k, n)) if metric.arc is None else metric.arc
    dc2 = thetas ** 2 * w.sum(axis=1) * (TWO_PI / n)         # theta^2 int w ds
    coef = metric.coefficients()
    dl = fs.level_step(a)
    analytic = math.sqrt(dl * np.sum(coef[0] * np.sum((a.start - b.start) ** 2, -1)
                                     + coef[1] * dc2 + coef[2] * (a.length - b.length) ** 2))
    exact = fs.distance(a, b, weights=metric).total
    angle = bd.lower_bounds([a, b], weights=metric, kind="angle")[0, 1]
    chord = bd.lower_bounds([a, b], weights=metric, kind="chord")[0, 1]
    np.testing.assert_allclose(exact, analytic, rtol=1e-9)
    np.testing.assert_allclose(angle, analytic, rtol=1e-9)
    assert angle <= exact
    # the chord is 2 sin(theta / 2) < theta: strictly below
    assert chord < angle * (1 - 1e-3)


def test_pair_distances_are_the_matrix_entries_bit_for_bit(faces):
    metric = fitted_metric(faces[0].n_levels, faces[0].n_samples)
    use = with_missing(faces)
    mat = fs.pairwise_distances(use, weights=metric, params=PARAMS)
    pairs = np.array([[3, 1], [0, 7], [6, 6], [2, 5], [1, 3]])
    got = fs.pair_distances(use, pairs, weights=metric, params=PARAMS, chunk=3)
    for name in ("total", "start", "velocity", "length"):
        np.testing.assert_array_equal(getattr(got, name),
                                      getattr(mat, name)[pairs[:, 0], pairs[:, 1]])
    np.testing.assert_array_equal(got.levels_used, mat.levels_used[pairs[:, 0], pairs[:, 1]])
    assert got.total[2] == 0.0


def test_refusals(faces):
    with pytest.raises(GeometryError, match="kind"):
        bd.lower_bounds(faces, kind="cosine")
    with pytest.raises(GeometryError, match="rows"):
        bd.lower_bounds(faces, rows=[0, 99])
    k = faces[0].n_levels
    lonely = [fs.Face(levels=f.levels, start=f.start, velocity=f.velocity, length=f.length,
                      valid=np.arange(k) < 1 if i == 0 else np.arange(k) >= 1)
              for i, f in enumerate(faces[:3])]
    with pytest.raises(GeometryError, match="no level valid in both"):
        bd.lower_bounds(lonely, kind="chord")
    with pytest.raises(GeometryError, match="no level valid in both"):
        bd.lower_bounds(lonely, kind="angle")
    with pytest.raises(GeometryError, match="pairs must have shape"):
        fs.pair_distances(faces, [1, 2, 3])
    with pytest.raises(GeometryError, match="metric"):
        bd.bound_inputs(np.zeros((2, k, 3)), np.stack([faces[0].velocity] * 2),
                        np.ones((2, k)), np.ones((2, k), bool), 1.0,
                        fs.FaceMetric.paper(k + 1))


@pytest.mark.parametrize("missing", [False, True])
def test_parts_of_the_angle_bound(faces, missing):
    use = with_missing(faces) if missing else faces
    metric = fitted_metric(use[0].n_levels, use[0].n_samples)
    exact = fs.pairwise_distances(use, weights=metric, params=PARAMS)
    parts = bd.angle_bound_parts(bd._faces_inputs(use, metric, PARAMS))
    np.testing.assert_allclose(parts["start"], exact.start, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(parts["length"], exact.length, rtol=1e-12, atol=1e-12)
    assert (parts["velocity"] <= exact.velocity).all()
    assert (parts["velocity"][~np.eye(len(use), dtype=bool)] > 0).all()
    np.testing.assert_array_equal(parts["total"], bd.lower_bounds(use, weights=metric,
                                                                  params=PARAMS))


def test_square_blocks_are_symmetric(faces):
    use = with_missing(faces)
    for kind in bd.KINDS:
        b = bd.lower_bounds(use, kind=kind)
        np.testing.assert_array_equal(b, b.T)
