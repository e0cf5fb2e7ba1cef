"""Tests of the radial curves' workflow library: per-scan batches (facegeo.workflow.radial),
the radial metric file and its impostor statistics (facegeo.eval.radial_metric), and the
radial fusions of the recognition summary (facegeo.eval.recognition)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from facegeo.core.errors import MetricError
from facegeo.eval import radial_metric as rm
from facegeo.eval import recognition as rec
from facegeo.geometry.radial_face import RadialMetric, combine_curve_distances
from facegeo.io.meshes import write_mesh
from facegeo.io.store import read_radial_face
from facegeo.workflow import jobs as fb
from facegeo.workflow import radial as fr
from facegeo.workflow.rejection import read_rejection, write_rejected

synth = pytest.importorskip("facegeo.data.synthetic")


def canonical(seed, expression="neutral"):
    from facegeo.mesh.base import Mesh

    identity = synth.sample_identity(np.random.default_rng(seed))
    mesh, tip, _ = synth.synth_face(identity, expression, intensity=1.0, n_vertices=3000,
                                    rng=np.random.default_rng(seed + 100))
    return Mesh(mesh.vertices - tip, mesh.triangles, name=f"synth {seed}")


OPTIONS = fr.radial_options({"n_radial": 8, "points": 24, "max_length": None,
                             "smoothing": 2.0, "restore": None}, max_level=60.0)


def test_radial_options_take_the_level_curves_length_unless_given():
    assert OPTIONS == {"n_radial": 8, "n_samples": 24, "max_length": 60.0, "smoothing": 2.0,
                       "restore": None}
    given = fr.radial_options({"n_radial": 8, "points": 24, "max_length": 45,
                               "restore": "mirror"}, 60.0)
    assert given["max_length"] == 45.0 and given["restore"] == "mirror"


def test_radial_batch_writes_each_scan_and_passes_level_rejections_on(tmp_path):
    """A scan with level curves gets its radial store (the one-scan function's curves, status
    ok with the store's digest); a scan whose level curves were rejected is rejected here
    with the same step and reason, its mesh never read."""
    frames, curves, root = tmp_path / "fr", tmp_path / "cr", tmp_path / "rr"
    rows = []
    for scan, seed in (("a", 1), ("b", 2)):
        path = fb.frame_paths(frames, scan)["canonical_mesh"]
        (frames / "canonical").mkdir(parents=True, exist_ok=True)
        write_mesh(path, canonical(seed))
        (curves / "curves").mkdir(parents=True, exist_ok=True)
        (curves / "curves" / f"{scan}.zarr").mkdir()  # a level store is there
        rows.append({"scan_id": scan, "subject": scan, "expression": "neutral", "path": path})
    write_rejected([], [fb.curve_path(curves, "c")], "c", "curves", "only 2 levels")
    rows.append({"scan_id": "c", "subject": "c", "expression": "neutral", "path": "none.ply"})
    status = fr.radial_batch(rows, frames, curves, root, options=OPTIONS, log=lambda *_: None)
    assert [s["status"] for s in status] == ["ok", "ok", "rejected"]
    assert status[2]["step"] == "curves" and status[2]["reason"] == "only 2 levels"
    assert read_rejection(fr.radial_path(root, "c"))["reason"] == "only 2 levels"
    face = read_radial_face(fr.radial_path(root, "a"))
    direct = fr.radial_faces_of({"a": rows[0]["path"]}, {"a": {"scan_id": "a"}}, OPTIONS)[0]
    np.testing.assert_allclose(face.points, direct.points, atol=1e-9)
    assert np.array_equal(face.valid, direct.valid) and face.attrs["subject"] == "a"
    assert status[0]["digest"] == fb.outputs_digest([fr.radial_path(root, "a")])
    assert status[0]["digest"] != status[1]["digest"]


def test_combine_block_gives_pairs_without_common_curves_the_largest_distance():
    d = np.array([[[0.1, 0.2, np.nan], [np.nan, np.nan, np.nan]]])      # (1, 2, 3)
    total, used = fr.combine_block(d)
    assert total.shape == used.shape == (1, 2)
    assert total[0, 0] == pytest.approx(np.sqrt((0.01 + 0.04) / 2))
    assert total[0, 1] == fr.MISSING_DISTANCE == pytest.approx(np.pi)
    assert used.tolist() == [[2.0, 0.0]]
    w = RadialMetric([0.0, 1.0, 1.0])
    # renormalised: the valid curves' weight (1) stands for the whole (2)
    assert fr.combine_block(d, w)[0][0, 0] == pytest.approx(np.sqrt(0.04 * 2 / 1))


def test_impostor_stats_are_over_impostor_pairs_only():
    d = np.array([[0, 1, 5, 7], [1, 0, 6, 8], [5, 6, 0, 2], [7, 8, 2, 0]], dtype=float)
    st = rm.impostor_stats(d, ["a", "a", "b", "b"])
    assert st["n_pairs"] == 4 and st["mean"] == pytest.approx(6.5)
    assert st["std"] == pytest.approx(np.std([5, 7, 6, 8], ddof=1))
    with pytest.raises(MetricError, match="impostor pairs"):
        rm.impostor_stats(d[:2, :2], ["a", "b"])


@pytest.fixture(scope="module")
def training_faces():
    faces = []
    for seed in (1, 2, 3, 4):
        for expression in ("neutral", "smile"):
            attrs = {"scan_id": f"s{seed}_{expression}", "subject": f"s{seed}",
                     "expression": expression}
            faces.append(_radial(seed, expression, attrs))
    return faces


def _radial(seed, expression, attrs):
    from facegeo.curves.radial import radial_face_from_canonical

    return radial_face_from_canonical(canonical(seed, expression), attrs=attrs, **OPTIONS)


def test_radial_metric_file_round_trips_and_its_stats_match_the_distances(training_faces,
                                                                          tmp_path):
    """The file holds the fitted weights (summing to 1), the angles, and impostor statistics
    equal to those of the distances recomputed from the read-back weights."""
    from facegeo.geometry.radial_face import radial_distance_block

    subjects = [f.attrs["subject"] for f in training_faces]
    doc = rm.fit_radial_metric_file(training_faces, subjects, n_folds=2, seed=0)
    path = rm.write_radial_metric(tmp_path / "radial.json", doc)
    metric, angles, back = rm.read_radial_metric(path)
    assert metric.weights.sum() == pytest.approx(1.0)
    np.testing.assert_array_equal(angles, training_faces[0].angles)
    per_curve = radial_distance_block(training_faces, per_curve=True)
    for name, weights in (("radial", None), ("radial_fitted", metric)):
        expect = rm.impostor_stats(combine_curve_distances(per_curve, weights), subjects)
        assert back["impostor_stats"][name] == pytest.approx(expect)
    bad = dict(doc, format="other")
    with pytest.raises(MetricError, match="not a facegeo radial metric file"):
        rm.write_radial_metric(tmp_path / "bad.json", bad)
    assert not (tmp_path / "bad.json").exists()
    (tmp_path / "short.json").write_text(json.dumps(dict(doc, angles=[0.0])))
    with pytest.raises(MetricError, match="short.json: 'angles'"):
        rm.read_radial_metric(tmp_path / "short.json")


def test_radial_fusions_z_normalise_and_sum_what_the_summary_reports():
    """fusion_radial and fusion_all of summarise are the sums of the z-scores under the two
    files' training statistics; without radial statistics there is none."""
    rng = np.random.default_rng(0)
    subjects = np.repeat(["a", "b", "c", "d"], 3)
    scans = pd.DataFrame({"scan_id": [f"{s}{k}" for s, k in zip(subjects, [0, 1, 2] * 4)],
                          "subject": subjects,
                          "expression": ["neutral", "smile", "open"] * 4})
    same = subjects[:, None] == subjects[None, :]

    def matrix(scale):
        m = rng.uniform(1, 2, (12, 12)) + np.where(same, 0.0, scale)
        m = (m + m.T) / 2
        np.fill_diagonal(m, 0.0)
        return m

    fitted, radial, icp = matrix(0.5), matrix(0.3), matrix(0.2)
    metric_doc = {"fusion": {"stats": [[2.0, 0.5], [1.8, 0.4]], "weights": [0.7, 0.3]}}
    radial_doc = {"impostor_stats": {"radial_fitted": {"mean": 1.9, "std": 0.3}}}
    fusions = rec.radial_fusions(metric_doc, radial_doc)
    assert [f["name"] for f in fusions] == ["fusion_radial", "fusion_all"]
    assert rec.radial_fusions(metric_doc, {}) == [] == rec.radial_fusions(None, radial_doc)
    matrices = {m: (x, scans, m) for m, x in
                (("fitted", fitted), ("icp", icp), ("radial_fitted", radial))}
    summary, _, _, _ = rec.summarise(matrices, scans, metric_doc=metric_doc, fusions=fusions)
    z = {"fitted": (fitted - 2.0) / 0.5, "icp": (icp - 1.8) / 0.4, "radial_fitted":
         (radial - 1.9) / 0.3}
    for name, methods in (("fusion_radial", ["fitted", "radial_fitted"]),
                          ("fusion_all", ["fitted", "radial_fitted", "icp"])):
        fused = sum(z[m] for m in methods)
        np.fill_diagonal(fused, 0.0)
        expect = rec.evaluate(fused, scans, "neutral", 0.001)[0]
        assert summary[name]["eer"] == pytest.approx(expect["eer"])
        assert summary[name]["rank1"] == expect["rank1"]
        assert summary[name]["methods"] == methods
    # a fusion whose matrices are not all there is skipped
    only = {m: matrices[m] for m in ("fitted", "icp")}
    assert "fusion_radial" not in rec.summarise(only, scans, metric_doc=metric_doc,
                                                fusions=fusions)[0]


def test_pair_distances_are_the_block_entries_and_the_pairs_fit_equals_the_full_fit(
        training_faces):
    """radial_pair_distances gives the entries of radial_distance_block; with room for every
    pair, training_pairs lists all of them and the fit is the all-pairs fit; with less,
    every genuine pair is kept and the impostors are a seeded sample."""
    from facegeo.geometry.radial_face import radial_distance_block, radial_pair_distances

    subjects = [f.attrs["subject"] for f in training_faces]
    n = len(training_faces)
    every = rm.training_pairs(subjects)
    assert every.tolist() == np.stack(np.triu_indices(n, k=1), axis=1).tolist()
    assert rm.training_pairs(subjects, 10 ** 6).tolist() == every.tolist()
    block = radial_distance_block(training_faces, per_curve=True)
    per = radial_pair_distances(training_faces, every)
    np.testing.assert_array_equal(per, block[every[:, 0], every[:, 1]])
    full = rm.fit_radial_metric(training_faces, subjects, n_folds=2, per_curve=block)[0]
    paired = rm.fit_radial_metric(training_faces, subjects, n_folds=2, per_curve=per,
                                  pairs=every)[0]
    np.testing.assert_array_equal(full.weights, paired.weights)
    few = rm.training_pairs(subjects, 12, seed=3)
    sub = np.asarray(subjects)
    genuine = sub[few[:, 0]] == sub[few[:, 1]]
    assert len(few) == 12 and genuine.sum() == 4 and (few[:, 0] < few[:, 1]).all()
    assert rm.training_pairs(subjects, 12, seed=3).tolist() == few.tolist()
    assert rm.training_pairs(subjects, 12, seed=4).tolist() != few.tolist()
    doc = rm.fit_radial_metric_file(training_faces, subjects, n_folds=2, max_pairs=20)
    assert doc["training"]["n_pairs"] == 20 and doc["training"]["max_pairs"] == 20
    assert doc["impostor_stats"]["radial"]["n_pairs"] == 16


def test_curve_counts_say_what_became_of_the_curves():
    from facegeo.geometry.radial_face import RadialFace
    from facegeo.workflow.radial import curve_counts

    angles = np.linspace(0, 2 * np.pi, 4, endpoint=False)
    t = np.linspace(0, 1, 5)[:, None]
    points = np.stack([t * [np.cos(a), np.sin(a), -0.2] * 50 for a in angles])

    def face(valid, restored, missing):
        return RadialFace(angles, points, np.array(valid), 50.0,
                          {"scan_id": "s", "missing": missing,
                           "n_restored": {"mirror": restored.count("mirror"),
                                          "pca": restored.count("pca"),
                                          "total": sum(1 for r in restored if r)}},
                          restored=restored)

    faces = [face([True] * 4, [""] * 4, {"hole": 0, "rim": 0}),
             face([True, True, False, True], ["", "pca", "", ""], {"hole": 1, "rim": 1}),
             face([True, False, True, True], ["", "", "mirror", ""], {"hole": 0, "rim": 2})]
    c = curve_counts(faces)
    assert c == {"n_faces": 3, "n_curves": 12, "missing": {"hole": 1, "rim": 3},
                 "restored": {"mirror": 1, "pca": 1}, "valid": 10, "faces_complete": 1,
                 "fewest_valid": 3}
    assert curve_counts([])["fewest_valid"] == 0
