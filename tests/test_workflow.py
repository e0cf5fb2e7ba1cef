"""The Snakemake workflow: dry runs (fast) and, with FACEGEO_SLOW=1, real runs."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SLOW = pytest.mark.skipif(not os.environ.get("FACEGEO_SLOW"),
                          reason="slow: set FACEGEO_SLOW=1 (the smoke run is also .ci/smoke)")


def snakemake(workdir, *args, timeout=120):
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


@SLOW
def test_smoke_workflow(tmp_path):
    env = dict(os.environ, PYTHON=sys.executable)
    r = subprocess.run(["bash", str(ROOT / ".ci" / "smoke"), str(tmp_path)], capture_output=True,
                       text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "smoke: OK" in r.stdout
