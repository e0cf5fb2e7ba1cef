"""Recognition protocols against hand-computed cases."""

import numpy as np
import pandas as pd
import pytest

from facegeo.core.errors import RecognitionError, StoreError
from facegeo.eval.recognition import (choose_gallery, cmc_curve, equal_error_rate, evaluate,
                                 genuine_ranks, identification, identification_against_means,
                                 leave_one_out_mean_distances, roc_curve, verification,
                                 vr_at_far)
from helpers import scan_table


def symmetric(upper: dict, n: int) -> np.ndarray:
    d = np.zeros((n, n))
    for (i, j), v in upper.items():
        d[i, j] = d[j, i] = v
    return d


# Six scans: subjects A, B, C with a neutral and a smile each.
SCANS6 = scan_table(["A", "A", "B", "B", "C", "C"],
               ["neutral", "smile", "neutral", "smile", "neutral", "smile"])
# Hand-made distances. Gallery: rows 0 (A), 2 (B), 4 (C); probes: 1 (A), 3 (B), 5 (C).
#  probe A_smile: to A 1.0, B 3.0, C 4.0       -> rank 1
#  probe B_smile: to A 2.0, B 2.5, C 5.0       -> rank 2
#  probe C_smile: to A 6.0, B 1.5, C 7.0       -> rank 3
D6 = symmetric({
    (0, 1): 1.0, (1, 2): 3.0, (1, 4): 4.0,
    (0, 3): 2.0, (2, 3): 2.5, (3, 4): 5.0,
    (0, 5): 6.0, (2, 5): 1.5, (4, 5): 7.0,
    (0, 2): 8.0, (0, 4): 9.0, (2, 4): 10.0,
    (1, 3): 11.0, (1, 5): 12.0, (3, 5): 13.0,
}, 6)


def test_identification_hand_computed():
    out = identification(D6, SCANS6)
    assert out["gallery"] == ["A_neutral", "B_neutral", "C_neutral"]
    assert list(out["ranks"]["rank"]) == [1, 2, 3]
    assert out["rank1"] == pytest.approx(1 / 3)
    assert list(out["cmc"]["rate"]) == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert (out["n_gallery"], out["n_probes"], out["n_probes_excluded"]) == (3, 3, 0)


def test_verification_hand_computed():
    out = verification(D6, SCANS6)
    assert (out["n_pairs"], out["n_genuine"], out["n_impostor"]) == (15, 3, 12)
    roc = out["roc"]
    # genuine distances 1, 2.5, 7; impostors 1.5, 2, 3, 4, 5, 6, 8, ..., 13
    at = dict(zip(roc["threshold"], zip(roc["far"], roc["vr"])))
    assert at[1.0] == pytest.approx((0.0, 1 / 3))
    assert at[2.5] == pytest.approx((2 / 12, 2 / 3))
    assert at[7.0] == pytest.approx((6 / 12, 1.0))
    # f = FAR - FRR: at t=3: far 3/12, frr 1/3 -> f < 0; at t=4: far 4/12 = frr 1/3 -> EER 1/3
    assert out["eer"] == pytest.approx(1 / 3)
    # FAR 0.001 lies in the first segment (0, 1/3) -> (1/12, 1/3): VR 1/3
    assert out["vr_at_far"] == pytest.approx(1 / 3)


def test_eer_interpolates_inside_a_segment():
    # genuine 0, 2 ; impostor 1, 3.  ROC: (0,0) t0:(0,.5) t1:(.5,.5) t2:(.5,1) t3:(1,1)
    roc = roc_curve(np.array([0.0, 2.0, 1.0, 3.0]), np.array([True, True, False, False]))
    assert list(roc["far"]) == [0, 0, 0.5, 0.5, 1.0]
    assert list(roc["vr"]) == [0, 0.5, 0.5, 1.0, 1.0]
    # f: -1, -0.5, 0, ... -> crossing exactly at the t1 point, EER 0.5
    assert equal_error_rate(roc) == pytest.approx(0.5)
    # genuine 0, 1.5 ; impostor 1 (x1), 2 (x3): ROC (0,0) (0,.5) (.25,.5) (.25,1) (1,1)
    roc = roc_curve(np.array([0.0, 1.5, 1.0, 2.0, 2.0, 2.0]),
                    np.array([True, True, False, False, False, False]))
    # f at (.25, .5) = .25 - .5 = -.25 ; at (.25, 1) = .25 >= 0: vertical segment at FAR .25
    assert equal_error_rate(roc) == pytest.approx(0.25)
    # a genuinely sloped crossing: tie of one genuine and one impostor at the same distance
    roc = roc_curve(np.array([1.0, 1.0]), np.array([True, False]))
    # ROC (0,0) -> (1,1): crossing FAR = 1 - VR at 0.5
    assert equal_error_rate(roc) == pytest.approx(0.5)
    assert vr_at_far(roc, 0.2) == pytest.approx(0.2)


def test_vr_at_far_interpolation_and_vertical_segments():
    roc = pd.DataFrame({"threshold": [-np.inf, 1, 2, 3], "far": [0, 0.0, 0.002, 1.0],
                        "vr": [0, 0.4, 0.8, 1.0]})
    assert vr_at_far(roc, 0.001) == pytest.approx(0.6)  # halfway along 0.4 -> 0.8
    assert vr_at_far(roc, 0.0) == pytest.approx(0.4)    # top of the vertical segment at 0
    assert vr_at_far(roc, 0.002) == pytest.approx(0.8)
    with pytest.raises(RecognitionError):
        vr_at_far(roc, 1.5)


def test_perfect_separation():
    rng = np.random.default_rng(0)
    subjects = np.repeat(np.arange(8), 4).astype(str)
    expressions = np.tile(["neutral", "smile", "frown", "angry"], 8)
    same = subjects[:, None] == subjects[None, :]
    d = np.where(same, rng.uniform(0, 1, (32, 32)), rng.uniform(2, 3, (32, 32)))
    d = np.triu(d, 1)
    d = d + d.T
    summary, cmc, roc, _ = evaluate(d, scan_table(list(subjects), list(expressions)))
    assert summary["rank1"] == 1.0
    assert summary["eer"] == 0.0
    assert summary["vr_at_far_0.001"] == 1.0
    assert (cmc["rate"] == 1.0).all()
    assert summary["n_gallery"] == 8 and summary["n_probes"] == 24
    assert summary["n_pairs"] == 32 * 31 // 2
    assert summary["n_genuine"] == 8 * 6


def test_random_matrix_eer_near_half():
    rng = np.random.default_rng(12345)
    n = 400
    subjects = np.repeat(np.arange(100), 4).astype(str)
    expressions = np.tile(["neutral", "smile", "frown", "angry"], 100)
    d = rng.uniform(size=(n, n))
    d = np.triu(d, 1)
    d = d + d.T
    summary, cmc, roc, _ = evaluate(d, scan_table(list(subjects), list(expressions)))
    assert abs(summary["eer"] - 0.5) < 0.03
    # random identification: rank-1 about 1 / 100, CMC roughly linear in rank
    assert summary["rank1"] < 0.05
    assert abs(cmc["rate"].iloc[49] - 0.5) < 0.1
    assert summary["vr_at_far_0.001"] < 0.02


def test_ties_are_pessimistic_and_deterministic():
    d = np.ones((4, 4))
    np.fill_diagonal(d, 0)
    scans = scan_table(["A", "A", "B", "B"], ["neutral", "smile", "neutral", "smile"])
    out = identification(d, scans)
    assert list(out["ranks"]["rank"]) == [2, 2]
    assert out["rank1"] == 0.0
    ver = verification(d, scans)
    # every pair at one threshold: the ROC is the diagonal, EER 0.5
    assert ver["eer"] == pytest.approx(0.5)
    assert genuine_ranks(np.array([[1.0, 1.0, 0.5]]), np.array([0]))[0] == 3


def test_gallery_choice_first_by_scan_id_and_expression_option():
    scans = scan_table(["A", "A", "A", "B", "B"], ["neutral", "neutral", "smile", "smile", "neutral"],
                  ids=["a2", "a1", "a3", "b1", "b2"])
    g = choose_gallery(scans)
    assert scans["scan_id"][g["A"]] == "a1" and scans["scan_id"][g["B"]] == "b2"
    g = choose_gallery(scans, "smile")
    assert scans["scan_id"][g["A"]] == "a3" and scans["scan_id"][g["B"]] == "b1"
    with pytest.raises(RecognitionError, match="expression 'scared'"):
        choose_gallery(scans, "scared")


def test_probes_without_gallery_subject_are_excluded():
    scans = scan_table(["A", "A", "B", "B", "C"], ["neutral", "smile", "neutral", "smile", "smile"])
    d = np.full((5, 5), 5.0)
    np.fill_diagonal(d, 0)
    d[0, 1] = d[1, 0] = 1
    d[2, 3] = d[3, 2] = 1
    out = identification(d, scans)
    assert out["n_probes"] == 2 and out["n_probes_excluded"] == 1
    assert out["rank1"] == 1.0


def test_means_identification_and_leave_one_out():
    # probes p0 (A), p1 (B), p2 (A); subjects A, B
    full = np.array([[0.1, 2.0], [3.0, 0.2], [0.3, 1.0]])
    loo = np.array([2.5, 0.5, 0.9])  # without the probe its own mean is farther
    m = leave_one_out_mean_distances(full, loo, ["A", "B", "A"], ["A", "B"])
    assert m.tolist() == [[2.5, 2.0], [3.0, 0.5], [0.9, 1.0]]
    out = identification_against_means(m, ["A", "B", "A"], ["A", "B"], probe_ids=["p0", "p1", "p2"])
    assert list(out["ranks"]["rank"]) == [2, 1, 1]
    assert out["rank1"] == pytest.approx(2 / 3)
    assert (out["n_gallery"], out["n_probes"]) == (2, 3)
    with pytest.raises(RecognitionError, match="no mean"):
        identification_against_means(m, ["A", "C", "A"], ["A", "B"])


def test_cmc_curve_and_bad_inputs():
    cmc = cmc_curve(np.array([1, 1, 3, 2]), 4)
    assert list(cmc["rate"]) == [0.5, 0.75, 1.0, 1.0]
    with pytest.raises(RecognitionError, match="square"):
        identification(np.zeros((3, 4)), SCANS6.iloc[:3])
    with pytest.raises(RecognitionError, match="rows"):
        identification(D6[:5, :5], SCANS6)
    bad = D6.copy()
    bad[1, 2] = np.nan
    with pytest.raises(RecognitionError, match="row 1, column 2"):
        verification(bad, SCANS6)
    with pytest.raises(RecognitionError, match="no impostor"):
        verification(D6[:2, :2], SCANS6.iloc[:2])
    with pytest.raises(RecognitionError, match="missing columns"):
        identification(D6, SCANS6.drop(columns="expression"))


def test_assemble_store_roundtrip(tmp_path):
    from facegeo.eval.recognition import assemble_symmetric, pairs_table
    from facegeo.io.store import read_matrices, write_matrices

    ids = ["a", "b", "c", "d", "e"]
    rng = np.random.default_rng(1)
    full = rng.uniform(1, 2, (5, 5))
    full = np.triu(full, 1) + np.triu(full, 1).T
    blocks = []
    for r0 in (0, 2, 4):
        for c0 in (0, 2, 4):
            if c0 >= r0:
                rows, cols = ids[r0:r0 + 2], ids[c0:c0 + 2]
                blocks.append((rows, cols, full[r0:r0 + 2, c0:c0 + 2]))
    out = assemble_symmetric(blocks, ids)
    assert np.array_equal(out, full)
    with pytest.raises(RecognitionError, match=r"no block covers the pair \(a, e\)"):
        assemble_symmetric(blocks[:2], ids)
    bad = blocks + [(["a"], ["b"], np.array([[9.0]]))]
    with pytest.raises(RecognitionError, match="disagrees"):
        assemble_symmetric(bad, ids)
    scans = scan_table(["A", "A", "B", "B", "C"], ["neutral", "smile"] * 2 + ["neutral"], ids=ids)
    write_matrices(tmp_path / "m.zarr", {"total": full, "start": full / 2}, scans, {"w": 1})
    mats, scans2, attrs = read_matrices(tmp_path / "m.zarr")
    assert np.array_equal(mats["total"], full) and np.array_equal(mats["start"], full / 2)
    assert scans2.equals(scans) and attrs["w"] == 1
    pt = pairs_table(mats, scans2)
    assert len(pt) == 10 and pt["genuine"].sum() == 2
    assert pt.loc[0, "total"] == full[0, 1]
    with pytest.raises(StoreError, match="shape"):
        write_matrices(tmp_path / "x.zarr", {"total": full[:3, :3]}, scans)
    assert not (tmp_path / "x.zarr").exists()


def test_rank1_by_expression_hand_computed():
    from facegeo.eval.recognition import rank1_by_expression

    scans = scan_table(["a", "a", "a", "b", "b", "b"],
                  ["neutral", "smile", "frown", "neutral", "smile", "frown"])
    ranks = pd.DataFrame({"scan_id": ["a_smile", "a_frown", "b_smile", "b_frown"],
                          "rank": [1, 2, 1, 1]})
    assert rank1_by_expression(ranks, scans) == {"smile": 1.0, "frown": 0.5}  # no neutral
    # it agrees with the overall rank-1 of identification (equal probes per expression)
    d = symmetric({(0, 1): 1, (0, 2): 1, (3, 4): 1, (3, 5): 1, (0, 4): 3, (0, 5): 3,
                   (3, 1): 3, (3, 2): 0.5, (1, 2): 1, (4, 5): 1, (1, 4): 2, (1, 5): 2,
                   (2, 4): 2, (2, 5): 2, (0, 3): 2}, 6)
    ident = identification(d, scans)
    per = rank1_by_expression(ident["ranks"], scans)
    assert np.isclose(np.mean(list(per.values())), ident["rank1"])
    assert per["frown"] == 0.5  # a_frown is nearer b's gallery scan


def test_rates_with_rejections_count_rejected_scans_as_misses():
    from facegeo.eval.recognition import rates_with_rejections

    rng = np.random.default_rng(3)
    subjects = [s for s in "abcd" for _ in range(3)]
    expressions = ["neutral", "smile", "frown"] * 4
    full = scan_table(subjects, expressions)
    # separable distances: same subject 1 + noise, different 5 + noise
    same = np.equal.outer(np.array(subjects), np.array(subjects))
    d = np.where(same, 1.0, 5.0) + rng.uniform(0, 0.1, (12, 12))
    d = (d + d.T) / 2
    np.fill_diagonal(d, 0.0)
    summary, _, roc, ranks = evaluate(d, full, "neutral", 0.001)
    none = rates_with_rejections(summary, ranks, full, full["scan_id"], "neutral", roc, 0.001)
    assert none["failure_to_acquire"] == 0.0 and none["n_rejected"] == 0
    assert none["rank1_rejected_as_misses"] == summary["rank1"] == 1.0
    assert none["eer_rejected_as_misses"] == pytest.approx(summary["eer"])
    # reject one probe (b's smile) and a's gallery scan
    keep = [i for i in range(12) if full["scan_id"][i] not in (full["scan_id"][4],
                                                               full["scan_id"][0])]
    sub = full.iloc[keep].reset_index(drop=True)
    s2, _, roc2, ranks2 = evaluate(d[np.ix_(keep, keep)], sub, "neutral", 0.001)
    assert s2["rank1"] == 1.0  # a's probes are left out (no gallery scan of a)
    out = rates_with_rejections(s2, ranks2, full, sub["scan_id"], "neutral", roc2, 0.001)
    assert out["failure_to_acquire"] == pytest.approx(2 / 12)
    assert out["n_probes_total"] == 8
    # 8 probes on all scans: b's smile rejected, a's two probes without their gallery
    assert out["rank1_rejected_as_misses"] == pytest.approx(5 / 8)
    # genuine pairs: 12 on all scans, 12 - 2 - 2 = 8 accepted, all below every impostor
    assert out["n_genuine_total"] == 12 and s2["n_genuine"] == 8
    assert out["vr_at_far_0.001_rejected_as_misses"] == pytest.approx(8 / 12)
    assert s2["vr_at_far_0.001"] == 1.0
    karcher = rates_with_rejections(s2, ranks2, full, sub["scan_id"], None)
    assert karcher["n_probes_total"] == 12 and "eer_rejected_as_misses" not in karcher


# --------------------------------------------------------------------------- summarise

def _two_scores(seed=5):
    """12 scans of 4 subjects; score a separates subjects a, b from the rest badly, score b
    is good but noisy: two matrices with known orderings."""
    rng = np.random.default_rng(seed)
    subjects = [s for s in "abcd" for _ in range(3)]
    scans = scan_table(subjects, ["neutral", "smile", "frown"] * 4)
    same = np.equal.outer(np.array(subjects), np.array(subjects))
    mats = []
    for gap in (0.5, 3.0):
        d = np.where(same, 1.0, 1.0 + gap) + rng.uniform(0, 1.0, (12, 12))
        d = (d + d.T) / 2
        np.fill_diagonal(d, 0.0)
        mats.append(d)
    return scans, mats


def test_fuse_weights_and_bad_weights():
    from facegeo.eval.recognition import fuse, z_normalise

    _, (a, b) = _two_scores()
    plain = fuse([a, b], [(1.0, 2.0), (3.0, 0.5)])
    weighted = fuse([a, b], [(1.0, 2.0), (3.0, 0.5)], [0.25, 2.0])
    za, zb = z_normalise(a, 1.0, 2.0), z_normalise(b, 3.0, 0.5)
    off = ~np.eye(12, dtype=bool)
    assert np.allclose(plain[off], (za + zb)[off])
    assert np.allclose(weighted[off], (0.25 * za + 2.0 * zb)[off])
    assert np.all(np.diag(weighted) == 0.0)
    only_b = fuse([a, b], [(1.0, 2.0), (3.0, 0.5)], [0.0, 1.0])
    assert np.array_equal(np.argsort(only_b, axis=1), np.argsort(np.where(off, zb, 0), axis=1))
    for bad in ([1.0], [-1.0, 1.0], [0.0, 0.0], [np.nan, 1.0]):
        with pytest.raises(RecognitionError, match="weight"):
            fuse([a, b], [(1.0, 2.0), (3.0, 0.5)], bad)


def test_fusion_rule_fitted_legacy_and_absent():
    from facegeo.eval.recognition import fusion_rule

    assert fusion_rule(None) is None
    assert fusion_rule({"impostor_stats": {"mean": 1.0, "std": 2.0}}) is None
    legacy = fusion_rule({"impostor_stats": {"mean": 1.0, "std": 2.0, "n_pairs": 5},
                          "icp_impostor_stats": {"mean": 3.0, "std": 0.5, "n_pairs": 6}})
    assert legacy["weights"] == [1.0, 1.0]
    assert legacy["stats"] == [(1.0, 2.0), (3.0, 0.5)]
    assert legacy["record"]["normalisation"]["icp"]["n_pairs"] == 6
    fitted = fusion_rule({"impostor_stats": {"mean": 1.0, "std": 2.0},
                          "icp_impostor_stats": {"mean": 3.0, "std": 0.5},
                          "fusion": {"scores": ["fitted", "icp"], "stats": [[1.0, 2.0],
                                                                            [3.0, 0.5]],
                                     "weights": [0.3, 1.7], "criterion": "logistic"}})
    assert fitted["weights"] == [0.3, 1.7]
    assert "logistic" in fitted["protocol"]
    assert fitted["record"]["weights"] == [0.3, 1.7]


def test_summarise_methods_fusion_karcher_and_scan_order(tmp_path):
    from facegeo.core.errors import ScanOrderError
    from facegeo.eval.recognition import fuse, summarise

    scans, (a, b) = _two_scores()
    doc = {"training": {"n_scans": 9}, "lambda": 0.1,
           "fusion": {"scores": ["fitted", "icp"], "stats": [[2.0, 0.5], [3.0, 1.0]],
                      "weights": [0.5, 1.5], "criterion": "logistic"}}
    subjects = ["a", "b", "c", "d"]
    karcher = pd.DataFrame(a[:, [0, 3, 6, 9]], columns=subjects).assign(
        scan_id=scans["scan_id"], subject=scans["subject"])
    summary, cmc, roc, ranks = summarise(
        {"paper": (a, scans, "p.zarr"), "fitted": (a, scans, "f.zarr"),
         "icp": (b, scans, "i.zarr")}, scans, metric_doc=doc, metric_file="m.json",
        karcher=karcher)
    assert list(summary) == ["paper", "fitted", "icp", "fusion", "karcher"]
    # each method is evaluate() of its matrix; fusion of the fused matrix
    for name, m in (("paper", a), ("icp", b),
                    ("fusion", fuse([a, b], [(2.0, 0.5), (3.0, 1.0)], [0.5, 1.5]))):
        ref, *_ = evaluate(m, scans)
        for key in ("rank1", "eer", "vr_at_far_0.001", "rank1_by_expression"):
            assert summary[name][key] == ref[key], (name, key)
    assert summary["fitted"]["metric"] == {"file": "m.json", "training": {"n_scans": 9},
                                           "lambda": 0.1}
    assert summary["fusion"]["weights"] == [0.5, 1.5]
    assert summary["karcher"]["n_gallery"] == 4 and summary["karcher"]["metric"] == "fitted"
    assert set(cmc["method"]) == {"paper", "fitted", "icp", "fusion", "karcher"}
    assert set(roc["method"]) == {"paper", "fitted", "icp", "fusion"}
    assert len(ranks[ranks["method"] == "karcher"]) == 12
    assert summary["paper"]["failure_to_acquire"] == 0.0
    # no icp: no fusion; no metric: no fusion, karcher under the paper's metric
    s2, *_ = summarise({"paper": (a, scans, "p"), "fitted": (a, scans, "f")}, scans,
                       metric_doc=doc)
    assert "fusion" not in s2
    s3, *_ = summarise({"paper": (a, scans, "p"), "icp": (b, scans, "i")}, scans,
                       karcher=karcher)
    assert list(s3) == ["paper", "icp", "karcher"] and s3["karcher"]["metric"] == "paper"
    # a matrix in another scan order: named
    shuffled = scans.iloc[[1, 0, *range(2, 12)]]
    with pytest.raises(ScanOrderError, match="i.zarr"):
        summarise({"paper": (a, scans, "p"), "icp": (b, shuffled, "i.zarr")}, scans)
    with pytest.raises(RecognitionError, match="no method"):
        summarise({}, scans)


def test_summarise_fusion_counts_are_the_evaluated_pairs_not_the_training_pairs():
    """Regression: the fusion record's training-pair counts once overwrote the evaluated
    n_genuine / n_impostor, so its rates with rejected scans as misses were scaled by the
    training counts (EER 0.25 instead of about 0.01 on a 60-subject run with 3 rejections)."""
    from facegeo.eval.recognition import fuse, rates_with_rejections, summarise

    scans, (a, b) = _two_scores()
    all_scans = pd.concat([scans, scan_table(["d"], ["squint"]).assign(scan_id="d_squint")],
                          ignore_index=True)                        # one rejected scan
    doc = {"fusion": {"scores": ["fitted", "icp"], "stats": [[2.0, 0.5], [3.0, 1.0]],
                      "weights": [0.5, 1.5], "criterion": "logistic",
                      "n_genuine": 999, "n_impostor": 7777}}
    summary, *_ = summarise({"fitted": (a, scans, "f"), "icp": (b, scans, "i")}, scans,
                            all_scans, metric_doc=doc)
    fused = fuse([a, b], [(2.0, 0.5), (3.0, 1.0)], [0.5, 1.5])
    ref, _, roc, ranks = evaluate(fused, scans)
    ref.update(rates_with_rejections(ref, ranks, all_scans, scans["scan_id"], "neutral", roc))
    got = summary["fusion"]
    assert got["n_genuine"] == ref["n_genuine"] == 12 and got["n_impostor"] == 54
    assert got["n_genuine_training"] == 999 and got["n_impostor_training"] == 7777
    for key in ("eer_rejected_as_misses", "vr_at_far_0.001_rejected_as_misses",
                "rank1_rejected_as_misses", "n_genuine_total"):
        assert got[key] == ref[key], key
    assert got["n_genuine_total"] == 15                            # d has 4 scans now


def test_partial_auc_hand_computed():
    from facegeo.eval.recognition import partial_auc

    # genuine 0.1, 0.3; impostors 0.2, 0.4: ROC (0,0) (0,.5) (.5,.5) (.5,1) (1,1)
    roc = roc_curve(np.array([0.1, 0.2, 0.3, 0.4]), np.array([True, False, True, False]))
    assert partial_auc(roc, 1.0) == pytest.approx(0.75)       # the full AUC
    assert partial_auc(roc, 0.5) == pytest.approx(0.5)        # VR 0.5 on [0, 0.5]
    assert partial_auc(roc, 0.25) == pytest.approx(0.5)       # cut inside a segment
    perfect = roc_curve(np.array([0.1, 0.2, 0.3]), np.array([True, True, False]))
    assert partial_auc(perfect, 0.01) == pytest.approx(1.0)
    with pytest.raises(RecognitionError):
        partial_auc(roc, 0.0)


def test_rates_by_yaw_bin_and_mouth_hand_computed():
    from facegeo.eval.recognition import summarise, yaw_bin

    assert [yaw_bin(v) for v in (0.0, -9.99, 10.0, -25.0, 30.0, 89.0, np.nan)] == \
        ["0-10", "0-10", "10-20", "20-30", "30+", "30+", ""]
    # the scan table as the workflow reads it (text); C_open was rejected
    all_scans = pd.concat([SCANS6, scan_table(["C"], ["open"])], ignore_index=True).assign(
        yaw=["0", "-15", "5", "12", "", "25", "31"],
        mouth=["closed", "open", "closed", "closed", "", "open", "open"])
    summary, *_ = summarise({"paper": (D6, SCANS6, "p")}, SCANS6, all_scans)
    nan = float("nan")
    by_yaw = summary["paper"]["by_yaw"]
    assert list(by_yaw) == ["0-10", "10-20", "20-30", "30+"]
    # probes A_smile (rank 1), B_smile (rank 2), C_smile (rank 3); the gallery is neutral
    expected = {"0-10": (2, 0, 0, nan, nan), "10-20": (2, 0, 2, 0.5, 0.5),
                "20-30": (1, 0, 1, 0.0, 0.0), "30+": (1, 1, 1, nan, 0.0)}
    for label, (n, rejected, probes, rank1, as_misses) in expected.items():
        got = by_yaw[label]
        assert (got["n_scans"], got["n_rejected"], got["n_probes"]) == (n, rejected, probes)
        assert got["failure_to_acquire"] == rejected / n
        np.testing.assert_equal([got["rank1"], got["rank1_rejected_as_misses"]],
                                [rank1, as_misses])
    by_mouth = summary["paper"]["by_mouth"]
    assert list(by_mouth) == ["closed", "open"]
    assert by_mouth["open"] == {"n_scans": 3, "n_rejected": 1, "failure_to_acquire": 1 / 3,
                                "n_probes": 3, "rank1": 0.5, "rank1_rejected_as_misses": 1 / 3}
    assert by_mouth["closed"]["rank1"] == 0.0 and by_mouth["closed"]["n_probes"] == 1
    # no labels: no groups (a table without the columns gives the summary it always gave)
    plain, *_ = summarise({"paper": (D6, SCANS6, "p")}, SCANS6, all_scans.drop(
        columns=["yaw", "mouth"]))
    assert "by_yaw" not in plain["paper"] and "by_mouth" not in plain["paper"]
    empty, *_ = summarise({"paper": (D6, SCANS6, "p")}, SCANS6, all_scans.assign(
        yaw="", mouth=""))
    assert "by_yaw" not in empty["paper"] and "by_mouth" not in empty["paper"]


@pytest.mark.parametrize("n, max_pairs", [(0, 3), (1, 3), (2, 1), (7, 1), (7, 5), (7, 100)])
def test_pairs_in_pieces_are_the_upper_triangle_in_order(tmp_path, n, max_pairs):
    """Every pair i < j once, row-major as np.triu_indices lists them, whatever the piece
    size; written piece by piece, the bytes of the whole table's CSV."""
    from facegeo.eval.recognition import pairs_tables
    from facegeo.io.tables import read_table, write_table_pieces

    rng = np.random.default_rng(n)
    m = rng.uniform(1.0, 2.0, (n, n))
    m = m + m.T
    subjects = [f"p{k // 2}" for k in range(n)]
    scans = pd.DataFrame({"scan_id": [f"s{k}" for k in range(n)], "subject": subjects,
                          "expression": ["neutral"] * n})
    pieces = list(pairs_tables({"total": m, "start": m / 3}, scans, max_pairs=max_pairs))
    assert len(pieces) >= 1
    assert all(len(p) <= max(max_pairs, n - 1) for p in pieces)
    whole = pd.concat(pieces, ignore_index=True)
    i, j = np.triu_indices(n, k=1)
    assert whole["scan_a"].tolist() == [f"s{k}" for k in i]
    assert whole["scan_b"].tolist() == [f"s{k}" for k in j]
    assert np.array_equal(whole["total"].to_numpy(), m[i, j])
    assert np.array_equal(whole["genuine"].to_numpy(), (i // 2) == (j // 2))
    assert list(whole.columns) == ["scan_a", "scan_b", "subject_a", "subject_b", "genuine",
                                   "total", "start"]
    path = tmp_path / "pairs.csv"
    assert write_table_pieces(path, pairs_tables({"total": m, "start": m / 3}, scans,
                                                 max_pairs=max_pairs)) == len(i)
    assert path.read_bytes() == whole.to_csv(index=False, lineterminator="\n").encode()
    if len(i):
        back = read_table(path)
        assert np.array_equal(back["total"].to_numpy(), m[i, j])


def _on_polyline(x, y, xs, ys):
    """Whether each point (x, y) lies on the polyline through (xs, ys) (non-decreasing)."""
    out = []
    for px, py in zip(x, y):
        k = np.flatnonzero((xs[:-1] <= px) & (px <= xs[1:]) & (ys[:-1] <= py) & (py <= ys[1:]))
        ok = False
        for i in k:
            dx, dy = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
            ok |= abs(dx * (py - ys[i]) - dy * (px - xs[i])) <= 1e-12
        out.append(ok)
    return np.array(out)


@pytest.mark.parametrize("seed", range(6))
def test_compact_roc_is_the_whole_roc_without_its_collinear_points(seed):
    from facegeo.eval.recognition import compact_roc_curve, partial_auc

    rng = np.random.default_rng(seed)
    n_gen, n_imp = int(rng.integers(1, 60)), int(rng.integers(1, 3000))
    # coarse values: ties inside and across the two classes
    gen = np.round(rng.normal(1.0, 0.5, n_gen), 1)
    imp = np.round(rng.normal(2.0, 0.6, n_imp), 1 if seed % 2 else 3)
    scores = np.concatenate([gen, imp])
    genuine = np.arange(len(scores)) < n_gen
    whole = roc_curve(scores, genuine)
    cuts = np.sort(rng.integers(0, n_imp + 1, size=int(rng.integers(0, 6))))
    compact = compact_roc_curve(gen, np.split(rng.permutation(imp), cuts))
    assert len(compact) <= 2 * len(np.unique(gen)) + 2
    # every kept row is a row of the whole ROC, bit for bit
    merged = compact.merge(whole, on=["threshold", "far", "vr"], how="left", indicator=True)
    assert (merged["_merge"] == "both").all()
    # every point of the whole ROC lies on the compact polyline
    xs, ys = compact["far"].to_numpy(), compact["vr"].to_numpy()
    assert _on_polyline(whole["far"].to_numpy(), whole["vr"].to_numpy(), xs, ys).all()
    assert equal_error_rate(compact) == pytest.approx(equal_error_rate(whole), abs=1e-12)
    for target in (0.0, 0.001, 0.01, 0.1, 0.5, 1.0):
        assert vr_at_far(compact, target) == pytest.approx(vr_at_far(whole, target), abs=1e-12)
    assert partial_auc(compact, 0.1) == pytest.approx(partial_auc(whole, 0.1), abs=1e-12)
    # the chunks do not matter
    pd.testing.assert_frame_equal(compact, compact_roc_curve(gen, [imp]))


def test_compact_roc_needs_both_classes():
    from facegeo.eval.recognition import compact_roc_curve

    with pytest.raises(RecognitionError, match="no genuine"):
        compact_roc_curve(np.array([]), [np.array([1.0])])
    with pytest.raises(RecognitionError, match="no impostor"):
        compact_roc_curve(np.array([1.0]), [np.array([]), []])


@pytest.mark.parametrize("rows_per_chunk", [1, 3, 7, 100])
def test_verification_in_chunks_of_a_zarr_store_is_verification(tmp_path, rows_per_chunk):
    import zarr

    from facegeo.eval.recognition import verification_in_chunks

    rng = np.random.default_rng(5)
    n = 23
    subjects = [f"s{k % 6}" for k in range(n)]
    scans = pd.DataFrame({"scan_id": [f"x{k:02d}" for k in range(n)], "subject": subjects,
                          "expression": ["neutral"] * n})
    a = np.round(rng.random((n, n)) + 0.4 * np.equal.outer(subjects, subjects), 2)
    d = np.triu(a, 1) + np.triu(a, 1).T
    z = zarr.open_array(str(tmp_path / "m.zarr"), mode="w", shape=d.shape, chunks=(4, 4),
                        dtype="float64")
    z[...] = d
    whole = verification(d, scans, 0.05)
    chunked = verification_in_chunks(z, scans, 0.05, rows_per_chunk=rows_per_chunk)
    pd.testing.assert_frame_equal(chunked.pop("roc"), whole.pop("roc"))
    assert chunked == whole
    d[3, 9] = np.nan
    with pytest.raises(RecognitionError, match="non-finite"):
        verification_in_chunks(d, scans, 0.05, rows_per_chunk=rows_per_chunk)


def test_matrix_store_in_chunks_reads_back_and_opens_lazily(tmp_path, monkeypatch):
    from facegeo.eval.recognition import verification_in_chunks
    from facegeo.io import store
    from facegeo.io.store import open_matrix, read_matrices, write_matrices

    n = 11
    rng = np.random.default_rng(2)
    full = rng.uniform(1, 2, (n, n))
    full = np.triu(full, 1) + np.triu(full, 1).T
    subjects = [f"p{k % 4}" for k in range(n)]
    scans = scan_table(subjects, ["neutral"] * n, ids=[f"s{k:02d}" for k in range(n)])
    write_matrices(tmp_path / "one.zarr", {"total": full}, scans)
    assert open_matrix(tmp_path / "one.zarr")[0].chunks == (n, n)  # small: one chunk
    monkeypatch.setattr(store, "MATRIX_CHUNK", 4)
    write_matrices(tmp_path / "m.zarr", {"total": full, "start": full / 2}, scans)
    lazy, scans2 = open_matrix(tmp_path / "m.zarr")
    assert lazy.chunks == (4, 4) and lazy.shape == (n, n)
    assert np.array_equal(lazy[3:9], full[3:9]) and scans2.equals(scans)
    mats, _, _ = read_matrices(tmp_path / "m.zarr")
    assert np.array_equal(mats["total"], full) and np.array_equal(mats["start"], full / 2)
    chunked = verification_in_chunks(lazy, scans2, 0.1, rows_per_chunk=4)
    whole = verification(full, scans, 0.1)
    pd.testing.assert_frame_equal(chunked.pop("roc"), whole.pop("roc"))
    assert chunked == whole
    with pytest.raises(StoreError, match="no matrix 'length'"):
        open_matrix(tmp_path / "m.zarr", "length")


def test_assembled_into_a_store_in_chunks_is_assemble_symmetric(tmp_path, monkeypatch):
    from facegeo.eval.recognition import assemble_symmetric, assemble_symmetric_into
    from facegeo.io import store
    from facegeo.io.store import create_matrices, read_matrices

    monkeypatch.setattr(store, "MATRIX_CHUNK", 3)
    n = 8
    every = [f"s{k}" for k in range(n + 2)]          # blocks over every scan ...
    ids = [s for s in every if s not in ("s2", "s7")]  # ... gathered for the accepted ones
    rng = np.random.default_rng(4)
    full = rng.uniform(1, 2, (n + 2, n + 2))
    full = np.triu(full, 1) + np.triu(full, 1).T
    cuts = [0, 3, 7, n + 2]
    blocks = [(every[a:b], every[c:d], full[a:b, c:d])
              for i, (a, b) in enumerate(zip(cuts, cuts[1:]))
              for j, (c, d) in enumerate(zip(cuts, cuts[1:])) if j >= i]
    want = assemble_symmetric(blocks, ids, subset=True)
    scans = scan_table(["p"] * n, ["neutral"] * n, ids=ids)
    with create_matrices(tmp_path / "m.zarr", ["total", "half"], scans) as arrays:
        assemble_symmetric_into(arrays["total"], lambda: blocks, ids, subset=True)
        assemble_symmetric_into(arrays["half"], lambda: [(r, c, v / 2) for r, c, v in blocks],
                                ids, subset=True, rows_per_band=5)
    mats, scans2, _ = read_matrices(tmp_path / "m.zarr")
    assert np.array_equal(mats["total"], want) and np.array_equal(mats["half"], want / 2)
    assert scans2.equals(scans)
    # a pair no block covers: an error, and no store
    with pytest.raises(RecognitionError, match=r"no block covers the pair"):
        with create_matrices(tmp_path / "bad.zarr", ["total"], scans) as arrays:
            assemble_symmetric_into(arrays["total"], lambda: blocks[:-1], ids, subset=True)
    assert not (tmp_path / "bad.zarr").exists()


class _RowsOnly:
    """A matrix that can only be read by bands of rows, and counts the rows it gave."""

    def __init__(self, d):
        self.d, self.shape, self.rows_read = d, d.shape, 0

    def __getitem__(self, rows):
        assert isinstance(rows, slice) and rows.step is None, rows
        band = self.d[rows]
        assert len(band) <= 5, "read more than a band"
        self.rows_read += len(band)
        return band.copy()


def test_summarise_by_bands_of_rows_is_summarise_in_memory():
    """Identification, verification and fusion of matrices read 5 rows at a time (never
    whole) give the same summary and tables as the matrices in memory."""
    from facegeo.eval.recognition import FusedMatrix, fuse, summarise

    rng = np.random.default_rng(11)
    subjects = [f"p{k % 7}" for k in range(23)]
    expressions = ["neutral" if k < 7 else ["smile", "frown"][k % 2] for k in range(23)]
    scans = scan_table(subjects, expressions, ids=[f"s{k:02d}" for k in range(23)])
    same = np.equal.outer(subjects, subjects)

    def matrix(scale):
        a = np.round(rng.random((23, 23)) * scale + 0.3 * ~same, 3)  # ties included
        d = np.triu(a, 1) + np.triu(a, 1).T
        return d

    fitted, icp = matrix(1.0), matrix(2.0)
    doc = {"fusion": {"stats": [[1.1, 0.3], [1.9, 0.6]], "weights": [0.7, 0.4]}}
    whole_in = {m: (d, scans, m) for m, d in (("fitted", fitted), ("icp", icp))}
    banded = {m: _RowsOnly(d) for m, d in (("fitted", fitted), ("icp", icp))}
    banded_in = {m: (b, scans, m) for m, b in banded.items()}
    whole = summarise(whole_in, scans, metric_doc=doc, far_target=0.05)
    chunked = summarise(banded_in, scans, metric_doc=doc, far_target=0.05, rows_per_chunk=5)
    assert set(whole[0]) == set(chunked[0]) == {"fitted", "icp", "fusion"}
    assert chunked[0] == whole[0]
    for a, b in zip(whole[1:], chunked[1:]):
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
    assert all(b.rows_read > 0 for b in banded.values())
    # the fused matrix by bands is fuse()'s matrix, diagonal zero
    stats, w = [(1.1, 0.3), (1.9, 0.6)], [0.7, 0.4]
    lazy = FusedMatrix([banded["fitted"], banded["icp"]], stats, w)
    full = fuse([fitted, icp], stats, w)
    assert np.array_equal(np.concatenate([lazy[r:r + 5] for r in range(0, 23, 5)]), full)
    assert np.all(np.diag(full) == 0)
    bad = fitted.copy()
    bad[4, 17] = np.inf
    with pytest.raises(RecognitionError, match="non-finite"):
        summarise({"fitted": (_RowsOnly(bad), scans, "m")}, scans, rows_per_chunk=5)
    with pytest.raises(RecognitionError, match="differ in size"):
        FusedMatrix([fitted, icp[:5, :5]], stats)
