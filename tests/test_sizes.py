"""facegeo.workflow.sizes: the per-job sizes that `auto` chooses from the data set's size."""

import itertools
import math
from pathlib import Path

import pytest
import yaml

from facegeo.core.errors import ConfigError
from facegeo.workflow import config as fc
from facegeo.workflow import jobs as fb
from facegeo.workflow import sizes as fs

REPO = Path(__file__).resolve().parents[1]
SIZES = [1, 2, 5, 9, 24, 36, 100, 120, 333, 500, 1000, 2500, 4000, 10000, 40000]


def _load(name):
    return yaml.safe_load((REPO / "config" / name).read_text())


def test_auto_jobs_aims_at_the_target_and_respects_floor_and_cap():
    assert fs.auto_jobs(0.0, 10) == 1
    assert fs.auto_jobs(fs.MIN_JOB_CPU_S * 0.99, 10) == 1   # never a job of too little work
    assert fs.auto_jobs(fs.MIN_JOB_CPU_S * 2.5, 10) == 2
    assert fs.auto_jobs(fs.TARGET_JOB_CPU_S, 10) == fs.MIN_JOBS  # small stages: the floor
    assert fs.auto_jobs(fs.TARGET_JOB_CPU_S * 7.5, 10) == 8
    assert fs.auto_jobs(fs.TARGET_JOB_CPU_S * 1000, 10) == 10
    previous = 0
    for work in [0, 1, 5, 10, 30, 100, 500, 1e3, 1e4, 1e5, 1e6, 1e9]:
        jobs = fs.auto_jobs(work, 64)
        assert previous <= jobs <= 64
        if jobs > fs.MIN_JOBS and jobs < 64:    # the target rule: jobs of about the target
            assert work / jobs <= fs.TARGET_JOB_CPU_S < work / (jobs - 1)
        previous = jobs


def test_sizes_grow_with_the_data_set_and_jobs_stay_bounded():
    cfg = fc.validate({})
    previous = None
    for n in SIZES:
        sizes = fs.job_sizes(cfg, n, max(1, n // 6))    # six expressions a subject
        counts = fs.job_counts(cfg, n, max(1, n // 6))
        if previous is not None:   # monotone in n: job counts; sizes past the floor
            p_sizes, p_counts = previous
            for field in ("scans_per_job", "distance_block", "baseline_block",
                          "register_scans", "refine_pairs", "mean_subjects", "loo_subjects"):
                if n >= 4000:    # below, ceil(n / jobs) moves up and down with the jobs
                    assert getattr(sizes, field) >= getattr(p_sizes, field), (n, field)
            for stage in counts:
                assert counts[stage] >= p_counts[stage], (n, stage)
        assert counts["frames"] <= fs.MAX_BATCHES
        assert counts["mean_subject"] <= fs.MAX_BATCHES and counts["mean_loo"] <= fs.MAX_BATCHES
        assert counts["karcher_batch"] == counts["mean_loo"]
        for stage in ("distance_block", "distance_block_fitted", "baseline_block"):
            assert counts[stage] <= fs.MAX_RANGES * (fs.MAX_RANGES + 1) // 2
        previous = sizes, counts
    counts = [fs.job_counts(cfg, n) for n in range(1, 400)]
    for stage in counts[0]:
        assert all(a[stage] <= b[stage] for a, b in itertools.pairwise(counts)), stage
    for s in range(1, 301):   # 600 scans of 1 to 300 subjects: at most the jobs of the work
        counts = fs.job_counts(cfg, 600, s)
        work = 600 * fs.KARCHER_FACE_CPU_S
        assert 1 <= counts["mean_subject"] <= fs.auto_jobs(work, fs.MAX_BATCHES)
        assert 1 <= counts["mean_loo"] <= fs.auto_jobs(work * (600 / s - 1), fs.MAX_BATCHES)
    # the DAG bound: under 2,000 jobs of the sized stages at FRGC size and ten times it
    for n in (4000, 40000):
        counts = fs.job_counts(cfg, n, n // 6)
        means = counts.pop("mean_subject") + counts.pop("mean_loo") + counts.pop("karcher_batch")
        assert sum(counts.values()) < 600 and means <= 3 * fs.MAX_BATCHES
    # the Karcher means of FRGC's size (4,002 scans of 667 subjects): 18 jobs, not 1,334
    counts = fs.job_counts(cfg, 4002, 667)
    assert (counts["mean_subject"], counts["mean_loo"]) == (4, 14)
    # a handful of scans: each stage one job
    assert set(fs.job_counts(cfg, 9).values()) == {1}
    assert set(fs.job_counts(cfg, 9, 3).values()) == {1}


def test_a_job_does_about_the_target_work_where_the_caps_allow():
    cfg = fc.validate({})
    n = 1000
    sizes = fs.job_sizes(cfg, n)
    scan_work = sizes.scans_per_job * fs.SCAN_CPU_S
    assert fs.TARGET_JOB_CPU_S / 2 < scan_work <= fs.TARGET_JOB_CPU_S * 1.1
    block_work = sizes.distance_block ** 2 * fs.DISTANCE_PAIR_CPU_S   # an off-diagonal block
    assert fs.TARGET_JOB_CPU_S / 2 < block_work < fs.TARGET_JOB_CPU_S * 2
    # the ICP matrix hits the cap of 16 row ranges: its blocks are longer than the target
    blocks = fb.blocks(n, sizes.baseline_block)
    assert len(blocks) == fs.MAX_RANGES * (fs.MAX_RANGES + 1) // 2
    # the Karcher means: a job's faces (each scan once in its subject's mean, m - 1 times in
    # the leave-one-out means of its subject's other scans) cost about the target
    n, subjects = 4002, 667
    sizes = fs.job_sizes(cfg, n, subjects)
    m = n / subjects
    mean_work = sizes.mean_subjects * m * fs.KARCHER_FACE_CPU_S
    assert fs.TARGET_JOB_CPU_S / 2 < mean_work <= fs.TARGET_JOB_CPU_S * 1.1
    loo_work = sizes.loo_subjects * m * (m - 1) * fs.KARCHER_FACE_CPU_S
    assert fs.TARGET_JOB_CPU_S / 2 < loo_work <= fs.TARGET_JOB_CPU_S * 1.1
    # a pca start costs more a pair: smaller blocks where the cap allows
    pca = fc.merge(cfg, {"baseline": {"init": "pca"}})
    assert fs.job_sizes(pca, 100).baseline_block < fs.job_sizes(cfg, 100).baseline_block


def test_fixed_sizes_are_kept():
    cfg = fc.validate({"scans_per_job": 3, "distance": {"block_size": 7, "refine_pairs": 11},
                       "baseline": {"block_size": 5, "registered": {"scans_per_job": 2}},
                       "karcher": {"subjects_per_job": 2}})
    assert fs.job_sizes(cfg, 4000) == fs.JobSizes(3, 7, 5, 2, 11, 2, 2)
    assert fs.job_sizes(cfg, 4000, 667) == fs.JobSizes(3, 7, 5, 2, 11, 2, 2)
    mixed = fc.validate({"distance": {"block_size": 7}})
    assert fs.job_sizes(mixed, 4000).distance_block == 7
    assert fs.job_sizes(mixed, 4000).baseline_block == fs.job_sizes(fc.validate({}), 4000) \
        .baseline_block
    assert fs.job_counts(cfg, 9, 3) == {"frames": 3, "curves": 3, "distance_block": 3,
                                        "distance_block_fitted": 3, "baseline_block": 3,
                                        "mean_subject": 2, "mean_loo": 2, "karcher_batch": 2}


def test_schema_defaults_to_auto_and_refuses_other_words():
    cfg = fc.validate({})
    assert cfg["scans_per_job"] == "auto"
    assert cfg["distance"]["block_size"] == cfg["baseline"]["block_size"] == "auto"
    assert cfg["distance"]["refine_pairs"] == cfg["baseline"]["registered"]["scans_per_job"] \
        == cfg["karcher"]["subjects_per_job"] == "auto"
    for bad in ({"scans_per_job": "big"}, {"distance": {"block_size": 0}},
                {"baseline": {"block_size": "Auto"}}, {"karcher": {"subjects_per_job": 0}}):
        with pytest.raises(ConfigError, match="invalid config"):
            fc.validate(bad)


def test_smoke_and_default_configs_get_few_jobs():
    smoke = fc.validate(fc.merge(_load("config.yaml"), _load("smoke.yaml")))
    subjects = smoke["dataset"]["subjects"]
    n = subjects * len(smoke["dataset"]["expressions"])
    assert fs.job_counts(smoke, n, subjects) == dict.fromkeys(
        ("frames", "curves", "distance_block", "distance_block_fitted", "baseline_block",
         "mean_subject", "mean_loo", "karcher_batch"), 1)
    default = fc.validate(_load("config.yaml"))
    subjects = default["dataset"]["subjects"]
    n = subjects * len(default["dataset"]["expressions"])
    counts = fs.job_counts(default, n, subjects)
    # the subjects' means in one job, and at 5 subjects the leave-one-out means (five times
    # the work) too
    assert counts["mean_subject"] == 1 and counts["mean_loo"] == 1
    # the per-scan stages still use the cores of a small machine (they start the critical path)
    # (30 scans: three jobs of ten, each at least MIN_JOB_CPU_S of work)
    assert counts["frames"] == 3 == math.floor(n * fs.SCAN_CPU_S / fs.MIN_JOB_CPU_S)
    assert counts["distance_block"] == 1 and counts["baseline_block"] == 3
    assert math.ceil(n / fs.job_sizes(default, n).scans_per_job) == counts["frames"]


def test_stage_folders_name_auto_sizes_as_the_fixed_ones():
    """A job size changes no result: the sweep's shared stages keep their folders whether its
    sizes are auto or 8 / 20 / 50."""
    cfg = fc.validate(fc.merge(_load("config.yaml"), _load("sweep.yaml")))
    plan = fc.stage_plan(cfg)
    assert {c.roots["frames"] for c in plan} == {"results/sweep/stages/frames-3634f8865231"}
    # (the ICP folder names the baseline parameters: 15 iterations a stage)
    assert {c.roots["icp"] for c in plan} == {"results/sweep/stages/icp-4b5815beb4fd"}
    assert {c.roots["curves"] for c in plan} == {
        f"results/sweep/stages/curves-{h}" for h in (
            "875baea97ead", "9a4c7208ad59", "9db06bd2f35b", "c26027c1a778", "c67831478c66",
            "e3fe2a93653a")}
    fixed = fc.merge(cfg, {"scans_per_job": 8, "baseline": {"block_size": 20}})
    for stage in ("frames", "curves", "icp"):
        assert fc.stage_hash(fixed, stage) == fc.stage_hash(cfg, stage)
    other = fc.merge(cfg, {"scans_per_job": 9})
    assert fc.stage_hash(other, "frames") != fc.stage_hash(cfg, "frames")
    registered = fc.merge(cfg, {"baseline": {"mode": "registered"}})
    assert {c.roots["icp"] for c in fc.stage_plan(registered)} == {
        "results/sweep/stages/icp-f5e519a043aa"}
    assert fc.stage_values(registered, "icp")["baseline"]["registered"]["scans_per_job"] == 50
    assert cfg["scans_per_job"] == "auto"   # the config itself is not changed


def test_training_scans_are_batched_as_the_evaluated_scans(tmp_path):
    """The fitted metric's training set: its size from its config (subjects x expressions, or
    a manifest's rows), its frames batches at the run's scans_per_job."""
    from facegeo.data.manifest import write_manifest

    default = fc.validate(_load("config.yaml"))
    train = fc.train_dataset(default)
    n = fc.dataset_scans(train)
    assert n == train["subjects"] * len(train["expressions"]) == 24
    assert fs.train_frame_batches(default, n) == math.ceil(n / fs.job_sizes(default, n)
                                                           .scans_per_job) == 3
    # a fixed scans_per_job is the training batches' size too; unknown size: one batch
    assert fs.train_frame_batches(fc.merge(default, {"scans_per_job": 5}), n) == 5
    assert fs.train_frame_batches(default, None) == 1
    assert fs.train_frame_batches(default, 0) == 1
    rows = [{"scan_id": f"s{k}", "subject": f"p{k // 2}", "expression": "neutral",
             "path": f"scans/s{k}.ply"} for k in range(7)]
    write_manifest(tmp_path / "manifest.csv", rows)
    assert fc.dataset_scans({"kind": "folder", "manifest": str(tmp_path / "manifest.csv")}) == 7
    assert fc.dataset_scans({"kind": "folder", "manifest": str(tmp_path / "none.csv")}) is None
    assert fc.dataset_scans(None) is None


def test_training_statuses_list_the_framed_scans_and_why_the_others_are_not(tmp_path):
    import pandas as pd

    for b, rows in enumerate([[("a", "ok", "", "", "d1"),
                               ("b", "rejected", "frame", "no nose tip", "d2")],
                              [("c", "ok", "", "", "d3")]]):
        pd.DataFrame(rows, columns=list(fb.STATUS_COLUMNS)).to_csv(tmp_path / f"{b}.csv",
                                                                   index=False)
    framed, skipped = fb.train_statuses([tmp_path / "0.csv", tmp_path / "1.csv"])
    assert framed == ["a", "c"] and skipped == {"b": "frame: no nose tip"}
    assert fb.train_root("results") == "results/metric/train"


def test_pairs_csv_written_up_to_the_auto_limit_or_as_configured():
    limit = fs.PAIRS_CSV_MAX_SCANS
    assert fs.writes_pairs_csv("auto", limit) and not fs.writes_pairs_csv("auto", limit + 1)
    assert fs.writes_pairs_csv("auto", None)  # a manifest not read yet: written
    assert fs.writes_pairs_csv(True, 10 * limit) and not fs.writes_pairs_csv(False, 9)
