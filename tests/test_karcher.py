"""Tests of facegeo.geometry.karcher: Karcher means of faces (Algorithm 3)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import synthetic_face

from facegeo.geometry import face_space as fs
from facegeo.geometry import karcher
from facegeo.core.errors import GeometryError


@pytest.fixture(scope="module")
def faces():
    return [synthetic_face(s, k_levels=4, n=40) for s in range(10, 14)]


def test_mean_of_one_face_repeated_is_that_face(faces):
    a = faces[0]
    res = karcher.karcher_mean([a, a, a])
    np.testing.assert_array_equal(res.mean.velocity, a.velocity)
    np.testing.assert_array_equal(res.mean.start, a.start)
    np.testing.assert_array_equal(res.mean.length, a.length)
    np.testing.assert_array_equal(res.variance, [0.0])
    np.testing.assert_array_equal(res.distances, 0.0)
    assert res.converged and res.iterations == 0


def test_mean_of_two_faces_is_the_midpoint(faces):
    a, b = faces[0], faces[1]
    res = karcher.karcher_mean([a, b])
    assert res.converged
    da, db = res.distances
    assert da == pytest.approx(db, rel=1e-2)
    d = fs.distance(a, b, params={"tol": 1e-10}).total
    assert da + db == pytest.approx(d, rel=1e-2)
    mid = fs.geodesic(a, b).at(0.5)
    assert fs.distance(res.mean, mid).total < 0.02 * d


def test_mean_of_several_faces(faces):
    res = karcher.karcher_mean(faces)
    assert res.converged
    assert np.all(np.diff(res.variance) < 0)
    assert res.gradient_norm[-1] < res.gradient_norm[0]
    # start points and lengths live in flat spaces: their mean is the arithmetic mean
    np.testing.assert_allclose(res.mean.start, np.mean([f.start for f in faces], axis=0),
                               atol=1e-3 * np.abs(res.mean.start).max())
    np.testing.assert_allclose(res.mean.length, np.mean([f.length for f in faces], axis=0),
                               rtol=1e-3)
    # the mean beats every input face as a centre
    v_mean = karcher.variance(res.mean, faces)
    assert v_mean == pytest.approx(res.variance[-1], rel=1e-3)
    assert v_mean < min(karcher.variance(f, faces) for f in faces)
    # final distances are the distances to the mean
    np.testing.assert_allclose(res.distances,
                               [fs.distance(res.mean, f).total for f in faces], rtol=1e-3)
    assert res.mean.points.shape == faces[0].velocity.shape
    assert res.mean.attrs["karcher_mean"]["n_faces"] == 4


def test_karcher_rejects_bad_input(faces):
    with pytest.raises(GeometryError, match="no faces"):
        karcher.karcher_mean([])
    with pytest.raises(GeometryError, match="step"):
        karcher.karcher_mean(faces, step=0.5)
    with pytest.raises(GeometryError, match="levels"):
        karcher.karcher_mean([faces[0], synthetic_face(1, k_levels=4, n=40, max_level=20)])


def test_mean_under_a_weighted_metric():
    from test_face_space import random_metric

    faces = [synthetic_face(s, k_levels=4, n=40) for s in range(10, 14)]
    m = random_metric(7, k_levels=4, n=40)
    res = karcher.karcher_mean(faces, weights=m)
    assert res.converged and res.metric is m
    assert np.all(np.diff(res.variance) < 0)
    v_mean = karcher.variance(res.mean, faces, weights=m)
    assert v_mean == pytest.approx(res.variance[-1], rel=1e-3)
    assert v_mean < min(karcher.variance(f, faces, weights=m) for f in faces)
    # the unweighted mean is not the minimiser under the weighted metric
    plain = karcher.karcher_mean(faces).mean
    assert v_mean < karcher.variance(plain, faces, weights=m)
    np.testing.assert_allclose(res.distances,
                               [fs.distance(res.mean, f, weights=m).total for f in faces],
                               rtol=1e-3)
    # two faces: the weighted midpoint
    two = karcher.karcher_mean(faces[:2], weights=m)
    d = fs.distance(faces[0], faces[1], weights=m, params={"tol": 1e-10}).total
    assert two.distances[0] == pytest.approx(two.distances[1], rel=1e-2)
    assert two.distances.sum() == pytest.approx(d, rel=1e-2)


def test_mean_with_missing_levels():
    from test_face_space import with_missing

    faces = [synthetic_face(s, k_levels=4, n=40) for s in range(10, 14)]
    holed = [with_missing(faces[0], [3])] + faces[1:]
    res = karcher.karcher_mean(holed)
    assert res.converged and np.all(np.diff(res.variance) < 0)
    assert res.mean.valid.all()
    # in the flat parts the level-3 mean is the mean of the faces that have level 3
    np.testing.assert_allclose(res.mean.start[3], np.mean([f.start[3] for f in faces[1:]], 0),
                               atol=1e-3 * np.abs(res.mean.start).max())
    # and at the other levels the weighted mean: face 0's distance is rescaled by 4 / 3 (its
    # level weight over the levels it has), so it counts 4 / 3
    wts = np.array([4.0 / 3.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(res.mean.length[:3],
                               np.average([f.length[:3] for f in faces], axis=0, weights=wts),
                               rtol=1e-4)
    np.testing.assert_allclose(res.distances,
                               [fs.distance(res.mean, f).total for f in holed], rtol=1e-3)
    # a level missing in every face is missing in the mean; the others are the mean of the
    # faces without that level
    both = karcher.karcher_mean([with_missing(f, [2, 3]) for f in faces[:3]])
    assert both.converged and both.mean.valid.tolist() == [True, True, False, False]
    np.testing.assert_array_equal(both.mean.length[2:], both.mean.length[1])  # placeholders
    np.testing.assert_allclose(both.mean.length[:2],
                               np.mean([f.length[:2] for f in faces[:3]], axis=0), rtol=1e-4)
    d = [fs.distance(both.mean, f).total for f in faces[:3]]
    np.testing.assert_allclose(both.distances, d, rtol=1e-3)
    with pytest.raises(GeometryError, match="every level is missing"):
        karcher.karcher_mean([with_missing(f, [0, 1, 2, 3]) for f in faces[:2]])
