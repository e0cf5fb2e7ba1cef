"""Real workflow runs (FACEGEO_SLOW=1) on a tiny folder of scans: every job through the
local-cluster profile, and a run killed mid-way then resumed."""

import os
import subprocess
import sys
from pathlib import Path

from helpers import ROOT, SLOW, snakemake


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
    # every per-scan stage and both pairwise ones (each job here is a Snakemake process of
    # its own, about 10 s of CPU: the means, figures and report, jobs like any other, are the
    # smoke run's)
    r = snakemake(tmp_path, "results/distances.zarr", "results/baseline.zarr",
                  "--profile", str(profile), "--configfile", str(cfg), timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "results" / "distances.zarr").is_dir()
    assert (tmp_path / "results" / "baseline.zarr").is_dir()
    lines = (tmp_path / ".snakemake" / "local-cluster" / "submissions.tsv").read_text().splitlines()
    scripts = [line.split("\t")[2] for line in lines]
    pids = [line.split("\t")[1] for line in lines]
    # every job went through submit.sh (no local `all` with these targets), each as its own
    # process
    n_jobs = int([ln for ln in r.stderr.splitlines() if "steps (100%) done" in ln][-1].split()[2])
    assert len(scripts) == n_jobs
    assert len(set(pids)) == len(pids) and str(os.getpid()) not in pids
    assert all("snakejob." in Path(s).name for s in scripts)
    assert {Path(s).name.split(".")[1] for s in scripts} >= {
        "data", "frames", "max_level", "curves", "accepted", "distance_block", "baseline_block"}


@SLOW
def test_interrupted_run_resumes_without_redoing_finished_jobs(tmp_path):
    import signal
    import time

    from facegeo.io.store import read_face

    # the smoke config without the metric fit: the per-scan and pairwise stages are under test
    no_fit = tmp_path / "no_fit.yaml"
    no_fit.write_text("metric: {train: null}\n")
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(tmp_path), "--cores", "2",
           "--configfile", str(ROOT / "config" / "smoke.yaml"), str(no_fit)]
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
    # per-scan files they wrote (a frames batch: the pre-processed and canonical files; a
    # curves batch: the curve stores; not the files of a later stage's batch that was
    # running at the kill, which is redone)
    from facegeo.workflow.jobs import curve_path, frame_paths

    done = {}
    results = tmp_path / "results"
    for stage, outputs in (("frames", lambda scan: frame_paths(results, scan).values()),
                           ("curves", lambda scan: [curve_path(results, scan)])):
        for status in (results / "batches" / stage).glob("*.csv"):
            if status.stat().st_mtime_ns < killed - 3_000_000_000:
                done[status] = status.stat().st_mtime_ns
                for line in status.read_text().splitlines()[1:]:
                    for path in map(Path, outputs(line.split(",")[0])):
                        if path.exists():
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
