"""The smoke config run for real (FACEGEO_SLOW=1), and what reuses that run: its report in a
browser, the same config run twice, the registered baseline and refine mode on a copy of
its folder. The dry runs are tests/test_workflow_dryrun.py."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, SLOW, snakemake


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


@SLOW
def test_changed_max_level_regathers_the_faces_before_the_means(smoke_run, tmp_path):
    """A finished smoke folder run again with another curves.max_level: the curves rerun, and
    so does the gathered faces store (after the `accepted` checkpoint), before the means read
    it; the means and distances are of the new faces."""
    from facegeo.io.store import read_faces

    cfg = tmp_path / "max_level.yaml"
    cfg.write_text("curves:\n  max_level: 50.0\n")
    run = copy_of_run(smoke_run, tmp_path / "run")
    r = snakemake(run, "results/means/_all.zarr", "results/distances.zarr", "--cores", "2",
                  "--configfile", str(ROOT / "config" / "smoke.yaml"), str(cfg), timeout=900)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "rule curves:" in out and "rule gather_faces:" in out
    assert out.index("rule gather_faces:") < out.index("rule mean_subject:")
    faces = read_faces(run / "results" / "faces.zarr")
    assert {f.max_level for f in faces} == {50.0}
    assert {f.max_level for f in read_faces(smoke_run / "results" / "faces.zarr")} != {50.0}


@SLOW
def test_radial_curves_add_their_methods_on_the_same_scans(smoke_run, tmp_path):
    """The smoke folder run again with radial.enabled (missing curves restored by the
    training faces' PCA model) and the level curves also under the elastic metric: the
    scans' radial curves, the equal-weight, fitted and elastic-level
    matrices (symmetric, zero diagonal, the accepted scans in order), the fusions with the
    level curves and ICP, and their figures; nothing before the curves reruns."""
    import json

    from facegeo.io.store import read_matrices, read_radial_faces
    from facegeo.io.tables import read_table

    cfg = tmp_path / "radial.yaml"
    cfg.write_text("radial:\n  enabled: true\n  n_radial: 12\n  points: 30\n  restore: pca\n"
                   "distance:\n  curve_metrics: [bending, elastic]\n")
    run = copy_of_run(smoke_run, tmp_path / "run")
    r = snakemake(run, "--cores", "2", "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(cfg), timeout=900)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "rule frames:" not in out and "rule curves:" not in out
    results = run / "results"
    accepted = read_table(results / "data" / "accepted.csv", all_text=True)
    faces = read_radial_faces(results / "radial_faces.zarr")
    assert [f.attrs["scan_id"] for f in faces] == accepted["scan_id"].tolist()
    assert {f.n_curves for f in faces} == {12}
    # restored by the PCA model of the training faces' curves (each face says how many)
    assert {f.attrs["parameters"]["restore"] for f in faces} == {"pca"}
    assert all(f.attrs["n_restored"]["total"] == f.attrs["n_missing"] for f in faces)
    assert (results / "metric" / "radial_model.npz").stat().st_size > 0
    for method in ("radial", "radial_fitted", "elastic"):
        matrices, scans, attrs = read_matrices(results / f"distances_{method}.zarr")
        d = matrices["total"]
        assert scans["scan_id"].tolist() == accepted["scan_id"].tolist()
        assert np.array_equal(d, d.T) and (np.diag(d) == 0).all()
        assert (d[~np.eye(len(d), dtype=bool)] > 0).all()
        assert (results / "figures" / f"distance_matrix_{method}.png").stat().st_size > 0
    summary = json.loads((results / "recognition" / "summary.json").read_text())
    assert {"elastic", "radial", "radial_fitted", "fusion_radial", "fusion_all"} <= set(summary)
    assert summary["fusion_all"]["methods"] == ["fitted", "radial_fitted", "icp"]
    curves = summary["radial"]["curves"]
    assert curves == summary["radial_fitted"]["curves"] and curves["n_faces"] == len(faces)
    assert curves["valid"] == sum(f.n_valid for f in faces) == curves["n_curves"]
    assert curves["restored"]["pca"] == sum(curves["missing"].values())
    doc = json.loads((results / "metric" / "radial_fitted.json").read_text())
    assert len(doc["weights"]) == 12 and doc["training"]["n_subjects"] == 4
    report = (results / "report.html").read_text()
    assert "fusion_all" in report and "per-angle weights fitted on the training" in report
