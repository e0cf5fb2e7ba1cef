"""Registered baseline: depth grids against analytic surfaces, the mean reference, a rigidly
moved copy registering to distance ~0, the matrix-product distances against a direct loop
over pairs (symmetry, masks, blocks), errors naming the scan that cannot be registered."""

import numpy as np
import pytest

from facegeo.core.errors import BaselineError, RegistrationError
from facegeo.eval.icp import BaselineParams
from facegeo.eval.registered import (RegisteredParams, Reference, build_reference,
                                     cross_distances, depth_grid, grid_cells, pair_matrix,
                                     params_from_options, register)
from facegeo.mesh.base import Mesh
from helpers import face_like, grid_mesh, moved

ICP = BaselineParams()
PARAMS = RegisteredParams(spacing=3.0, radius=60.0, iterations=1)


def faces():
    """Three face-like height fields of different shape (canonical-like frame)."""
    return {"a": face_like(), "b": face_like(nose=30.0, cheek=4.0, seed=1, jitter=0.3),
            "c": face_like(nose=20.0, cheek=12.0, seed=2, jitter=0.3)}


def direct(z, valid, i, j):
    """RMS depth difference over the cells valid in both, one pair at a time."""
    both = valid[i] & valid[j]
    return float(np.sqrt(np.mean((z[i][both] - z[j][both]) ** 2)))


def random_vectors(n=9, g=40, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.normal(-30.0, 15.0, (n, g))
    valid = rng.random((n, g)) < 0.8
    valid[:, :5] = True  # every pair shares cells
    return z, valid


# --------------------------------------------------------------------------- depth grids


def test_grid_cells_disk():
    index, xy = grid_cells(2.0, 10.0)
    assert np.allclose(xy, index * 2.0)
    assert (np.hypot(xy[:, 0], xy[:, 1]) <= 10.0 + 1e-9).all()
    # every lattice point of the disk: the count of (i, j) with i^2 + j^2 <= 25
    assert len(xy) == sum(1 for i in range(-5, 6) for j in range(-5, 6) if i * i + j * j <= 25)


def test_depth_grid_of_a_plane_and_a_hole():
    v, t = grid_mesh(np.linspace(-20, 20, 21), np.linspace(-20, 20, 21),
                     z=lambda x, y: 0.3 * x - 0.2 * y - 40.0, hole=(8, 12, 8, 12))
    _, xy = grid_cells(1.5, 25.0)
    z, valid = depth_grid(v, t, xy)
    inside = (np.abs(xy) < 19.9).all(axis=1)
    in_hole = ((xy > -4.0) & (xy < 4.0)).all(axis=1)  # the cells left out: x, y in (-4, 4)
    assert not valid[~inside].any()
    assert not valid[in_hole].any()
    assert valid[inside & ~((xy >= -4.1) & (xy <= 4.1)).all(axis=1)].all()
    assert np.allclose(z[valid], 0.3 * xy[valid, 0] - 0.2 * xy[valid, 1] - 40.0, atol=1e-4)
    assert (z[~valid] == 0).all()


def test_depth_grid_sees_the_upper_surface():
    lower, tl = grid_mesh(np.linspace(-10, 10, 5), np.linspace(-10, 10, 5), z=lambda x, y: x * 0)
    upper = lower + [0.0, 0.0, 5.0]
    v = np.concatenate([lower, upper])
    t = np.concatenate([tl, tl + len(lower)])
    z, valid = depth_grid(v, t, np.array([[0.0, 0.0], [3.0, -2.0], [30.0, 0.0]]))
    assert valid.tolist() == [True, True, False]
    assert np.allclose(z[:2], 5.0, atol=1e-5)


# --------------------------------------------------------------------------- the reference


def test_mean_reference_is_the_mean_depth_with_support():
    xs = np.linspace(-30, 30, 31)
    planes = {}
    for k, (h, hole) in enumerate([(0.0, None), (2.0, None), (7.0, (0, 15, 0, 30))]):
        v, t = grid_mesh(xs, xs, z=lambda x, y, h=h: x * 0 - h, hole=hole)
        planes[f"p{k}"] = Mesh(v, t, name=f"p{k}")
    params = RegisteredParams(spacing=2.0, radius=25.0, iterations=0, support=0.9)
    ref = build_reference(planes, params)
    x = ref.xy[:, 0]
    assert ref.source == "mean" and ref.scans == ["p0", "p1", "p2"]
    # support 0.9: only cells every plane covers; the third lacks x < 0 (cells 0..14 of 30)
    assert (x > -0.5).all() and (x > 0.5).sum() > 50  # x = 0 is the rim of the hole
    assert np.allclose(ref.z, -3.0, atol=1e-5)
    loose = build_reference(planes, RegisteredParams(spacing=2.0, radius=25.0, iterations=0,
                                                     support=0.5))
    left = loose.xy[:, 0] < -0.5
    assert left.any() and np.allclose(loose.z[left], -1.0, atol=1e-5)  # two planes there
    assert np.allclose(loose.z[loose.xy[:, 0] > 0.5], -3.0, atol=1e-5)


def test_reference_scan_and_its_errors():
    meshes = faces()
    ref = build_reference(meshes, RegisteredParams(reference="b", spacing=3.0, radius=60.0))
    zb, vb = depth_grid(meshes["b"].vertices, meshes["b"].triangles, ref.xy)
    assert ref.source == "b" and ref.scans == ["b"] and vb.all()
    assert np.array_equal(ref.z, zb)
    with pytest.raises(BaselineError, match="reference: scan 'x' is not"):
        build_reference(meshes, RegisteredParams(reference="x"))
    with pytest.raises(BaselineError, match="no scans"):
        build_reference({}, PARAMS)
    far = {"a": Mesh(meshes["a"].vertices + [500.0, 0.0, 0.0], meshes["a"].triangles)}
    with pytest.raises(BaselineError, match="face region has 0 cells"):
        build_reference(far, PARAMS)


def test_reference_arrays_round_trip():
    ref = build_reference(faces(), PARAMS)
    back = Reference.from_arrays(ref.arrays())
    for key in ("index", "z", "history"):
        assert np.array_equal(getattr(back, key), getattr(ref, key))
    assert (back.source, back.scans, back.spacing, back.radius) == \
        (ref.source, ref.scans, ref.spacing, ref.radius)
    assert len(ref.history) == 1
    with pytest.raises(BaselineError, match="not a reference surface"):
        Reference.from_arrays({"z": ref.z}, name="ref.npz")


# --------------------------------------------------------------------------- registration


@pytest.mark.parametrize("seed", [3, 4])
def test_moved_copy_registers_to_distance_zero(seed):
    meshes = faces()
    ref = build_reference(meshes, PARAMS)
    a = meshes["a"]
    b = moved(a, seed, angle_deg=4.0, shift=4.0)  # two estimates of one canonical frame
    za, va = depth_grid(a.vertices, a.triangles, ref.xy)
    zb, vb = depth_grid(b.vertices, b.triangles, ref.xy)
    before = cross_distances(za[None], va[None], zb[None], vb[None])[0, 0]
    ra, rb = register(a, ref, ICP, PARAMS, "a"), register(b, ref, ICP, PARAMS, "b")
    after = cross_distances(ra.z[None], ra.valid[None], rb.z[None], rb.valid[None])[0, 0]
    other = register(meshes["c"], ref, ICP, PARAMS, "c")
    d_other = cross_distances(ra.z[None], ra.valid[None], other.z[None],
                              other.valid[None])[0, 0]
    assert before > 1.0  # really moved
    assert after < 0.02
    assert d_other > 50 * after
    # the registration undoes the motion M (a -> b, fitted from the vertices): T_b M = T_a
    ones = np.ones((a.n_vertices, 1))
    motion = np.eye(4)
    motion[:3] = np.linalg.lstsq(np.hstack([a.vertices, ones]), b.vertices, rcond=None)[0].T
    assert np.allclose(rb.transform @ motion, ra.transform, atol=1e-4)


def test_pca_init_registers_a_copy_in_any_pose():
    meshes = faces()
    ref = build_reference(meshes, PARAMS)
    pca = BaselineParams(init="pca")
    a = meshes["a"]
    b = moved(a, 7, angle_deg=60.0, shift=60.0)
    ra = register(a, ref, pca, PARAMS, "a")
    rb = register(b, ref, pca, PARAMS, "b")
    assert cross_distances(ra.z[None], ra.valid[None], rb.z[None], rb.valid[None])[0, 0] < 0.05
    with pytest.raises(RegistrationError, match="b: cannot be registered"):
        register(b, ref, ICP, PARAMS, "b")  # from the identity this pose is out of reach


def test_scan_that_cannot_be_registered():
    meshes = faces()
    ref = build_reference(meshes, PARAMS)
    a = meshes["a"]
    gone = Mesh(a.vertices + [300.0, 0.0, 0.0], a.triangles, name="s07_smile")
    with pytest.raises(RegistrationError, match=r"s07_smile: cannot be registered .* 0 vertices"):
        register(gone, ref, ICP, PARAMS)
    v, t = grid_mesh(np.linspace(-20, 20, 11), np.linspace(-20, 20, 11),
                     z=lambda x, y: 20.0 - 0.01 * (x * x + y * y))
    patch = Mesh(v, t, name="s08_patch")  # registers, but covers a small part of the face
    with pytest.raises(RegistrationError, match=r"s08_patch: .* covers \d+\.\d% of the"):
        register(patch, ref, ICP, PARAMS)
    with pytest.raises(RegistrationError, match="tiny: cannot be registered.*3 vertices"):
        register(Mesh(a.vertices[:3], a.triangles[:0]), ref, ICP, PARAMS, "tiny")
    with pytest.raises(RegistrationError, match="cloud: has no triangles"):
        register(Mesh(a.vertices, a.triangles[:0]), ref, ICP, PARAMS, "cloud")


# --------------------------------------------------------------------------- distances


def test_pair_matrix_equals_direct_loop_and_is_symmetric():
    z, valid = random_vectors()
    d = pair_matrix(z, valid)
    n = len(z)
    loop = np.array([[direct(z, valid, i, j) if i != j else 0.0 for j in range(n)]
                     for i in range(n)])
    assert np.allclose(d, loop, rtol=1e-9, atol=1e-9)
    assert np.array_equal(d, d.T) and (np.diag(d) == 0).all()
    # blocks: the same matrix whatever the block size; the reference depth changes nothing
    assert np.allclose(pair_matrix(z, valid, block=2), d, rtol=1e-12, atol=1e-12)
    ref = np.random.default_rng(5).normal(-30.0, 10.0, z.shape[1])
    assert np.allclose(pair_matrix(z, valid, reference_z=ref, block=4), d, rtol=1e-9)
    rows = cross_distances(z[:4], valid[:4], z[2:], valid[2:], block=3)
    assert np.allclose(rows, loop[:4, 2:], rtol=1e-9, atol=1e-9)
    assert np.allclose(np.diag(rows[2:]), 0.0, atol=1e-6)  # the same scans: ~0, not exactly


def test_masks():
    z = np.array([[1.0, 2.0, 3.0, 4.0, 50.0], [3.5, 4.5, 5.5, -7.0, 99.0]])
    valid = np.array([[True, True, True, True, False], [True, True, True, False, True]])
    # common cells 0..2, where the difference is 2.5 everywhere
    assert np.isclose(pair_matrix(z, valid)[0, 1], 2.5, rtol=1e-12)
    changed = z.copy()
    changed[0, 4], changed[1, 3] = -1e3, 1e3  # values under a mask are never read
    assert np.isclose(pair_matrix(changed, valid)[0, 1], 2.5, rtol=1e-12)
    changed[0, 4] = np.nan
    assert np.isclose(pair_matrix(changed, valid)[0, 1], 2.5, rtol=1e-12)
    bad = z.copy()
    bad[0, 0] = np.inf
    with pytest.raises(BaselineError, match="not finite"):
        pair_matrix(bad, valid)
    apart = np.array([[True, False], [False, True]])
    with pytest.raises(BaselineError, match="scans 0 and 1 have no valid cell in common"):
        pair_matrix(np.zeros((2, 2)), apart)
    with pytest.raises(BaselineError, match="one shape"):
        pair_matrix(z, valid[:, :3])


def test_params_from_options():
    icp, reg = params_from_options({"mode": "registered", "init": "pca", "block_size": 5,
                                    "registered": {"radius": 70.0, "reference": "s1"}})
    assert icp.init == "pca" and reg.radius == 70.0 and reg.reference == "s1"
    with pytest.raises(BaselineError, match="min_coverage"):
        RegisteredParams(min_coverage=0.5)
    with pytest.raises(BaselineError, match="spacing"):
        RegisteredParams(spacing=0.0)
