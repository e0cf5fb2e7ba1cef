"""Tests of the level curves under the elastic metric (facegeo.geometry.elastic_levels)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import synthetic_face
from scipy.spatial.transform import Rotation

from facegeo.core.errors import GeometryError
from facegeo.geometry import elastic
from facegeo.geometry.elastic_levels import closed_levels, elastic_level_block, level_points


@pytest.fixture(scope="module")
def faces():
    return [synthetic_face(s, k_levels=4, n=40, name=f"f{s}") for s in (1, 2, 3)]


def test_block_is_each_levels_closed_elastic_distance_symmetric_with_a_zero_diagonal(faces):
    block = elastic_level_block(faces)
    assert block.shape == (3, 3, 4)
    assert np.array_equal(block, block.transpose(1, 0, 2))
    assert (block[np.arange(3), np.arange(3)] == 0).all() and (block[0, 1] > 0).all()
    one = elastic.distance(level_points(faces[0]), level_points(faces[2]), closed=True)
    np.testing.assert_allclose(block[0, 2], one, rtol=0, atol=1e-12)
    # a block of rows by columns holds the same entries as the all-pairs block
    np.testing.assert_array_equal(elastic_level_block(faces[:1], faces[1:]), block[:1, 1:])


def test_a_moved_copy_with_another_start_point_is_at_distance_zero(faces):
    """The elastic distance of closed curves ignores rotation, translation, scale and the
    start point: a copy of a face turned, shifted, scaled and with every level started
    elsewhere is at distance about 0."""
    face = faces[0]
    rot = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix()
    pts = np.roll(level_points(face), 7, axis=1) @ rot.T * 1.3 + [5.0, -2.0, 9.0]
    copy = dataclasses.replace(face, points=pts)
    d = elastic_level_block([face], [copy])[0, 0]
    assert (d < 1e-3).all(), d


def test_levels_not_closed_in_both_faces_are_nan(faces):
    a, b = faces[0], faces[1]
    valid = a.valid.copy()
    valid[3] = False
    sample_valid = np.ones((4, 40), dtype=bool)
    sample_valid[1, 5:9] = False                          # level 1 partial
    gappy = dataclasses.replace(a, valid=valid, sample_valid=sample_valid)
    assert closed_levels(gappy).tolist() == [True, False, True, False]
    d = elastic_level_block([gappy], [b])[0, 0]
    assert np.isnan(d[[1, 3]]).all() and np.isfinite(d[[0, 2]]).all()
    with pytest.raises(GeometryError, match="differ in"):
        elastic_level_block([a], [synthetic_face(4, k_levels=3, n=40)])
