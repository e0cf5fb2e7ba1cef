"""Level curves under the elastic metric: each level compared as a closed curve by the
elastic (SRVF) shape distance (`facegeo.geometry.elastic`, with the search over start
points), the face distance the root mean square over the levels valid in both faces (as for
radial curves, `facegeo.geometry.radial_face.combine_curve_distances`).

This is the elastic alternative to the seed paper's bending metric on the same curves
(config ``distance.curve_metrics``). A level with bridged samples (a partial level) is not a
closed curve of the face and is left out here, as a missing one is.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from facegeo.core.errors import GeometryError
from facegeo.geometry import elastic
from facegeo.geometry.face import Face

__all__ = ["elastic_level_block", "closed_levels", "level_points"]


def level_points(face: Face) -> np.ndarray:
    """(K, N, 3) mm: the face's curve points as stored, else rebuilt (`Face.curve_points`)."""
    return face.points if face.points is not None else face.curve_points()


def closed_levels(face: Face) -> np.ndarray:
    """(K,) bool: the levels of `face` that are whole closed curves (valid, every sample)."""
    return face.sample_mask().all(axis=1)


def elastic_level_block(faces_a: Sequence[Face], faces_b: Sequence[Face] | None = None, *,
                        params: elastic.ElasticParams | None = None,
                        chunk: int | None = None) -> np.ndarray:
    """Per-level elastic distances between every face of `faces_a` and every face of
    `faces_b`.

    Each unordered pair of distinct face objects is computed once (so the all-pairs block is
    exactly symmetric), every level closed in both (`closed_levels`) in one batched call of
    `facegeo.geometry.elastic.distance` (``closed=True``).

    Parameters
    ----------
    faces_a : sequence of Face, length A
    faces_b : sequence of Face, length B, optional
        Default `faces_a`. All faces must have the same ``K`` and ``N``.
    params : ElasticParams, optional
    chunk : int, optional
        At most this many curve pairs per call (a memory bound).

    Returns
    -------
    (A, B, K) float, radians
        NaN where a level is not closed in both faces; 0 between a face and itself.
    """
    faces_b = faces_a if faces_b is None else faces_b
    for f in (*faces_a, *faces_b):
        if not isinstance(f, Face):
            raise GeometryError(f"elastic_level_block needs Face objects, got {type(f).__name__}")
    unique, pairs, inverse = elastic.block_pairs(faces_a, faces_b)
    if not unique:
        return np.zeros((len(faces_a), len(faces_b), 0))
    shapes = {f.velocity.shape[:2] for f in unique}
    if len(shapes) != 1:
        raise GeometryError(f"elastic_level_block: faces differ in (K, N): {sorted(shapes)}")
    closed = np.stack([closed_levels(f) for f in unique])                # (U, K)
    points = np.stack([level_points(f) for f in unique])                # (U, K, N, 3)
    per = elastic.curve_pair_distances(points, closed, pairs, closed=True, params=params,
                                       chunk=chunk, where="elastic_level_block")
    return per[inverse]
