"""Tests of facegeo.eval.refine: refining a matrix of lower bounds where recognition decides."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from facegeo.core.errors import RecognitionError
from facegeo.eval import recognition as rec
from facegeo.eval.refine import operating_brackets, refine_distances
from helpers import scan_table

EXPRESSIONS = ["neutral", "smile", "frown", "angry", "squint"]


def grid(subjects, expressions):
    """A scan table with every subject in every expression."""
    return scan_table([s for s in subjects for _ in expressions],
                      [e for _ in subjects for e in expressions])


def synthetic_matrix(n_subjects=14, seed=0, spread=0.35):
    """Exact distances with overlapping genuine and impostor distributions (EER ~ 10-20%)."""
    rng = np.random.default_rng(seed)
    scans = grid([f"s{i:02d}" for i in range(n_subjects)], EXPRESSIONS)
    n = len(scans)
    sub = scans["subject"].to_numpy()
    same = sub[:, None] == sub[None, :]
    e = np.where(same, 1.0, 1.6) * np.exp(spread * rng.normal(size=(n, n)))
    e = np.triu(e, 1)
    e = e + e.T
    return e, scans


def lookup(e, calls=None):
    def exact(pairs):
        if calls is not None:
            calls.append(len(pairs))
        return e[pairs[:, 0], pairs[:, 1]]
    return exact


def loosen(e, low, high, seed=1):
    """bound = exact / ratio, ratio uniform in [low, high], symmetric."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(low, high, size=e.shape)
    r = np.triu(r, 1)
    r = r + r.T + np.eye(len(e))
    return e / r


def same_report(a, b, scans, far_target, all_scans=None):
    """Every number recognition reports from a distance matrix, for two matrices."""
    out = []
    for d in (a, b):
        summary, cmc, roc, ranks = rec.evaluate(d, scans, "neutral", far_target)
        extra = rec.rates_with_rejections(summary, ranks, all_scans if all_scans is not None
                                          else scans, scans["scan_id"], "neutral", roc,
                                          far_target)
        out.append((summary, cmc, ranks, extra))
    (s1, c1, r1, x1), (s2, c2, r2, x2) = out
    assert s1 == s2
    pd.testing.assert_frame_equal(c1, c2)
    pd.testing.assert_frame_equal(r1, r2)
    assert x1 == x2
    return s1


@pytest.mark.parametrize("far_target", [0.001, 0.02])
def test_refined_matrix_reports_what_the_exact_matrix_reports(far_target):
    e, scans = synthetic_matrix()
    bound = loosen(e, 1.0, 1.003)
    calls = []
    res = refine_distances(bound, lookup(e, calls), scans, far_target=far_target)
    summary = same_report(e, res.distances, scans, far_target)
    assert 0.05 < summary["eer"] < 0.4 and summary["rank1"] < 1.0     # not a trivial case
    counts = res.counts()
    assert counts["refined"] == sum(calls) < 0.5 * counts["pairs"]
    assert counts["identification"] > 0 and counts["verification"] > 0
    # exact where refined, the bound elsewhere
    np.testing.assert_array_equal(res.distances[res.refined], e[res.refined])
    off = ~res.refined & ~np.eye(len(e), dtype=bool)
    np.testing.assert_array_equal(res.distances[off], bound[off])
    assert (res.distances[off] != e[off]).all()
    assert 1.0 < res.ratio <= 1.003 and res.band_ratio == pytest.approx(res.ratio * 1.01)
    np.testing.assert_array_equal(res.pairs()[:, 0] < res.pairs()[:, 1], True)


def test_the_bound_matrix_alone_reports_something_else():
    # what the refinement is needed for: the same bounds, unrefined, move the reported rates
    e, scans = synthetic_matrix()
    bound = loosen(e, 1.0, 1.003)
    with pytest.raises(AssertionError):
        same_report(e, bound, scans, 0.001)


def test_rates_with_rejected_scans_are_kept():
    e, scans = synthetic_matrix(seed=4)
    extra = grid(["s00", "s01", "zz"], ["sad", "scared"])
    all_scans = pd.concat([scans, extra], ignore_index=True)
    sizes = all_scans["subject"].value_counts().to_numpy()
    g_all = int((sizes * (sizes - 1) // 2).sum())
    i_all = len(all_scans) * (len(all_scans) - 1) // 2 - g_all
    bound = loosen(e, 1.0, 1.003, seed=5)
    res = refine_distances(bound, lookup(e), scans, far_target=0.01, totals=(g_all, i_all))
    same_report(e, res.distances, scans, 0.01, all_scans)
    names = [name for name, *_ in res.brackets]
    assert "eer_rejected_as_misses" in names and "vr_at_far_rejected_as_misses" in names


def test_identification_is_exact_with_any_lower_bound():
    # identification uses only bound <= exact: bounds up to 3 times too small still give the
    # exact ranks (and CMC), with no verification refinement
    e, scans = synthetic_matrix(seed=2)
    bound = loosen(e, 1.0, 3.0, seed=3)
    res = refine_distances(bound, lookup(e), scans, verify=False)
    a = rec.identification(e, scans)
    b = rec.identification(res.distances, scans)
    pd.testing.assert_frame_equal(a["ranks"], b["ranks"])
    pd.testing.assert_frame_equal(a["cmc"], b["cmc"])
    assert res.counts()["verification"] == 0
    assert res.counts()["refined"] < res.counts()["pairs"]


def test_nearest_neighbour_by_branch_and_bound():
    e, scans = synthetic_matrix(seed=6)
    bound = loosen(e, 1.0, 1.5, seed=7)
    full = refine_distances(bound, lookup(e), scans, verify=False)
    for rank in (1, 3):
        res = refine_distances(bound, lookup(e), scans, verify=False, cmc_rank=rank)
        a = rec.identification(e, scans)
        b = rec.identification(res.distances, scans)
        ra, rb = a["ranks"]["rank"].to_numpy(), b["ranks"]["rank"].to_numpy()
        np.testing.assert_array_equal(np.minimum(ra, rank + 1), np.minimum(rb, rank + 1))
        np.testing.assert_array_equal(a["cmc"]["rate"][:rank], b["cmc"]["rate"][:rank])
        assert res.counts()["refined"] <= full.counts()["refined"]
        # the nearest gallery entry of every probe is the exact one
        gal = rec.choose_gallery(scans).to_numpy()
        probes = [k for k in range(len(e)) if k not in set(gal)]
        np.testing.assert_array_equal(np.argmin(e[np.ix_(probes, gal)], axis=1),
                                      np.argmin(res.distances[np.ix_(probes, gal)], axis=1))


def test_brackets_follow_the_rates():
    e, scans = synthetic_matrix(seed=8)
    sub = scans["subject"].to_numpy()
    roc = rec.roc_curve(*rec.pair_labels(e, sub))  # every point (verification's is compact)
    (name, lo, hi), (name2, lo2, hi2) = operating_brackets(e, sub, 0.01)
    assert (name, name2) == ("eer", "vr_at_far")
    thr = roc["threshold"].to_numpy()
    k = int(np.flatnonzero(thr == hi)[0])
    assert thr[k - 1] == lo
    # the EER lies between the two points' FARs, and changes when a pair inside moves out
    far = roc["far"].to_numpy()
    assert far[k - 1] <= rec.equal_error_rate(roc) <= far[k]
    k2 = int(np.flatnonzero(thr == hi2)[0])
    assert far[k2 - 1] <= 0.01 < far[k2] and thr[k2 - 1] == lo2


def test_refusals():
    e, scans = synthetic_matrix(n_subjects=4)
    with pytest.raises(RecognitionError, match="not a lower bound"):
        refine_distances(e * 1.01, lookup(e), scans)
    with pytest.raises(RecognitionError, match="safety"):
        refine_distances(e, lookup(e), scans, safety=0.5)
    with pytest.raises(RecognitionError, match="symmetric"):
        refine_distances(np.triu(e), lookup(e), scans)
    with pytest.raises(RecognitionError, match="returned"):
        refine_distances(e, lambda p: np.ones(len(p) + 1), scans)


# --------------------------------------------------------------------------- real faces


def pipeline_faces(seed, subjects, expressions, n_vertices, levels, points):
    """Simulated scans through the whole pipeline, as the workflow makes its faces."""
    from facegeo.curves.pipeline import CurveOptions, default_min_levels, scan_to_face
    from facegeo.data.synthetic import subject_ids, synth_scan

    options = CurveOptions(n_levels=levels, n_samples=points, max_level=80.0,
                           min_levels=default_min_levels(levels))
    faces, rows = [], []
    for k, sid in enumerate(subject_ids(subjects), start=1):
        for expr in expressions:
            scan, _ = synth_scan(seed, k, expr, n_vertices=n_vertices)
            faces.append(scan_to_face(scan.mesh, curve_options=options).face)
            rows.append((f"{sid}_{expr}", sid, expr))
    return faces, pd.DataFrame(rows, columns=["scan_id", "subject", "expression"])


def weighted_metric(k, n, seed=11):
    from facegeo.geometry.face_space import FaceMetric

    rng = np.random.default_rng(seed)
    level = rng.uniform(0.2, 2.0, size=(3, k))
    level[1, 0] = 0.0
    return FaceMetric(weights=(1.0, 1.0, 1.0), level=level, arc=rng.uniform(0.3, 3.0, (k, n)),
                      scale=(3.0, 0.4, 5.0), name="fitted")


def check_faces(faces, scans, params, metric):
    from facegeo.geometry import face_space as fs
    from facegeo.geometry.bounds import lower_bounds

    exact = fs.pairwise_distances(faces, weights=metric, params=params).total
    bound = lower_bounds(faces, weights=metric, params=params)
    calls = []

    def compute(pairs):
        calls.append(len(pairs))
        return fs.pair_distances(faces, pairs, weights=metric, params=params).total

    res = refine_distances(bound, compute, scans, far_target=0.001)
    np.testing.assert_array_equal(res.distances[res.refined], exact[res.refined])
    same_report(exact, res.distances, scans, 0.001)
    assert sum(calls) == res.counts()["refined"] < res.counts()["pairs"]
    return res


@pytest.fixture(scope="module")
def smoke_faces():
    # config/smoke.yaml: 3 subjects x (neutral, smile, frown), seed 1, 5000 vertices, K = 6,
    # N = 40, max_level 80 mm (config.yaml), T = 8, max_iter = 40
    return pipeline_faces(1, 3, ["neutral", "smile", "frown"], 5000, 6, 40)


@pytest.mark.slow
@pytest.mark.parametrize("metric", ["paper", "weighted"])
def test_smoke_faces_report_the_same_refined(smoke_faces, metric):
    from facegeo.geometry.curve_space import GeodesicParams

    faces, scans = smoke_faces
    m = (weighted_metric(faces[0].n_levels, faces[0].n_samples) if metric == "weighted"
         else (1.0, 1.0, 1.0))
    check_faces(faces, scans, GeodesicParams(T=8, max_iter=40), m)


@pytest.mark.slow
def test_default_faces_report_the_same_refined():
    # config/config.yaml's faces at a reduced size: 3 of its 6 subjects (seed 0, the six
    # expressions, 20000 vertices), K = 20, N = 100, the default geodesic parameters
    from facegeo.geometry.curve_space import GeodesicParams

    faces, scans = pipeline_faces(0, 3, ["neutral", "smile", "frown", "angry", "squint",
                                         "scared"], 20000, 20, 100)
    for m in ((1.0, 1.0, 1.0), weighted_metric(20, 100)):
        check_faces(faces, scans, GeodesicParams(), m)


# --------------------------------------------------------------------------- the workflow's jobs


def test_refine_jobs_plan_chunks_and_gather():
    from facegeo.geometry import face_space as fs
    from facegeo.geometry.curve_space import GeodesicParams
    from facegeo.workflow import refinement as rf
    from helpers import synthetic_face

    expressions = ["neutral", "smile", "frown"]
    faces, rows = [], []
    for s in range(5):
        for e, amp in zip(expressions, (0.15, 0.2, 0.25)):
            faces.append(synthetic_face(s, k_levels=4, n=24, amplitude=amp))
            rows.append((f"s{s}_{e}", f"s{s}", e))
    scans = pd.DataFrame(rows, columns=["scan_id", "subject", "expression"])
    all_scans = pd.concat([scans, grid(["s0", "x"], ["angry"])], ignore_index=True)
    params = GeodesicParams(T=8, max_iter=40)
    exact = fs.pairwise_distances(faces, params=params)
    bounds = rf.bound_matrices(faces, (1.0, 1.0, 1.0), params)
    np.testing.assert_array_equal(bounds["levels_used"], exact.levels_used)
    plan = rf.plan_pairs(bounds["total"], scans, all_scans, gallery_expression="neutral",
                         far_target=0.001)
    assert 0 < len(plan) < len(faces) * (len(faces) - 1) // 2
    compute = rf.exact_parts(faces, (1.0, 1.0, 1.0), params)
    for drop in (0, len(plan) // 2):
        use = plan[drop:]
        half = len(use) // 2
        chunks = [compute(use[:half]), compute(use[half:])]
        computed = {"pairs": use, **{p: np.concatenate([c[p] for c in chunks])
                                     for p in rf.PARTS}}
        mats, table, record = rf.gather(bounds, scans, all_scans, computed, compute,
                                        gallery_expression="neutral", far_target=0.001)
        refined = np.zeros(exact.total.shape, dtype=bool)
        pos = {s: k for k, s in enumerate(scans["scan_id"])}
        ia = table["scan_a"].map(pos).to_numpy()
        ib = table["scan_b"].map(pos).to_numpy()
        refined[ia, ib] = refined[ib, ia] = True
        for p in rf.PARTS:
            np.testing.assert_array_equal(mats[p][refined], getattr(exact, p)[refined])
        same_report(exact.total, mats["total"], scans, 0.001, all_scans)
        assert record["refined"] == len(table) == int(np.triu(refined).sum())
        assert (record["computed_in_gather"] > 0) == (drop > 0)
        assert record["identification"] > 0 and record["verification"] > 0


def test_a_fused_score_is_kept_too():
    # fusion (recognition.fuse): a non-decreasing entrywise function of the distance; its
    # ranks and rates come out exact as well when it is passed as a transform
    e, scans = synthetic_matrix(seed=12)
    rng = np.random.default_rng(10)
    icp = np.triu(e * np.exp(0.5 * rng.normal(size=e.shape)), 1)
    icp = icp + icp.T
    stats, weights = [(1.5, 0.4), (1.4, 0.6)], [0.7, 1.3]

    def fused(m):
        return rec.fuse([m, icp], stats, weights)

    bound = loosen(e, 1.0, 1.003, seed=11)
    plain = refine_distances(bound, lookup(e), scans, far_target=0.01)
    with pytest.raises(AssertionError):
        same_report(fused(e), fused(plain.distances), scans, 0.01)
    res = refine_distances(bound, lookup(e), scans, far_target=0.01,
                           transforms={"fusion": fused})
    same_report(e, res.distances, scans, 0.01)
    same_report(fused(e), fused(res.distances), scans, 0.01)
    assert any(name.startswith("fusion:") for name, *_ in res.brackets)
    assert res.counts()["refined"] > plain.counts()["refined"]
