"""The Snakemake workflow planned (dry runs): the default, smoke, range, sweep and slurm
configs, a folder data set, refine mode, and bad configs stopped at once naming the key."""

import pytest

from helpers import ROOT, snakemake


def refine_config(tmp_path):
    path = tmp_path / "refine.yaml"
    path.write_text("distance:\n  mode: refine\n  refine_pairs: 7\n")
    return path


def test_dryrun_default_config(tmp_path):
    r = snakemake(tmp_path, "-n", "--quiet", "rules")
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    for rule in ("data", "recognition", "report"):
        assert rule in out


def test_dryrun_smoke_config(tmp_path):
    r = snakemake(tmp_path, "-n", "--configfile", str(ROOT / "config" / "smoke.yaml"))
    assert r.returncode == 0, r.stdout + r.stderr


def test_dryrun_range_config(tmp_path):
    """config/range.yaml (range scans of the morphable model, the metric trained on range
    scans of other identities) plans its run; the model is only named, so a placeholder at
    its relative path serves."""
    model = tmp_path / "shared" / "data" / "ict-facekit" / "ict_face_region.npz"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"placeholder")
    work = tmp_path / "work"
    r = snakemake(work, "-n", "--configfile", str(ROOT / "config" / "range.yaml"))
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    for rule in ("data", "metric_train_data", "metric_fit", "report"):
        assert rule in out


def test_smoke_dag_runs_each_mean_stage_and_the_figures_in_few_jobs(tmp_path, monkeypatch):
    """The whole DAG of the smoke config (bench/dag_size.py: the checkpoints written
    beforehand): the Karcher means of its 3 subjects in one job per stage, the figures in
    five jobs (faces; distance matrices; fitted metric; means; recognition)."""
    import importlib.util

    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    spec = importlib.util.spec_from_file_location("dag_size", ROOT / "bench" / "dag_size.py")
    dag = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(dag)
    jobs = dag.dry_run(None, ROOT / "config" / "smoke.yaml", tmp_path)["jobs"]
    assert jobs["mean_subject"] == jobs["mean_loo"] == jobs["karcher_batch"] == 1
    figures = {r: n for r, n in jobs.items() if r.startswith("figure_")}
    assert figures == dict.fromkeys(("figure_faces", "figure_distance_matrices",
                                     "figure_metric", "figure_means", "figure_recognition"), 1)
    # the training scans' frames in one batch, their curves in the job that stacks them
    assert jobs["metric_train_frames"] == jobs["metric_train_faces"] == 1
    assert jobs["total"] == 30


@pytest.mark.parametrize("override, key", [
    ("dataset: {kind: scanner}", "kind"),
    ("curves: {levels: 0}", "levels"),
    ("curves: {lvels: 5}", "lvels"),
    ("dataset: {kind: folder}", "manifest"),
])
def test_bad_config_stops_at_once_naming_the_key(tmp_path, override, key):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(override + "\n")
    r = snakemake(tmp_path, "-n", "--configfile", str(cfg))
    assert r.returncode != 0
    err = r.stdout + r.stderr
    assert "Error validating config" in err
    assert key in err


def test_folder_dataset_dryrun(tmp_path):
    data = tmp_path / "data"
    (data / "scans").mkdir(parents=True)
    (data / "scans" / "a.ply").write_text("placeholder")
    (data / "manifest.csv").write_text(
        "scan_id,subject,expression,path\na,s1,neutral,scans/a.ply\n")
    cfg = tmp_path / "my.yaml"
    cfg.write_text(f"dataset: {{kind: folder, manifest: {data / 'manifest.csv'}}}\n")
    r = snakemake(tmp_path, "-n", "--configfile", str(cfg))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "checkpoint" in (r.stdout + r.stderr)
    # a manifest that does not exist stops the run before anything runs
    cfg.write_text(f"dataset: {{kind: folder, manifest: {data / 'missing.csv'}}}\n")
    r = snakemake(tmp_path, "-n", "--configfile", str(cfg))
    assert r.returncode != 0 and "missing.csv" in r.stdout + r.stderr


def test_slurm_profile_dryrun(tmp_path):
    r = snakemake(tmp_path, "-n", "--profile", str(ROOT / "workflow" / "profiles" / "slurm"))
    assert r.returncode == 0, r.stdout + r.stderr


def test_sweep_dryrun_and_invalid_combination(tmp_path):
    r = snakemake(tmp_path, "-n", "--configfile", str(ROOT / "config" / "sweep.yaml"))
    assert r.returncode == 0, r.stdout + r.stderr
    counts = {ln.split()[0]: ln.split()[1] for ln in r.stdout.splitlines() if len(ln.split()) == 2}
    # one DAG: the data (and the frames and ICP after it) once, the curves once per
    # (levels, points), the rest once per combination of 3 levels x 2 points x 2 weights
    assert (counts.get("data"), counts.get("accepted"), counts.get("recognition")) == \
        ("1", "6", "12")
    cfg = tmp_path / "bad_sweep.yaml"
    cfg.write_text("sweep:\n  parameters:\n    curves:\n      levels: [5, 0]\n")
    r = snakemake(tmp_path, "-n", "--configfile", str(cfg))
    assert r.returncode != 0
    assert "invalid config at curves.levels: 0 is less than the minimum" in r.stdout + r.stderr


def test_dryrun_refine_mode(tmp_path):
    r = snakemake(tmp_path / "run", "-n", "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(refine_config(tmp_path)))
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    for rule in ("distance_bounds", "distance_refine_plan"):
        assert rule in out
    assert "distance_block" not in out


@pytest.mark.parametrize("setting, written", [("auto", True), ("false", False)])
def test_pairs_csv_tables_planned_only_where_written(tmp_path, setting, written):
    """``pairs_csv``: the gather jobs list the every-pair CSV tables as outputs (auto: a
    small data set), or only the matrix stores (false)."""
    cfg = tmp_path / "pairs.yaml"
    cfg.write_text(f"pairs_csv: {setting}\n")
    r = snakemake(tmp_path / "run", "-n", "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(cfg))
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    assert "results/distances.zarr" in out and "results/baseline.zarr" in out
    for table in ("results/distances.csv", "results/distances_fitted.csv",
                  "results/baseline.csv"):
        assert (table in out) == written, table
