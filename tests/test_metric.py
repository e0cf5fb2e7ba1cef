"""Tests of facegeo.eval.metric_learning: features, the fit on training identities, the metric file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import synthetic_face

from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from facegeo.eval import metric_learning as fm
from facegeo.core.errors import MetricError
from facegeo.eval.recognition import evaluate

TWO_PI = 2.0 * math.pi
K, N = 6, 48
START_NOISE = 1.0  # mm: expressions move the start points too


def expression_face(identity: fs.Face, rng, strength: float = 0.5, name: str = "") -> fs.Face:
    """`identity` with an "expression": a large random bend of the lower arc (s near pi, the
    chin side) of every curve and random changes of the outer curves' lengths, plus a little
    noise everywhere. The upper arcs and inner lengths are what identifies the subject."""
    s = TWO_PI * np.arange(N) / N
    bump = np.exp(-((s - math.pi) / 0.6) ** 2)[:, None]              # (N, 1) lower arc
    vel = identity.velocity.copy()
    for k in range(K):
        field = strength * bump * rng.normal(size=3) + 0.01 * rng.normal(size=(N, 3))
        vel[k] = cs.sphere_exp(vel[k], cs.project_pointwise(vel[k], field))
    vel = cs.project_to_curves(vel)
    length = identity.length * (1.0 + np.where(np.arange(K) >= K // 2, 0.15, 0.0)
                                * rng.normal(size=K))
    start = identity.start + START_NOISE * rng.normal(size=(K, 3))
    return fs.Face(levels=identity.levels, start=start, velocity=vel, length=length,
                   attrs={"scan_id": name})


def data_set(seed: int, n_subjects: int, n_expr: int = 4):
    rng = np.random.default_rng(seed)
    faces, subjects, expressions = [], [], []
    for i in range(n_subjects):
        ident = synthetic_face(1000 * seed + i, k_levels=K, n=N, amplitude=0.08)
        for e in range(n_expr):
            faces.append(ident if e == 0 else expression_face(ident, rng, name=f"{i}-{e}"))
            subjects.append(f"s{i:02d}")
            expressions.append("neutral" if e == 0 else f"e{e}")
    return faces, subjects, expressions


@pytest.fixture(scope="module")
def fitted():
    faces, subjects, expressions = data_set(1, 8)
    return fm.fit_metric(faces, subjects, expressions, n_arcs=8, n_folds=4, seed=0,
                         training={"kind": "test synthetic"}, impostor_sample=60)


def test_arc_index_is_centred_on_the_start_point():
    arcs = fm.arc_index(48, 8)
    assert arcs[0] == 0 and arcs[-1] == 0 and arcs[2] == 0 and arcs[3] == 1
    assert arcs[24] == 4  # the opposite point (chin side)
    np.testing.assert_array_equal(np.bincount(arcs), 6)
    with pytest.raises(MetricError):
        fm.arc_index(10, 11)


def test_features_sum_to_the_great_circle_parts():
    faces, _, _ = data_set(2, 2)
    feat = fm.pair_features(faces, np.array([[0, 1], [2, 5]]), n_arcs=8)
    a, b = faces[2], faces[5]
    dl = a.max_level / K
    ang = cs.sphere_angle(a.velocity, b.velocity)
    np.testing.assert_allclose(feat["velocity"][1].sum(axis=-1),
                               dl * TWO_PI / N * (ang ** 2).sum(axis=-1), rtol=1e-12)
    np.testing.assert_allclose(feat["start"][1], dl * ((a.start - b.start) ** 2).sum(-1))
    np.testing.assert_allclose(feat["length"][1], dl * (a.length - b.length) ** 2)
    # under the paper's metric the great-circle start is within 1% of the geodesic here
    d = fs.distance(a, b)
    assert feat["velocity"][1].sum() == pytest.approx(d.velocity ** 2, rel=2e-2)


def test_fit_down_weights_what_expressions_move(fitted):
    m = fitted.metric
    rec = fitted.record
    beta = np.array(rec["arc_coefficients"])                          # (K, 8)
    # the lower arc (4, centred where the "chin" bend is) weighs less than the upper one (0)
    assert beta[:, 4].sum() < 0.5 * beta[:, 0].sum()
    # and the outer lengths (randomised by expressions) less than the inner ones
    assert m.level[2, K // 2:].sum() < 0.5 * m.level[2, :K // 2].sum()
    assert m.arc.shape == (K, N) and np.all(m.arc >= fm.ARC_FLOOR * 0.99)
    np.testing.assert_allclose(m.arc.mean(axis=1)[m.level[1] > 0], 1.0)
    assert rec["lambda"] in fm.LAMBDA_GRID
    assert rec["training"]["n_subjects"] == 8 and rec["training"]["kind"] == "test synthetic"
    assert rec["impostor_stats"]["n_pairs"] == 60 and rec["impostor_stats"]["std"] > 0


def test_fitted_metric_beats_the_paper_on_unseen_identities(fitted):
    faces, subjects, expressions = data_set(3, 8)
    import pandas as pd

    scans = pd.DataFrame({"scan_id": [f"x{i}" for i in range(len(faces))], "subject": subjects,
                          "expression": expressions})
    paper = fs.pairwise_distances(faces).total
    fit = fs.pairwise_distances(faces, weights=fitted.metric).total
    sp, *_ = evaluate(paper, scans)
    sf, *_ = evaluate(fit, scans)
    assert sf["eer"] < 0.5 * sp["eer"]
    assert sf["rank1"] >= sp["rank1"]


def test_metric_file_round_trip(tmp_path, fitted):
    path = tmp_path / "metric.json"
    levels = synthetic_face(0, k_levels=K, n=N).levels
    fm.write_metric(path, fitted.metric, levels, fitted.record)
    doc = json.loads(path.read_text())
    assert doc["format"] == "facegeo-metric" and doc["facegeo_version"]
    assert doc["criterion"] and doc["regulariser"] and doc["training"]["n_scans"] == 32
    m, lv, _ = fm.read_metric(path)
    np.testing.assert_array_equal(m.level, fitted.metric.level)
    np.testing.assert_array_equal(m.arc, fitted.metric.arc)
    assert m.scale == fitted.metric.scale
    np.testing.assert_array_equal(lv, levels)
    faces, _, _ = data_set(4, 2)
    assert fs.distance(faces[0], faces[5], weights=m).total == \
        fs.distance(faces[0], faces[5], weights=fitted.metric).total
    fm.check_levels(lv, faces[0])
    with pytest.raises(MetricError, match="levels"):
        fm.check_levels(lv[:-1], faces[0])


@pytest.mark.parametrize("text,match", [("{", "not valid JSON"), ('{"format": "x"}', "not a "),
                                        ('{"format": "facegeo-metric", "version": 9}',
                                         "version"),
                                        ('{"format": "facegeo-metric", "version": 1}',
                                         "missing")])
def test_bad_metric_files(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(MetricError, match=match) as err:
        fm.read_metric(path)
    assert "bad.json" in str(err.value)
    with pytest.raises(MetricError, match="cannot read"):
        fm.read_metric(tmp_path / "absent.json")


def test_fit_rejects_too_little_data():
    faces, subjects, _ = data_set(5, 2, n_expr=2)
    with pytest.raises(MetricError, match="2 training subjects"):
        fm.fit_metric(faces, ["a"] * len(faces))
    with pytest.raises(MetricError, match="genuine"):
        fm.fit_metric(faces, [str(i) for i in range(len(faces))])


def test_cli_fit_metric_and_distance(tmp_path, capsys):
    from facegeo.cli import main
    from facegeo.io.store import write_face, write_faces

    faces, subjects, expressions = data_set(6, 6)
    for f, s, e in zip(faces, subjects, expressions):
        f.attrs = {**f.attrs, "subject": s, "expression": e, "scan_id": f"{s}_{e}",
                   "frame": np.eye(4).tolist(), "nose_tip": [0.0, 0.0, 0.0]}
    store = write_faces(tmp_path / "faces.zarr", faces)
    out = tmp_path / "metric.json"
    assert main(["fit-metric", str(store), "--out", str(out), "--exclude-expression", "e3",
                 "--impostor-sample", "20", "--description", "six synthetic subjects"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["training"]["n_scans"] == 18            # 6 subjects x 3 expressions left
    doc = json.loads(out.read_text())
    assert doc["training"]["excluded_expressions"] == ["e3"]
    assert doc["training"]["description"] == "six synthetic subjects"
    a = write_face(tmp_path / "a.zarr", faces[0])
    b = write_face(tmp_path / "b.zarr", faces[5])
    assert main(["distance", str(a), str(b), "--metric", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    m, _, _ = fm.read_metric(out)
    assert res["total"] == pytest.approx(fs.distance(faces[0], faces[5], weights=m).total,
                                         rel=1e-12)
    assert res["metric"] == "fitted"
    # a metric for other levels is refused with one line naming the file
    other = synthetic_face(0, k_levels=K, n=N, max_level=30.0)
    c = write_face(tmp_path / "c.zarr", other)
    assert main(["distance", str(c), str(c), "--metric", str(out)]) == 2
    err = capsys.readouterr().err
    assert "metric.json" in err and "levels" in err and err.count("\n") == 1


def test_fit_fusion_weighs_the_informative_score():
    rng = np.random.default_rng(4)
    gen = np.r_[np.ones(100, bool), np.zeros(900, bool)]
    z = np.stack([np.where(gen, -2.5, 0.0) + rng.normal(size=1000),   # separates
                  rng.normal(size=1000)], axis=1)                     # noise
    rule = fm.fit_fusion(z, gen)
    w = np.array(rule["weights"])
    assert w.sum() == pytest.approx(2.0) and np.all(w >= 0)
    assert w[0] > 5 * w[1]
    assert rule["n_genuine"] == 100 and rule["n_impostor"] == 900
    # symmetric information: equal weights within a few per cent
    z2 = np.stack([np.where(gen, -2.0, 0.0) + rng.normal(size=1000),
                   np.where(gen, -2.0, 0.0) + rng.normal(size=1000)], axis=1)
    assert np.allclose(fm.fit_fusion(z2, gen)["weights"], 1.0, atol=0.15)
    with pytest.raises(MetricError, match="genuine and impostor"):
        fm.fit_fusion(z[~gen], gen[~gen])
    with pytest.raises(MetricError, match="non-finite"):
        fm.fit_fusion(np.full((4, 2), np.nan), np.array([True, False, True, False]))


def test_fit_metric_fits_a_fusion_rule_on_out_of_fold_training_pairs():
    faces, subjects, expressions = data_set(1, 8)
    for k, f in enumerate(faces):
        f.attrs = {**f.attrs, "scan_id": f"scan{k}"}
    ids = [f.attrs["scan_id"] for f in faces]
    sub = np.array(subjects)
    folds = fm.cv_folds(sub, 4, 0)
    fold = {s: i for i, held in enumerate(folds) for s in held}
    assert sorted(fold) == sorted(set(subjects)) and len(folds) == 4
    rng = np.random.default_rng(0)
    pairs = []
    i, j = np.triu_indices(len(faces), k=1)
    for a, b in zip(i, j):
        if sub[a] == sub[b] or fold[sub[a]] == fold[sub[b]]:
            # an "ICP" that nearly separates subjects
            d = (1.0 if sub[a] == sub[b] else 3.0) + 0.1 * rng.normal()
            pairs.append({"a": ids[b], "b": ids[a], "distance": d})   # either order
    pairs.append({"a": "unknown", "b": ids[0], "distance": 1.0})      # not a training face
    imp = [p["distance"] for p in pairs[:-1] if p["distance"] > 2]
    icp = {"mean": float(np.mean(imp)), "std": float(np.std(imp, ddof=1)), "pairs": pairs}
    fit = fm.fit_metric(faces, subjects, expressions, n_folds=4, seed=0, impostor_sample=30,
                        icp=icp)
    rule = fit.record["fusion"]
    assert rule["n_genuine"] == 8 * 6                       # every genuine pair, out of fold
    assert rule["n_impostor"] == len(imp)
    assert rule["scores"] == ["fitted", "icp"]
    assert rule["stats"][1] == [icp["mean"], icp["std"]]
    assert rule["stats"][0] == [fit.record["impostor_stats"]["mean"],
                                fit.record["impostor_stats"]["std"]]
    assert sum(rule["weights"]) == pytest.approx(2.0)
    assert rule["weights"][1] > rule["weights"][0]            # the better score weighs more
    cv = fit.record["cross_validation"]
    assert cv["criterion"].startswith("held-out partial AUC")
    assert all(0 <= c["heldout_partial_auc"] <= 1 for c in cv["grid"])
    with pytest.raises(MetricError, match="ICP training pairs"):
        fm.fit_metric(faces, subjects, n_folds=4, impostor_sample=30, icp={"mean": 1.0})


def test_features_of_incomplete_faces_fill_unknowns_as_the_distance_renormalises():
    """A missing level takes its pair's mean over the common levels; a bridged sample its
    level's mean over the samples valid in both; a partial level's length the mean over the
    levels closed in both; pairs of complete faces keep their features."""
    rng = np.random.default_rng(3)
    ident = synthetic_face(1, k_levels=K, n=N)
    faces = [expression_face(ident, rng, name=f"f{i}") for i in range(3)]
    pairs = np.array([[0, 1], [0, 2], [1, 2]])
    full = fm.pair_features(faces, pairs, n_arcs=4)
    valid = np.ones(K, dtype=bool)
    valid[4] = False                                   # face 0 lacks level 4
    smask = np.ones((K, N), dtype=bool)
    smask[2, 10:30] = False                            # face 1's level 2 has a gap
    holed = [fs.Face(levels=f.levels, start=f.start, velocity=f.velocity, length=f.length,
                     attrs=dict(f.attrs), valid=v, sample_valid=m)
             for f, v, m in zip(faces, (valid, None, None), (None, smask, None))]
    feat = fm.pair_features(holed, pairs, n_arcs=4)
    dl = fs.level_step(faces[0])
    # pair (0, 2): level 4 is the mean of the other levels, the rest unchanged
    others = np.flatnonzero(np.arange(K) != 4)
    for part in ("start", "velocity", "length"):
        np.testing.assert_allclose(feat[part][1, others], full[part][1, others], rtol=1e-12)
        np.testing.assert_allclose(feat[part][1, 4], full[part][1, others].mean(axis=0),
                                   rtol=1e-12)
    # pair (1, 2): level 2's velocity with the gap's samples at the mean of the others
    ang2 = cs.sphere_angle(faces[1].velocity[2], faces[2].velocity[2]) ** 2
    filled = np.where(smask[2], ang2, ang2[smask[2]].mean())
    arcs = fm.arc_index(N, 4)
    expected = np.bincount(arcs, weights=filled, minlength=4) * dl * TWO_PI / N
    np.testing.assert_allclose(feat["velocity"][2, 2], expected, rtol=1e-12)
    assert feat["velocity"][2, 2].sum() == pytest.approx(dl * TWO_PI * ang2[smask[2]].mean(),
                                                         rel=1e-12)
    # its length at level 2 (partial in face 1) is the mean over the closed levels
    closed = np.flatnonzero(np.arange(K) != 2)
    assert feat["length"][2, 2] == pytest.approx(full["length"][2, closed].mean(), rel=1e-12)
    np.testing.assert_allclose(feat["start"][2], full["start"][2], rtol=1e-12)
    # a fit takes every face, complete or not, and says which were incomplete
    more = [expression_face(synthetic_face(s, k_levels=K, n=N), rng, name=f"s{s}_{e}")
            for s in (2, 3, 4) for e in range(3)]
    fit = fm.fit_metric(holed + more, [x for x in "aaabbbcccddd"], lambdas=(1e-3,),
                        n_folds=2)
    assert fit.record["training"]["incomplete_faces"] == ["f0", "f1"]
    assert fit.record["training"]["n_scans"] == 12
