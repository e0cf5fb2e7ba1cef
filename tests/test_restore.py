"""Tests of facegeo.curves.restore: missing radial curves from the mirror curve or a PCA model."""

from __future__ import annotations

import numpy as np
import pytest

from facegeo.core.errors import RadialCurveError
from facegeo.curves import radial as rc
from facegeo.curves.restore import (RadialCurveModel, curves_of_face, mirror_partners,
                                    restore_face, restore_mirror)
from facegeo.mesh.base import Mesh

synth = pytest.importorskip("facegeo.data.synthetic")

K, L, N = 16, 70.0, 50


def synthetic_face(seed: int, n_vertices: int = 6000) -> Mesh:
    rng = np.random.default_rng(seed)
    mesh, tip, _ = synth.synth_face(synth.sample_identity(rng), n_vertices=n_vertices,
                                    rng=np.random.default_rng(seed + 1000))
    return Mesh(mesh.vertices - tip, mesh.triangles, name=f"synth {seed}")


def punch(mesh: Mesh, centre, radius: float) -> Mesh:
    """The mesh without its triangles whose centroid lies within `radius` of `centre`."""
    c = mesh.vertices[mesh.triangles].mean(axis=1)
    keep = np.linalg.norm(c - np.asarray(centre), axis=1) > radius
    return Mesh(mesh.vertices, mesh.triangles[keep], name=mesh.name + " (holed)")


def test_mirror_partners():
    np.testing.assert_array_equal(mirror_partners(rc.radial_angles(40)), rc.mirror_index(40))
    np.testing.assert_array_equal(mirror_partners([0.0, 1.0, 2.0]), [0, -1, -1])


def test_restore_mirror_fills_from_the_partner():
    face = synthetic_face(1)
    full = rc.extract_radial_curves(face, K, L, N)
    assert full.valid.all()
    broken = rc.RadialCurves(full.angles, full.points.copy(), full.valid.copy(),
                             list(full.reasons), full.available.copy(), L)
    for k in (3, 6, 10):            # 10 is 6's partner: both missing, neither comes back
        broken.valid[k] = False
        broken.reasons[k] = "hole"
        broken.points[k] = 0.0
    out = restore_mirror(broken)
    assert out.valid.tolist() == [k != 6 and k != 10 for k in range(K)]
    assert out.restored[3] == "mirror" and out.restored[6] == "" and out.reasons[3] == "hole"
    # the synthetic face is symmetric up to its random sampling (mean edge 3.9 mm)
    assert np.abs(out.points[3] - full.points[3]).max() < 1.0
    assert not broken.valid[3]                                  # the input is not changed
    assert out.describe()["restored (mirror)"] == 1


@pytest.mark.slow
def test_model_restores_curves_across_a_hole():
    train = [rc.extract_radial_curves(synthetic_face(s), K, L, N) for s in range(10, 22)]
    model = RadialCurveModel.fit(train, n_components=4)
    assert model.n_train.tolist() == [12] * K
    assert np.all(np.diff(model.variances, axis=1) <= 0)
    face = synthetic_face(5)
    truth = rc.extract_radial_curves(face, K, L, N)
    # a hole on the cheek, 45 mm out along curve 4 (alpha = 90 degrees, towards -x)
    centre = truth.points[4, int(45.0 / L * (N - 1))]
    holed = rc.extract_radial_curves(punch(face, centre, 8.0), K, L, N)
    missing = np.flatnonzero(~holed.valid)
    assert len(missing) >= 1 and all(holed.reasons[k] == "hole" for k in missing)
    assert holed.valid.sum() >= K - 3
    out = model.restore(holed)
    assert out.valid.all() and all(out.restored[k] == "pca" for k in missing)
    for k in missing:
        err = np.linalg.norm(out.points[k] - truth.points[k], axis=1)
        prior = np.linalg.norm(model.mean[k] - truth.points[k], axis=1)
        # the observed part is the section itself; the rest follows the model
        n_obs = int(holed.available[k] / L * (N - 1))
        assert err[:n_obs].max() < 0.2
        # measured: 2.0 mm against 6.1 mm for the mean curve (the mirror curve: 0.3 mm)
        assert err.max() < 0.5 * prior.max()
        assert err.max() < 4.0
    # valid curves are untouched
    np.testing.assert_array_equal(out.points[holed.valid], holed.points[holed.valid])


def test_model_rejects_mismatches():
    a = rc.extract_radial_curves(synthetic_face(2), 8, 50.0, 20)
    b = rc.extract_radial_curves(synthetic_face(3), 8, 50.0, 30)
    with pytest.raises(RadialCurveError, match="at least one"):
        RadialCurveModel.fit([])
    with pytest.raises(RadialCurveError, match="training face 1"):
        RadialCurveModel.fit([a, b])
    with pytest.raises(RadialCurveError, match="n_components"):
        RadialCurveModel.fit([a], n_components=0)
    model = RadialCurveModel.fit([a, a])
    with pytest.raises(RadialCurveError, match="do not match"):
        model.restore(b)
    with pytest.raises(RadialCurveError, match="noise"):
        model.restore(a, noise=0.0)


def test_a_stored_face_restores_as_its_extraction_does(tmp_path):
    """restore_face on a face extracted unrestored (and written and read back) gives what
    extracting with the restoration gives: the face records what restoring needs."""
    from facegeo.io.store import read_radial_face, write_radial_face

    train = [rc.radial_face_from_canonical(synthetic_face(s), K, L, N) for s in (10, 11, 12)]
    model = RadialCurveModel.fit(train, n_components=2)
    face = synthetic_face(5)
    truth = rc.extract_radial_curves(face, K, L, N)
    holed = punch(face, truth.points[4, int(45.0 / L * (N - 1))], 8.0)
    raw = rc.radial_face_from_canonical(holed, K, L, N, attrs={"scan_id": "s5"})
    assert raw.n_valid < K and raw.attrs["n_restored"]["total"] == 0
    assert len(raw.attrs["available"]) == K
    write_radial_face(tmp_path / "s5.zarr", raw)
    back = read_radial_face(tmp_path / "s5.zarr")
    for method in ("mirror", model):
        direct = rc.radial_face_from_canonical(holed, K, L, N, restore=method,
                                               attrs={"scan_id": "s5"})
        later = restore_face(back, method)
        np.testing.assert_array_equal(later.points, direct.points)
        assert later.valid.tolist() == direct.valid.tolist()
        assert later.restored == direct.restored
        assert later.attrs["n_restored"] == direct.attrs["n_restored"]
        assert later.attrs["parameters"] == direct.attrs["parameters"]
        restored = sum(1 for r in later.restored if r)
        assert later.attrs["n_restored"]["total"] == restored == later.n_valid - raw.n_valid
        if method != "mirror":
            assert later.valid.all()              # the model restores every missing curve
    assert restore_face(back, None) is back
    assert back.n_valid == raw.n_valid                          # the input is not changed
    with pytest.raises(RadialCurveError, match="restore must be"):
        restore_face(back, "median")
    bare = type(back)(back.angles, back.points, back.valid, back.max_length,
                      {"scan_id": "old"})
    with pytest.raises(RadialCurveError, match="old: the face does not record"):
        curves_of_face(bare)


def test_model_saves_and_loads_and_names_a_bad_file(tmp_path):
    train = [rc.extract_radial_curves(synthetic_face(s), 8, 50.0, 20) for s in (2, 3, 4)]
    model = RadialCurveModel.fit(train, n_components=2)
    path = model.save(tmp_path / "model.npz")
    back = RadialCurveModel.load(path)
    for name in ("angles", "mean", "components", "variances", "n_train"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.max_length == model.max_length
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]      # no temporary left
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(RadialCurveError, match="junk.npz: cannot read"):
        RadialCurveModel.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", angles=np.zeros(3))
    with pytest.raises(RadialCurveError, match="other.npz: not a facegeo radial curve model"):
        RadialCurveModel.load(tmp_path / "other.npz")
    with pytest.raises(RadialCurveError, match="missing.npz: cannot read"):
        RadialCurveModel.load(tmp_path / "missing.npz")
