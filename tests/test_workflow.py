"""The Snakemake workflow: dry runs (fast) and, with FACEGEO_SLOW=1, real runs."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, SLOW, snakemake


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
    assert jobs["mean_subject"] == jobs["mean_loo"] == 1
    figures = {r: n for r, n in jobs.items() if r.startswith("figure_")}
    assert figures == dict.fromkeys(("figure_faces", "figure_distance_matrices",
                                     "figure_metric", "figure_means", "figure_recognition"), 1)
    # the training scans' frames in one batch, their curves in the job that stacks them
    assert jobs["metric_train_frames"] == jobs["metric_train_faces"] == 1
    assert jobs["total"] == 29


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


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """The smoke config run once by .ci/smoke (its checks included): the folder it ran in.
    Shared by the tests that need a finished smoke run."""
    out = tmp_path_factory.mktemp("smoke")
    env = dict(os.environ, PYTHON=sys.executable)
    r = subprocess.run(["bash", str(ROOT / ".ci" / "smoke"), str(out)], capture_output=True,
                       text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "smoke: OK" in r.stdout
    return out


def copy_of_run(run: Path, dest: Path, drop=()) -> Path:
    """A copy of a finished run's folder (results, logs, benchmarks and Snakemake's records,
    modification times kept), less the paths in `drop`: a second run there with another
    config redoes only the jobs that config changes."""
    import shutil

    shutil.copytree(run, dest, symlinks=True)
    for rel in drop:
        shutil.rmtree(dest / rel)
    return dest


@SLOW
def test_smoke_workflow(smoke_run):
    tmp_path = smoke_run
    # the run's report, as a reader opens it: in headless Chromium (skipped without one)
    from facegeo.viz import browser

    report = tmp_path / "results" / "report.html"
    assert report.stat().st_size < 15e6
    if browser.find_browser() is None:
        pytest.skip("smoke run OK; no Chromium-like browser on PATH to open its report")
    check = browser.check_page(report)
    out = ROOT / "results" / "browser"
    out.mkdir(parents=True, exist_ok=True)
    (out / "smoke_report.png").write_bytes(check.screenshot)
    for view, shot in check.views.items():
        (out / f"smoke_{view}.png").write_bytes(shot["png"])
    assert check.errors == [] and check.external_requests == [], check.errors
    assert sorted(check.drawn) == ["view0", "view1", "view2"] == sorted(check.views)
    for view, shot in check.views.items():
        fraction, shades = browser.drawn_fraction(shot["png"])
        assert fraction > 0.03 and shades > 40, (view, fraction, shades)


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


@SLOW
def test_same_config_twice_gives_identical_distances(smoke_run, tmp_path):
    """A second run of the smoke config, in another folder, up to its distance and baseline
    stores: the same matrices as the full smoke run's."""
    from facegeo.io.store import read_matrices

    r = snakemake(tmp_path, "results/distances.zarr", "results/baseline.zarr",
                  "--cores", "2", "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    stores = [{name: read_matrices(run / "results" / name)[0]
               for name in ("distances.zarr", "baseline.zarr")} for run in (smoke_run, tmp_path)]
    for name in stores[0]:
        for key, value in stores[0][name].items():
            assert np.array_equal(value, stores[1][name][key]), f"{name}/{key} differs"


@SLOW
def test_registered_baseline_mode_runs_as_per_scan_jobs_and_one_pairs_job(smoke_run, tmp_path):
    """The smoke run's scans and curves (a copy of its folder, without its ICP blocks) with
    the registered baseline: its jobs, its matrix, and the training statistics it feeds."""
    import json

    from facegeo.io.store import read_matrices
    from facegeo.io.tables import read_table

    cfg = tmp_path / "registered.yaml"
    cfg.write_text((ROOT / "config" / "smoke.yaml").read_text().replace(
        "baseline:\n", "baseline:\n  mode: registered\n  registered: {scans_per_job: 4}\n"))
    run = copy_of_run(smoke_run, tmp_path / "run", drop=(
        "results/baseline/blocks", "benchmarks/results/baseline"))
    r = snakemake(run, "results/recognition/summary.json", "--cores", "2",
                  "--configfile", str(cfg), timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    # the scans, frames and curves were the smoke run's
    assert "rule frames:" not in r.stdout + r.stderr and "rule curves:" not in r.stdout + r.stderr
    tmp_path = run
    bench = tmp_path / "benchmarks" / "results" / "baseline"
    # 9 scans at 4 a job: 3 registration jobs, one reference, one job for every pair, no ICP
    # blocks
    assert sorted(p.name for p in (bench / "register").iterdir()) == ["0.tsv", "1.tsv", "2.tsv"]
    assert (bench / "reference.tsv").exists() and (bench / "pairs.tsv").exists()
    assert not (tmp_path / "results" / "baseline" / "blocks").exists()
    matrices, scans, attrs = read_matrices(tmp_path / "results" / "baseline.zarr")
    d = matrices["total"]
    assert d.shape == (9, 9) and np.array_equal(d, d.T) and (np.diag(d) == 0).all()
    assert (d[~np.eye(9, dtype=bool)] > 0).all()
    assert attrs["parameters"]["mode"] == "registered"
    table = read_table(tmp_path / "results" / "baseline.csv")
    assert len(table) == 36
    summary = json.loads((tmp_path / "results" / "recognition" / "summary.json").read_text())
    assert {"icp", "fusion"} <= set(summary)
    train = json.loads((tmp_path / "results" / "metric" / "train" /
                        "icp_impostors.json").read_text())
    assert train["baseline"]["mode"] == "registered" and train["std"] > 0


def refine_config(tmp_path):
    path = tmp_path / "refine.yaml"
    path.write_text("distance:\n  mode: refine\n  refine_pairs: 7\n")
    return path


def test_dryrun_refine_mode(tmp_path):
    r = snakemake(tmp_path / "run", "-n", "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(refine_config(tmp_path)))
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    for rule in ("distance_bounds", "distance_refine_plan"):
        assert rule in out
    assert "distance_block" not in out


@SLOW
def test_refine_mode_reports_what_exact_mode_reports(smoke_run, tmp_path):
    """config/smoke.yaml in both modes (exact: the shared smoke run; refine: a copy of its
    folder run again in refine mode, which redoes the distance stages and what follows): every
    rate, rank and CMC of every method the same (fusion included), the refined pairs'
    distances the exact ones, the others below them."""
    import json

    from facegeo.io.store import read_matrices
    from facegeo.io.tables import read_table

    # the smoke run's folder copied: its scans, curves and exact matrices are the inputs
    run = copy_of_run(smoke_run, tmp_path / "refine")
    r = snakemake(run, "results/recognition/summary.json", "--cores", "2",
                  "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(refine_config(tmp_path)), timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "rule distance_bounds:" in r.stdout + r.stderr
    assert "rule frames:" not in r.stdout + r.stderr and "rule curves:" not in r.stdout + r.stderr
    runs = {"exact": smoke_run / "results", "refine": tmp_path / "refine" / "results"}
    summaries = {m: json.loads((p / "recognition" / "summary.json").read_text())
                 for m, p in runs.items()}
    for s in summaries.values():
        s.pop("provenance")
    assert summaries["exact"] == summaries["refine"]
    assert "fusion" in summaries["exact"]
    for table in ("cmc.csv", "ranks.csv"):
        assert ((runs["exact"] / "recognition" / table).read_bytes()
                == (runs["refine"] / "recognition" / table).read_bytes())
    for store in ("distances", "distances_fitted"):
        exact = read_matrices(runs["exact"] / f"{store}.zarr")[0]
        refined, scans, _ = read_matrices(runs["refine"] / f"{store}.zarr")
        record = json.loads((runs["refine"] / store / "refine" / "record.json").read_text())
        pairs = read_table(runs["refine"] / store / "refine" / "refined.csv", all_text=True)
        assert record["refined"] == len(pairs) > 0
        pos = {s: k for k, s in enumerate(scans["scan_id"])}
        i, j = pairs["scan_a"].map(pos).to_numpy(), pairs["scan_b"].map(pos).to_numpy()
        # the refined pairs hold the exact distances, to the rounding of a different batching
        # (a chunk of pairs, not a block of rows by columns: sums in another order)
        for key in ("total", "start", "velocity", "length"):
            np.testing.assert_allclose(refined[key][i, j], exact[key][i, j], rtol=1e-12, atol=0)
        np.testing.assert_array_equal(refined["levels_used"][i, j], exact["levels_used"][i, j])
        # every other pair holds its lower bound
        bound = np.ones(exact["total"].shape, dtype=bool)
        bound[i, j] = bound[j, i] = False
        assert (refined["total"][bound] <= exact["total"][bound]).all()
