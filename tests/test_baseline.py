"""ICP baseline distance: invariance to rigid motion, sensitivity to shape, symmetry."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from facegeo.baseline import (BaselineParams, block_distances, pair_distance, prepare,
                              symmetric_closest_point_distance)
from facegeo.errors import BaselineError
from facegeo.mesh import Mesh


def face_like(nose=25.0, cheek=8.0, nx=36, ny=44, seed=0, jitter=0.0):
    """A face-sized height field (mm): an off-centre nose ridge, brow, chin, asymmetric bump."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-70, 70, nx), np.linspace(-90, 90, ny))
    x = x + jitter * rng.uniform(-1, 1, x.shape)
    y = y + jitter * rng.uniform(-1, 1, y.shape)
    z = (nose * np.exp(-(x ** 2 / 150 + (y + 5) ** 2 / 900))
         + 10 * np.exp(-((y - 45) ** 2) / 200)                       # brow
         + cheek * np.exp(-((x - 35) ** 2 + (y + 20) ** 2) / 400)    # one cheek only
         - 0.004 * x ** 2 - 0.002 * (y + 10) ** 2)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    t = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return Mesh(v, t, name="face_like")


def moved(mesh, seed, angle_deg=30.0, shift=40.0):
    rng = np.random.default_rng(seed)
    rot = Rotation.from_euler("xyz", rng.uniform(-angle_deg, angle_deg, 3), degrees=True)
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix()
    m[:3, 3] = rng.uniform(-shift, shift, 3)
    return mesh.transformed(m)


PARAMS = BaselineParams(max_points=1500)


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


def test_symmetry_and_block():
    meshes = [face_like(), moved(face_like(nose=32.0), 1), moved(face_like(cheek=16.0), 2)]
    ab = pair_distance(meshes[0], meshes[1], PARAMS)
    ba = pair_distance(meshes[1], meshes[0], PARAMS)
    assert ab == ba
    ids = ["s0", "s1", "s2"]
    full = block_distances(meshes, meshes, PARAMS, ids, ids)
    assert np.array_equal(full, full.T)
    assert np.all(np.diag(full) == 0)
    assert full[0, 1] == ab
    # an off-diagonal block equals the matching part of the full matrix (determinism)
    prepared = [prepare(m, PARAMS) for m in meshes]
    part = block_distances(prepared[:1], prepared[1:], PARAMS, ids[:1], ids[1:])
    assert np.array_equal(part, full[:1, 1:])


def test_bad_input():
    with pytest.raises(BaselineError, match="method"):
        BaselineParams(method="nearest")
    with pytest.raises(BaselineError, match="thresholds"):
        BaselineParams(thresholds=(5.0, 0.0))
    tiny = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), name="tiny.ply")
    with pytest.raises(BaselineError, match="tiny.ply"):
        prepare(tiny)
