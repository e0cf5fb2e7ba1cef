"""Tests of radial faces: facegeo.geometry.radial_face (the face distance under the elastic
metric, its renormalisation over missing curves, blocks, Karcher means), their stores
(facegeo.io.store) and facegeo.curves.radial.radial_face_from_canonical."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import synthetic_face
from scipy.spatial.transform import Rotation

from facegeo.core.errors import GeometryError, RadialCurveError, StoreError
from facegeo.curves import radial as rc
from facegeo.geometry import radial_face as rf
from facegeo.geometry.radial_face import RadialFace, RadialMetric
from facegeo.io import store
from facegeo.mesh.base import Mesh

synth = pytest.importorskip("facegeo.data.synthetic")

K, N, L, SIGMA = 8, 40, 70.0, 2.0


def canonical_mesh(seed: int, expression: str = "neutral", n_vertices: int = 4000) -> Mesh:
    """A clean synthetic face with its tip at the origin: the generator frame is the canonical
    frame (symmetry plane x = 0, +y up, +z out), as in tests/test_radial.py."""
    identity = synth.sample_identity(np.random.default_rng(seed))
    mesh, tip, _ = synth.synth_face(identity, expression, intensity=1.0, n_vertices=n_vertices,
                                    rng=np.random.default_rng(seed + 100))
    return Mesh(mesh.vertices - tip, mesh.triangles, name=f"synth {seed} {expression}")


def radial(seed: int, expression: str = "neutral", **kw) -> RadialFace:
    attrs = {"scan_id": f"s{seed}-{expression}", "subject": f"s{seed}", "expression": expression}
    return rc.radial_face_from_canonical(canonical_mesh(seed, expression), K, L, N, SIGMA,
                                         attrs=attrs, **kw)


@pytest.fixture(scope="module")
def faces() -> dict[str, RadialFace]:
    return {"a": radial(1), "a_smile": radial(1, "smile"), "b": radial(2), "c": radial(3)}


def without_curve(face: RadialFace, k: int, scan_id: str) -> RadialFace:
    """A copy of `face` whose curve `k` is missing (a finite placeholder in its place)."""
    points = face.points.copy()
    points[k] = points[k][:1]                       # the start point repeated
    valid = face.valid.copy()
    valid[k] = False
    return RadialFace(face.angles, points, valid, face.max_length,
                      {**face.attrs, "scan_id": scan_id}, list(face.restored))


# --------------------------------------------------------------------------------------------
# scan -> radial face

def test_radial_face_from_canonical_on_a_synthetic_face():
    mesh = canonical_mesh(1)
    face = rc.radial_face_from_canonical(mesh, K, L, N, SIGMA, attrs={"scan_id": "x"})
    curves = rc.extract_radial_curves(mesh, K, L, N, smoothing=SIGMA)
    assert isinstance(face, RadialFace) and face.all_valid and face.n_valid == K
    assert face.points.shape == (K, N, 3) and face.max_length == L
    np.testing.assert_array_equal(face.points, curves.points)
    np.testing.assert_array_equal(face.angles, rc.radial_angles(K))
    np.testing.assert_allclose(face.points[:, 0], 0.0, atol=1e-9)          # from the tip
    lengths = face.lengths()
    assert np.all(lengths <= L + 1e-9) and np.all(lengths > 0.97 * L)     # chords of the section
    assert face.points[0, -1, 1] > 40 and face.points[K // 2, -1, 1] < -40  # up / down
    assert face.restored == [""] * K
    a = face.attrs
    assert a["scan_id"] == "x" and a["family"] == "radial"
    assert a["parameters"] == {"n_radial": K, "max_length": L, "n_samples": N,
                               "smoothing": SIGMA, "restore": None}
    assert a["missing"] == {r: 0 for r in rc.REASONS} and a["n_missing"] == 0
    assert a["n_restored"] == {"mirror": 0, "pca": 0, "total": 0}
    assert a["reasons"] == [""] * K


def test_radial_face_from_canonical_records_and_restores_missing_curves():
    mesh = canonical_mesh(1)
    full = rc.extract_radial_curves(mesh, K, L, N, smoothing=SIGMA)
    # a hole on curve 2 (alpha = 90 degrees: the -x side), 30 mm out
    centre = full.points[2, 17]
    c = mesh.vertices[mesh.triangles].mean(axis=1)
    holed = Mesh(mesh.vertices, mesh.triangles[np.linalg.norm(c - centre, axis=1) > 6.0],
                 name="holed")
    face = rc.radial_face_from_canonical(holed, K, L, N, SIGMA)
    assert not face.valid[2] and face.attrs["reasons"][2] == "hole"
    assert np.isfinite(face.points).all()
    missing = face.attrs["missing"]
    assert missing["hole"] == int((~face.valid).sum()) == face.attrs["n_missing"] >= 1
    assert face.attrs["n_restored"]["total"] == 0
    mirrored = rc.radial_face_from_canonical(holed, K, L, N, SIGMA, restore="mirror")
    partner = rc.mirror_index(K)[2]
    assert mirrored.valid[partner] and mirrored.valid[2] and mirrored.restored[2] == "mirror"
    np.testing.assert_array_equal(mirrored.points[2], face.points[partner] * [-1.0, 1.0, 1.0])
    assert mirrored.attrs["missing"] == missing                          # as extracted
    n_mirror = sum(r == "mirror" for r in mirrored.restored)
    assert mirrored.attrs["n_restored"] == {"mirror": n_mirror, "pca": 0, "total": n_mirror}
    assert mirrored.attrs["parameters"]["restore"] == "mirror"
    # the restored curve is the mirror image of its partner: close to the true curve
    assert np.abs(mirrored.points[2] - full.points[2]).max() < 1.5
    with pytest.raises(RadialCurveError, match="restore must be"):
        rc.radial_face_from_canonical(mesh, K, L, N, restore="pca")
    with pytest.raises(RadialCurveError, match="n_samples >= 3"):
        rc.radial_face_from_canonical(mesh, K, L, 2)
    with pytest.raises(RadialCurveError, match="parameters"):
        rc.radial_face_from_canonical(mesh, K, L, N, attrs={"parameters": {}})


# --------------------------------------------------------------------------------------------
# the type and the metric

def test_radial_face_checks_its_inputs(faces):
    f = faces["a"]
    with pytest.raises(GeometryError, match="points must have shape"):
        RadialFace(f.angles, f.points[0], max_length=L)
    with pytest.raises(GeometryError, match="angles must have shape"):
        RadialFace(f.angles[:-1], f.points, max_length=L)
    bad = f.points.copy()
    bad[3, 5, 1] = np.nan
    with pytest.raises(GeometryError, match="curve 3 are not finite"):
        RadialFace(f.angles, bad, max_length=L)
    with pytest.raises(GeometryError, match="max_length"):
        RadialFace(f.angles, f.points, max_length=-1.0)
    with pytest.raises(GeometryError, match="booleans"):
        RadialFace(f.angles, f.points, valid=np.full(K, 2), max_length=L)
    with pytest.raises(GeometryError, match="restored"):
        RadialFace(f.angles, f.points, max_length=L, restored=["flipped"] * K)
    with pytest.raises(GeometryError, match="marked invalid"):
        RadialFace(f.angles, f.points, valid=[0] + [1] * (K - 1), max_length=L,
                   restored=["mirror"] + [""] * (K - 1))
    with pytest.raises(GeometryError, match="family"):
        RadialFace(f.angles, f.points, max_length=L, attrs={"family": "level"})
    flat = f.points.copy()
    flat[4] = 0.0
    with pytest.raises(GeometryError, match=r"valid curves \[4\] have no length"):
        RadialFace(f.angles, flat, max_length=L)
    ok = RadialFace(f.angles, flat, valid=[1, 1, 1, 1, 0, 1, 1, 1], max_length=L)
    assert ok.valid.dtype == bool and ok.n_valid == K - 1 and not ok.all_valid
    assert ok.attrs == {"family": "radial"}
    with pytest.raises(GeometryError, match=">= 0"):
        RadialMetric([1.0, -1.0])
    with pytest.raises(GeometryError, match="all be 0"):
        RadialMetric(np.zeros(K))
    with pytest.raises(GeometryError, match="K = 3"):
        rf.radial_distance(f, faces["b"], metric=[1.0, 1.0, 1.0])
    np.testing.assert_allclose(RadialMetric.uniform(K).weights, 1.0 / K)
    other_n = RadialFace(f.angles, f.points[:, ::2], max_length=L)
    with pytest.raises(GeometryError, match="K x N"):
        rf.radial_distance(f, other_n)
    turned = RadialFace(f.angles + 0.1, f.points, max_length=L)
    with pytest.raises(GeometryError, match="other curve angles"):
        rf.radial_distance(f, turned)
    with pytest.raises(GeometryError, match="not a RadialFace"):
        rf.radial_distance_block([f, synthetic_face(0)])


# --------------------------------------------------------------------------------------------
# distances

def test_distance_of_a_face_to_itself_is_zero(faces):
    a = faces["a"]
    assert rf.radial_distance(a, a) == 0.0
    twin = copy.deepcopy(a)
    assert twin is not a
    per = rf.radial_distance(a, twin, per_curve=True)
    assert per.shape == (K,) and np.all(per < 1e-6)
    assert rf.radial_distance(a, twin) < 1e-6


def test_rigid_and_scaled_copy_is_at_distance_zero(faces):
    a = faces["a"]
    R = Rotation.from_euler("xyz", [25.0, -40.0, 70.0], degrees=True).as_matrix()
    moved = RadialFace(a.angles, 1.7 * a.points @ R.T + [3.0, -8.0, 12.0], max_length=1.7 * L)
    # each curve is compared up to rotation, translation and scale (Drira's unit-length SRVFs)
    assert rf.radial_distance(a, moved) < 1e-6
    assert rf.radial_distance(a, faces["b"]) > 0.03


def _sample(poly: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of a polyline at arc-length fractions t."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    return np.stack([np.interp(t * s[-1], s, poly[:, j]) for j in range(3)], axis=-1)


def test_rotated_reparametrised_copy_is_near_zero():
    # the copy samples each (nearly smooth, densely sampled) curve at gamma(t_i) instead of
    # t_i and the whole face is rotated: the polygons are inscribed at other points, which
    # leaves an O(h) distance (facegeo.geometry.elastic), small against another face's and
    # shrinking with N
    mesh, other_mesh = canonical_mesh(1), canonical_mesh(2)
    dense = rc.extract_radial_curves(mesh, K, L, 1000, smoothing=SIGMA)
    other = rc.extract_radial_curves(other_mesh, K, L, 1000, smoothing=SIGMA)
    R = Rotation.from_euler("xyz", [20.0, -30.0, 50.0], degrees=True).as_matrix()
    betas = [0.8, -0.8, 1.0, -0.6] * 2

    def warp(beta, t):
        return np.expm1(beta * t) / math.expm1(beta)

    gaps = []
    for n in (100, 200):
        t = np.linspace(0.0, 1.0, n)
        face = RadialFace(dense.angles, np.stack([_sample(c, t) for c in dense.points]),
                          max_length=L)
        warped = np.stack([_sample(c, warp(b, t)) for c, b in zip(dense.points, betas)])
        assert np.abs(warped - face.points).max() > 5.0                  # really moved
        twin = RadialFace(dense.angles, warped @ R.T, max_length=L)
        far = RadialFace(dense.angles, np.stack([_sample(c, t) for c in other.points]),
                         max_length=L)
        d, d_other = rf.radial_distance(face, twin), rf.radial_distance(face, far)
        assert d < 0.02 and d < 0.3 * d_other
        gaps.append(d)
    assert gaps[1] < 0.65 * gaps[0]


def test_distance_is_symmetric(faces):
    a, b = faces["a"], faces["a_smile"]
    ab, ba = rf.radial_distance(a, b), rf.radial_distance(b, a)
    assert ab > 0.03
    assert ab == pytest.approx(ba, rel=2e-3)
    np.testing.assert_allclose(rf.radial_distance(a, b, per_curve=True),
                               rf.radial_distance(b, a, per_curve=True), rtol=5e-3)


def test_block_equals_the_pairwise_distances(faces):
    group = [faces["a"], faces["a_smile"], faces["b"], without_curve(faces["c"], 5, "c-5")]
    D = rf.radial_distance_block(group)
    n = len(group)
    assert D.shape == (n, n)
    np.testing.assert_array_equal(D, D.T)                                 # upper triangle
    np.testing.assert_array_equal(np.diag(D), 0.0)
    for i in range(n):
        for j in range(i + 1, n):
            # the block aligns the later face onto the earlier, as the pair function does
            assert D[i, j] == rf.radial_distance(group[i], group[j])
            assert D[j, i] == pytest.approx(rf.radial_distance(group[j], group[i]), rel=2e-3)
    per = rf.radial_distance_block(group, per_curve=True)
    assert per.shape == (n, n, K)
    assert np.isnan(per[:, 3, 5]).all() and np.isnan(per[3, :, 5]).all()
    assert np.isfinite(np.delete(per, 5, axis=2)).all()
    np.testing.assert_array_equal(per[0, 2], rf.radial_distance(group[0], group[2],
                                                                per_curve=True))
    np.testing.assert_allclose(rf.combine_curve_distances(per), D, rtol=1e-14, atol=0)
    # a rectangular block with faces in both lists, and in chunks: the same numbers
    rect = rf.radial_distance_block(group[:3], group[1:], chunk=5)
    np.testing.assert_array_equal(rect, D[:3, 1:])
    # zero weights skip their curves: the same as the formula with those weights
    w = np.array([1.0, 0.0, 2.0, 1.0, 0.5, 1.0, 0.0, 3.0])
    np.testing.assert_allclose(rf.radial_distance_block(group, metric=w),
                               rf.combine_curve_distances(per, w), rtol=1e-14, atol=0)


def test_missing_curves_renormalise_the_distance(faces):
    a, b = faces["a"], faces["b"]
    per = rf.radial_distance(a, b, per_curve=True)
    assert np.isfinite(per).all()
    # all valid, uniform weights: the root mean square of the curve distances
    assert rf.radial_distance(a, b) == pytest.approx(math.sqrt(np.mean(per ** 2)), rel=1e-12)
    w = np.random.default_rng(7).uniform(0.2, 2.0, K)
    assert rf.radial_distance(a, b, metric=w) == pytest.approx(
        math.sqrt(np.sum(w * per ** 2)), rel=1e-12)
    # curve 3 missing in b: its term goes, the rest is scaled by sum w / sum_{k != 3} w
    b3 = without_curve(b, 3, "b-3")
    keep = np.arange(K) != 3
    by_hand = math.sqrt(np.sum(w[keep] * per[keep] ** 2) * w.sum() / w[keep].sum())
    assert rf.radial_distance(a, b3, metric=w) == pytest.approx(by_hand, rel=1e-12)
    per3 = rf.radial_distance(a, b3, per_curve=True)
    assert np.isnan(per3[3])
    np.testing.assert_array_equal(per3[keep], per[keep])
    assert rf.radial_distance(a, b3, metric=RadialMetric(w)) == pytest.approx(by_hand,
                                                                               rel=1e-12)
    # missing in the other face instead: the same renormalisation
    a3 = without_curve(a, 3, "a-3")
    assert rf.radial_distance(a3, b, metric=w) == pytest.approx(
        math.sqrt(np.sum(w[keep] * rf.radial_distance(a3, b, per_curve=True)[keep] ** 2)
                  * w.sum() / w[keep].sum()), rel=1e-12)
    # all the weight on the missing curve: undefined, NaN
    only3 = np.zeros(K)
    only3[3] = 1.0
    assert math.isnan(rf.radial_distance(a, b3, metric=only3))
    assert rf.radial_distance(a, b, metric=only3) == pytest.approx(per[3], rel=1e-12)


# --------------------------------------------------------------------------------------------
# Karcher means

def test_karcher_mean_of_copies_is_the_face(faces):
    a = faces["a"]
    mean = rf.radial_karcher_mean([a, copy.deepcopy(a), copy.deepcopy(a)])
    assert isinstance(mean, RadialFace) and mean.all_valid
    per = rf.radial_distance(mean, a, per_curve=True)
    # the mean is the curve resampled uniformly along its own polygon: O(h) from it
    assert np.all(per < 3e-3), per
    assert np.abs(mean.points - a.points).max() < 0.1                    # mm, same frame
    np.testing.assert_allclose(mean.points[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(mean.lengths(), a.lengths(), rtol=1e-9)
    assert mean.max_length == L and mean.restored == [""] * K
    at = mean.attrs
    assert at["family"] == "radial" and at["n_faces"] == 3 and at["converged"]
    assert at["mean_of"] == [a.attrs["scan_id"]] * 3
    assert at["karcher"]["n_curves"] == [3] * K
    assert len(at["karcher"]["iterations"]) == K and all(at["karcher"]["converged"])
    assert np.all(np.array(at["distances"]) < 3e-3)


def test_karcher_mean_of_two_faces_lies_between_them(faces):
    a, b = faces["a"], faces["a_smile"]
    mean = rf.radial_karcher_mean([a, b])
    d_ab = rf.radial_distance(a, b)
    d_a, d_b = rf.radial_distance(mean, a), rf.radial_distance(mean, b)
    # halfway along each curve's geodesic, up to the O(h) of the mean's resampling
    assert 0.4 * d_ab < d_a < 0.65 * d_ab and 0.4 * d_ab < d_b < 0.65 * d_ab
    # a lower variance than either face as the mean (d_ab^2)
    assert d_a ** 2 + d_b ** 2 < 0.8 * d_ab ** 2
    np.testing.assert_allclose(mean.attrs["distances"], [d_a, d_b], rtol=1e-6)
    assert mean.attrs["variance"] == pytest.approx(d_a ** 2 + d_b ** 2, rel=1e-5)
    np.testing.assert_allclose(mean.lengths(), (a.lengths() + b.lengths()) / 2, rtol=1e-9)


def test_karcher_mean_uses_the_curves_each_angle_has(faces):
    a, b = faces["a"], faces["b"]
    a2 = without_curve(without_curve(a, 2, "a"), 3, "a")
    b2 = without_curve(b, 2, "b")
    mean = rf.radial_karcher_mean([a2, b2])
    assert mean.valid.tolist() == [k != 2 for k in range(K)]
    assert np.isfinite(mean.points).all()
    assert mean.attrs["karcher"]["n_curves"] == [2, 2, 0, 1, 2, 2, 2, 2]
    # angle 3: the mean of b's curve alone
    assert rf.radial_distance(mean, b, per_curve=True)[3] < 3e-3
    with pytest.raises(GeometryError, match="no faces"):
        rf.radial_karcher_mean([])


# --------------------------------------------------------------------------------------------
# stores

def _store_bytes(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def _assert_same_face(back: RadialFace, face: RadialFace) -> None:
    for name in ("angles", "points", "valid"):
        x, y = getattr(back, name), getattr(face, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert back.max_length == face.max_length and back.restored == face.restored


def test_radial_store_round_trip_is_bit_for_bit(faces, tmp_path):
    a = faces["a"]
    rng = np.random.default_rng(3)
    points = a.points + rng.normal(scale=1e-3, size=a.points.shape)      # every bit used
    face = RadialFace(a.angles, points, valid=[1, 1, 0, 1, 1, 1, 1, 1], max_length=L,
                      attrs={**a.attrs, "frame": np.eye(4)},
                      restored=["", "", "", "", "", "mirror", "", ""])
    path = store.write_radial_face(tmp_path / "a.zarr", face)
    back = store.read_radial_face(path)
    _assert_same_face(back, face)
    expected = store.jsonable(face.attrs)
    assert back.attrs == {**expected, "facegeo_version": back.attrs["facegeo_version"]}
    # written again from what was read: the same bytes
    again = store.write_radial_face(tmp_path / "again.zarr", back)
    assert _store_bytes(again) == _store_bytes(path)
    with pytest.raises(StoreError, match="already exists"):
        store.write_radial_face(path, face, overwrite=False)
    with pytest.raises(StoreError, match="reserved"):
        store.write_radial_face(tmp_path / "r.zarr", RadialFace(a.angles, a.points, max_length=L,
                                                                attrs={"restored": 1}))
    # the gathered store: all faces, or some in a given order
    group = [face, faces["b"], without_curve(faces["c"], 1, "c-1")]
    gathered = store.write_radial_faces(tmp_path / "faces.zarr", group)
    every = store.read_radial_faces(gathered)
    assert len(every) == 3
    for x, y in zip(every, group):
        _assert_same_face(x, y)
        assert x.attrs == store.jsonable(y.attrs)
    some = store.read_radial_faces(gathered, ids=["c-1", face.attrs["scan_id"]])
    _assert_same_face(some[0], group[2])
    _assert_same_face(some[1], group[0])
    again = store.write_radial_faces(tmp_path / "faces2.zarr", every)
    assert _store_bytes(again) == _store_bytes(gathered)
    with pytest.raises(StoreError, match="no scans"):
        store.read_radial_faces(gathered, ids=["nobody"])
    with pytest.raises(StoreError, match="more than once"):
        store.write_radial_faces(tmp_path / "dup.zarr", [face, face])
    with pytest.raises(StoreError, match="lacks"):
        store.write_radial_faces(tmp_path / "anon.zarr",
                                 [RadialFace(a.angles, a.points, max_length=L)])
    with pytest.raises(StoreError, match="disagree"):
        store.write_radial_faces(tmp_path / "mixed.zarr",
                                 [face, RadialFace(a.angles, a.points[:, ::2], max_length=L,
                                                   attrs=dict(faces["b"].attrs))])


def test_stores_of_the_other_family_are_refused(faces, tmp_path):
    level = synthetic_face(0, k_levels=4, n=30)
    level.attrs.update({"scan_id": "lvl", "subject": "s", "expression": "neutral",
                        "frame": np.eye(4), "nose_tip": [0.0, 0.0, 0.0]})
    level_one = store.write_face(tmp_path / "level.zarr", level)
    level_all = store.write_faces(tmp_path / "level_faces.zarr", [level])
    radial_one = store.write_radial_face(tmp_path / "radial.zarr", faces["a"])
    radial_all = store.write_radial_faces(tmp_path / "radial_faces.zarr", [faces["a"]])
    for reader, path in ((store.read_radial_face, level_one),
                         (store.read_radial_faces, level_all)):
        with pytest.raises(StoreError, match="level-curve store") as err:
            reader(path)
        assert str(path) in str(err.value)
    for reader, path in ((store.read_face, radial_one), (store.read_faces, radial_all)):
        with pytest.raises(StoreError, match="radial-curve store") as err:
            reader(path)
        assert str(path) in str(err.value)
    with pytest.raises(StoreError, match="read_radial_faces"):
        store.read_radial_face(radial_all)
    with pytest.raises(StoreError, match="read_radial_face"):
        store.read_radial_faces(radial_one)
    with pytest.raises(StoreError, match="no such"):
        store.read_radial_face(tmp_path / "absent.zarr")
    # the level-curve stores read as before
    assert store.read_face(level_one).n_levels == 4
    assert store.read_faces(level_all)[0].attrs["scan_id"] == "lvl"
