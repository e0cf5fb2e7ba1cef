"""The Snakemake workflow: dry runs (fast) and, with FACEGEO_SLOW=1, real runs."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SLOW = pytest.mark.skipif(not os.environ.get("FACEGEO_SLOW"),
                          reason="slow: set FACEGEO_SLOW=1 (the smoke run is also .ci/smoke)")


def snakemake(workdir, *args, timeout=120):
    Path(workdir).mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(workdir), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=workdir)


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
    assert jobs["total"] == 28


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


def tiny_folder_dataset(tmp_path):
    """Two subjects x two expressions of small synthetic scans, as a user's folder + manifest."""
    from facegeo.data.synthetic import generate_synth

    generate_synth(tmp_path / "data", 2, ("neutral", "smile"), seed=5, n_vertices=4000,
                   show_progress=False)
    cfg = tmp_path / "my.yaml"
    cfg.write_text(f"dataset: {{kind: folder, manifest: {tmp_path / 'data' / 'manifest.csv'}}}\n"
                   "curves: {levels: 5, points: 30}\n"
                   "baseline: {max_points: 500}\n"
                   # the profile is under test, not the metric fit: no training set
                   "metric: {train: null}\n")
    return cfg


@SLOW
def test_local_cluster_profile_runs_every_job_from_its_own_script(tmp_path):
    cfg = tiny_folder_dataset(tmp_path)
    profile = ROOT / "workflow" / "profiles" / "local-cluster"
    # the kernels and everything up to the recognition summary (every per-scan, pairwise and
    # means stage); the figures and the report, jobs like any other, are the smoke run's
    r = snakemake(tmp_path, "results/kernels.json", "results/recognition/summary.json",
                  "--profile", str(profile), "--configfile", str(cfg), timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "results" / "recognition" / "summary.json").is_file()
    lines = (tmp_path / ".snakemake" / "local-cluster" / "submissions.tsv").read_text().splitlines()
    scripts = [line.split("\t")[2] for line in lines]
    pids = [line.split("\t")[1] for line in lines]
    # every job went through submit.sh (no local `all` with these targets), each as its own
    # process
    n_jobs = int([ln for ln in r.stderr.splitlines() if "steps (100%) done" in ln][-1].split()[2])
    assert len(scripts) == n_jobs
    assert len(set(pids)) == len(pids) and str(os.getpid()) not in pids
    assert all("snakejob." in Path(s).name for s in scripts)
    assert {Path(s).name.split(".")[1] for s in scripts} >= {"data", "frames", "curves", "baseline_block",
                                                              "mean_subject", "recognition"}


@SLOW
def test_interrupted_run_resumes_without_redoing_finished_jobs(tmp_path):
    import signal
    import time

    from facegeo.io.store import read_face

    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(tmp_path), "--cores", "2",
           "--configfile", str(ROOT / "config" / "smoke.yaml")]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    batches = tmp_path / "results" / "batches" / "frames"
    deadline = time.time() + 600
    while time.time() < deadline and not list(batches.glob("*.csv")):
        time.sleep(0.5)
    # Snakemake touches a job's outputs after it ends (seconds later on a loaded machine)
    time.sleep(8)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole process group, mid-way, no clean-up
    killed = time.time_ns()
    proc.wait()
    # batches certainly finished (and recorded by Snakemake) well before the kill, with the
    # per-scan files they wrote
    done = {}
    for status in batches.glob("*.csv"):
        if status.stat().st_mtime_ns < killed - 3_000_000_000:
            done[status] = status.stat().st_mtime_ns
            for line in status.read_text().splitlines()[1:]:
                scan = line.split(",")[0]
                for path in (tmp_path / "results").glob(f"*/{scan}.*"):
                    done[path] = path.stat().st_mtime_ns
    assert done, "nothing finished before the kill"
    assert not (tmp_path / "results" / "report.html").exists()
    # a SIGKILL leaves Snakemake's lock behind; --unlock removes it, then the run resumes
    # (--rerun-incomplete: a job running at the kill left its outputs marked incomplete, and
    # Snakemake stops on them without the flag; README, "After a crash")
    r = subprocess.run(cmd + ["--unlock"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    # resumed up to the distance and baseline stores (every per-scan stage and the pairwise
    # ones), not the means, figures and report, which the smoke run covers
    r = subprocess.run(cmd + ["--rerun-incomplete", "results/distances.zarr",
                              "results/baseline.zarr"], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    for path, mtime in done.items():
        assert path.stat().st_mtime_ns == mtime, f"{path.name} was redone"
    assert (tmp_path / "results" / "distances.zarr").is_dir()
    assert (tmp_path / "results" / "baseline.zarr").is_dir()
    for store in (tmp_path / "results" / "curves").glob("*.zarr"):
        assert read_face(store).velocity.ndim == 3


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
def test_registered_baseline_mode_runs_as_per_scan_jobs_and_one_pairs_job(tmp_path):
    import json

    from facegeo.io.store import read_matrices
    from facegeo.io.tables import read_table

    cfg = tmp_path / "registered.yaml"
    cfg.write_text((ROOT / "config" / "smoke.yaml").read_text().replace(
        "baseline:\n", "baseline:\n  mode: registered\n  registered: {scans_per_job: 4}\n"))
    r = snakemake(tmp_path, "results/recognition/summary.json", "--cores", "2",
                  "--configfile", str(cfg), timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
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
    """config/smoke.yaml in both modes (exact: the shared smoke run): every rate, rank and CMC
    of every method the same (fusion included), the refined pairs' distances the exact ones,
    the others below them."""
    import json

    from facegeo.io.store import read_matrices
    from facegeo.io.tables import read_table

    r = snakemake(tmp_path / "refine", "results/recognition/summary.json", "--cores", "2",
                  "--configfile", str(ROOT / "config" / "smoke.yaml"),
                  str(refine_config(tmp_path)), timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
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


def mixed_folder_dataset(root):
    """Good scans of two subjects and the one scan of a third, whose id sorts first (the
    figures must pick their scans from a subject with pairs), then one of each kind of
    problem: a truncated file, an all-NaN file, a flat sheet, a scan whose holes touch the rim
    (repairable), a scan in metres (units auto, repairable) and a scan cut 20 mm below the
    nose tip, above the mouth (too few levels)."""
    from facegeo.data.manifest import write_manifest
    from facegeo.io.meshes import write_mesh
    from facegeo.mesh.base import Mesh
    from facegeo.data.scanner import ScannerSettings
    from facegeo.data.synthetic import generate_synth, synth_scan
    from helpers import grid_mesh

    data = root / "data"
    rows = generate_synth(data, 2, ("neutral", "smile"), seed=5, n_vertices=4000,
                          show_progress=False)
    scans = data / "scans"
    good = scans / f"{rows[0]['scan_id']}.ply"
    blob = good.read_bytes()
    (scans / "truncated.ply").write_bytes(blob[: len(blob) // 2])
    n_vert = 12
    (scans / "allnan.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\nnan nan nan\nnan nan nan\nnan nan nan\n3 0 1 2\n")
    t = np.linspace(0.0, 180.0, n_vert + 1)
    write_mesh(scans / "flat.ply", Mesh(*grid_mesh(t, t)))
    pinched = synth_scan(5, 1, "frown", n_vertices=4000, scanner=ScannerSettings(
        holes=2, rim_touching=1.0, fragments=0), name="pinched")[0].mesh
    write_mesh(scans / "pinched.ply", pinched)
    metres = synth_scan(5, 2, "frown", n_vertices=4000, name="metres")[0].mesh
    write_mesh(scans / "metres.ply", Mesh(metres.vertices / 1000.0, metres.triangles))
    frontal = synth_scan(5, 1, "angry", n_vertices=4000, scanner=ScannerSettings.none())[0]
    cut, tip_y = frontal.mesh, frontal.nose_tip[1]  # generator frame: +y up
    keep = (cut.vertices[cut.triangles][:, :, 1] > tip_y - 20.0).all(axis=1)  # above the mouth
    write_mesh(scans / "cut.ply", Mesh(cut.vertices, cut.triangles[keep]))
    write_mesh(scans / "a_lone.ply", synth_scan(5, 3, "neutral", n_vertices=4000)[0].mesh)
    extra = [("truncated", "s1", "frown", ""), ("allnan", "s2", "angry", ""),
             ("flat", "s2", "squint", ""), ("pinched", "s1", "frown2", ""),
             ("metres", "s2", "frown", "auto"), ("cut", "s1", "angry", "")]
    subject_of = {r["scan_id"]: r["subject"] for r in rows}
    s1, s2 = sorted(set(subject_of.values()))
    table = [{**{k: r[k] for k in ("scan_id", "subject", "expression", "path")}, "units": ""}
             for r in rows]
    table += [{"scan_id": sid, "subject": {"s1": s1, "s2": s2}[subj], "expression": expr,
               "path": f"scans/{sid}.ply", "units": units} for sid, subj, expr, units in extra]
    table.append({"scan_id": "a_lone", "subject": "lone", "expression": "neutral",
                  "path": "scans/a_lone.ply", "units": ""})
    write_manifest(data / "manifest.csv", table)
    return data / "manifest.csv", [r["scan_id"] for r in rows] + ["a_lone"]


@SLOW
def test_mixed_folder_runs_to_the_end_and_lists_what_it_could_not_use(tmp_path):
    import json

    import pandas as pd

    from facegeo.workflow.rejection import read_rejection
    from facegeo.io.store import read_face, read_faces

    manifest, good = mixed_folder_dataset(tmp_path)
    cfg = tmp_path / "my.yaml"
    cfg.write_text(f"dataset: {{kind: folder, manifest: {manifest}}}\n"
                   "curves: {levels: 5, points: 30, max_level: 80.0}\n"
                   "geodesic: {T: 8, max_iter: 40}\n"
                   "baseline: {max_points: 500}\n"
                   "figures: {path_steps: 3}\n")
    r = snakemake(tmp_path, "--cores", "2", "--configfile", str(cfg), timeout=1200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-5000:]
    res = tmp_path / "results"
    rejected = pd.read_csv(res / "rejected.csv", keep_default_na=False)
    assert list(rejected.columns) == ["scan_id", "step", "reason"]
    steps = dict(zip(rejected["scan_id"], rejected["step"]))
    assert steps == {"truncated": "read", "allnan": "read", "flat": "frame", "cut": "curves"}
    reasons = dict(zip(rejected["scan_id"], rejected["reason"]))
    assert "truncated" in reasons["truncated"] and "non-finite" in reasons["allnan"]
    assert "fewer than min_levels" in reasons["cut"]
    assert all("\n" not in x for x in rejected["reason"])
    accepted = pd.read_csv(res / "data" / "accepted.csv", keep_default_na=False)
    assert sorted(accepted["scan_id"]) == sorted(good + ["pinched", "metres"])
    levels = pd.read_csv(res / "levels.csv", keep_default_na=False).set_index("scan_id")
    assert sorted(levels.index) == sorted(accepted["scan_id"])
    # the repairable scans keep every level: the pinched holes were filled, metres converted
    assert (levels["valid_levels"] == 5).all()
    assert read_face(res / "curves" / "metres.zarr").attrs["units"]["factor"] == 1000.0
    pre = json.loads((res / "preprocessed" / "pinched.json").read_text())
    assert pre["pinched_vertices"] >= 1 and pre["boundary_loops"] == 1
    # rejected scans: markers all the way (no half-written outputs), none in the data set
    for sid in steps:
        assert read_rejection(res / "curves" / f"{sid}.zarr")["step"] == steps[sid]
        assert read_rejection(res / "preprocessed" / f"{sid}.ply") is not None or \
            steps[sid] in ("frame", "curves")
    assert not list(res.rglob("*.tmp"))
    faces = read_faces(res / "faces.zarr")
    assert sorted(f.attrs["scan_id"] for f in faces) == sorted(accepted["scan_id"])
    summary = json.loads((res / "recognition" / "summary.json").read_text())
    n_all = len(good) + 6
    methods = {k: v for k, v in summary.items() if isinstance(v, dict) and "rank1" in v}
    assert {"icp", "karcher"} <= set(methods) and len(methods) >= 3
    for metrics in methods.values():
        assert metrics["failure_to_acquire"] == pytest.approx(4 / n_all)
        assert metrics["n_rejected"] == 4 and metrics["n_scans_total"] == n_all
        assert metrics["rank1_rejected_as_misses"] <= metrics["rank1"]
    assert (res / "report.html").is_file()
    # the figures start at a scan of a subject with pairs, not at the lone scan sorting first
    log = (tmp_path / "logs" / "results" / "figures" / "faces.log").read_text()
    drawn = dict(line.split(": ", 1) for line in log.splitlines()
                 if line.startswith(("same person: ", "different people: ")))
    starts = {drawn[k].split(" -> ")[0] for k in ("same person", "different people")}
    assert len(starts) == 1 and starts <= set(good) - {"a_lone"}
