"""ICP baseline distance: invariance to rigid motion (PCA init: any pose; canonical init: small
perturbations of a canonical pose), sensitivity to shape, exact symmetry, block = pairs."""

import numpy as np
import pytest

from facegeo.eval.icp import (BaselineParams, block_distances, pair_distance, prepare,
                              symmetric_closest_point_distance)
from facegeo.core.errors import BaselineError
from facegeo.mesh.base import Mesh
from helpers import face_like, moved


PARAMS = BaselineParams(init="pca", max_points=1500)
CANONICAL = BaselineParams(init="canonical", max_points=1500)


def test_default_init_is_canonical():
    assert BaselineParams().init == "canonical"
    assert BaselineParams().max_points == 1000
    assert BaselineParams(init="pca").max_points == 2000
    assert BaselineParams(init="pca", max_points=700).max_points == 700


@pytest.mark.parametrize("seed", [1, 2])
def test_rigid_motion_gives_zero(seed):
    a = face_like()
    b = moved(a, seed)
    assert symmetric_closest_point_distance(a.vertices, b.vertices) > 5.0  # really moved
    assert pair_distance(a, b, PARAMS) < 1e-3


def test_large_rotation_recovered_by_pca_candidates():
    a = face_like()
    b = moved(a, 7, angle_deg=170.0)
    assert pair_distance(a, b, PARAMS) < 1e-3


def test_shape_changes_increase_distance_and_noise_floor():
    a = face_like()
    rng = np.random.default_rng(3)
    noisy = Mesh(a.vertices + rng.normal(0, 0.1, a.vertices.shape), a.triangles)
    d_noise = pair_distance(a, moved(noisy, 4), PARAMS)
    d_cheek = pair_distance(a, moved(face_like(cheek=20.0), 5), PARAMS)
    d_nose = pair_distance(a, moved(face_like(nose=40.0), 6), PARAMS)
    scaled = Mesh(a.vertices * 1.15, a.triangles)
    d_scale = pair_distance(a, moved(scaled, 8), PARAMS)
    assert 0.05 < d_noise < 0.25  # ~ 0.1 mm noise per axis
    for d in (d_cheek, d_nose, d_scale):
        assert d > 3 * d_noise
    assert d_scale > d_cheek  # 15% scale moves every point, the cheek bump only one region


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_canonical_small_perturbation_gives_zero(seed):
    # face_like is in a canonical-like frame (+z out of the face, +y up); a rigid motion of a
    # few degrees and mm, as between two scans' estimated canonical frames
    a = face_like(jitter=1.0, seed=seed)
    b = moved(a, seed, angle_deg=4.0, shift=4.0)
    assert symmetric_closest_point_distance(a.vertices, b.vertices) > 0.8  # really moved
    assert pair_distance(a, b, CANONICAL) < 1e-3


def test_canonical_starts_from_identity():
    # a half turn is far outside what ICP from the identity recovers (PCA init recovers it,
    # above): canonical init really trusts the given frame
    a = face_like()
    b = moved(a, 7, angle_deg=170.0)
    assert pair_distance(a, b, CANONICAL) > 5.0


def test_canonical_shape_changes_increase_distance():
    a = face_like()
    rng = np.random.default_rng(3)
    noisy = Mesh(a.vertices + rng.normal(0, 0.1, a.vertices.shape), a.triangles)
    d_noise = pair_distance(a, moved(noisy, 4, angle_deg=3.0, shift=3.0), CANONICAL)
    d_nose = pair_distance(a, moved(face_like(nose=40.0), 6, angle_deg=3.0, shift=3.0), CANONICAL)
    assert 0.05 < d_noise < 0.25
    assert d_nose > 3 * d_noise


@pytest.mark.parametrize("params", [PARAMS, CANONICAL], ids=["pca", "canonical"])
def test_symmetry_and_block_both_inits(params):
    small = dict(angle_deg=3.0, shift=3.0) if params.init == "canonical" else {}
    meshes = [face_like(jitter=0.5), moved(face_like(nose=32.0, seed=1, jitter=0.5), 1, **small),
              moved(face_like(cheek=16.0, seed=2, jitter=0.5), 2, **small)]
    prepared = [prepare(m, params) for m in meshes]
    for i in range(3):
        for j in range(i + 1, 3):
            assert pair_distance(prepared[i], prepared[j], params) == \
                pair_distance(prepared[j], prepared[i], params)
    ids = ["s0", "s1", "s2"]
    full = block_distances(prepared, prepared, params, ids, ids)
    assert np.array_equal(full, full.T) and np.all(np.diag(full) == 0)
    assert np.all(full[~np.eye(3, dtype=bool)] > 0.5)
    # rows x cols blocks in either orientation agree with the pairs (workflow: upper blocks)
    part = block_distances(prepared[1:], prepared[:2], params, ids[1:], ids[:2])
    assert np.array_equal(part, full[1:, :2])
    assert full[0, 2] == pair_distance(meshes[0], meshes[2], params)  # Mesh or PreparedMesh


def test_bad_input():
    with pytest.raises(BaselineError, match="method"):
        BaselineParams(method="nearest")
    with pytest.raises(BaselineError, match="init"):
        BaselineParams(init="identity")
    with pytest.raises(BaselineError, match="thresholds"):
        BaselineParams(thresholds=(5.0, 0.0))
    tiny = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), name="tiny.ply")
    with pytest.raises(BaselineError, match="tiny.ply"):
        prepare(tiny)


def test_crop_keeps_the_face_round_the_tip_and_trim_ignores_what_one_scan_lacks():
    """Cropping: what lies beyond crop_radius of the tip (the origin of the canonical frame)
    is not used, so a neck that moves does not change the distance. Trimming: a scan whose
    copy lacks a region (a hidden cheek) is at distance ~0 once that region's share of the
    closest-point distances is trimmed, and at a clear distance without the trim; the pair
    distance stays symmetric."""
    face = face_like(nx=60, ny=72)
    v = face.vertices
    tip = v[np.argmax(v[:, 2])]
    face = Mesh(v - tip, face.triangles, name="face")
    r = np.linalg.norm(face.vertices, axis=1)
    neck = face.vertices.copy()
    neck[r > 80.0, 2] -= 15.0                               # the far part moved away
    moved_far = Mesh(neck, face.triangles, name="neck moved")
    plain, cropped = BaselineParams(), BaselineParams(crop_radius=75.0)
    assert pair_distance(face, moved_far, plain) > 1.0
    assert pair_distance(face, moved_far, cropped) < 1e-6
    assert len(prepare(face, cropped).vertices) == int((r <= 75.0).sum())
    # a copy without the triangles of one side beyond 45 mm (its vertices unreferenced are
    # dropped): about 10% of the face
    x = face.vertices[:, 0]
    keep_v = ~((x > 45.0) & (r > 45.0))
    share = 1.0 - keep_v.mean()
    assert 0.05 < share < 0.2
    new = -np.ones(len(x), dtype=np.int64)
    new[keep_v] = np.arange(int(keep_v.sum()))
    tri = face.triangles[keep_v[face.triangles].all(axis=1)]
    part = Mesh(face.vertices[keep_v], new[tri], name="part")
    trimmed = BaselineParams(trim=min(0.45, share + 0.1))
    whole = pair_distance(face, part, plain)
    assert whole > 0.5
    assert pair_distance(face, part, trimmed) < min(0.1, 0.1 * whole)   # mm, 2.4 mm grid
    assert pair_distance(face, part, trimmed) == pair_distance(part, face, trimmed)
    for bad in ({"crop_radius": 0.0}, {"trim": 0.5}, {"trim": -0.1}):
        with pytest.raises(BaselineError):
            BaselineParams(**bad)
