"""Hostile sweep values: whatever a swept value holds (``..``, ``/``, a NUL, case twins), the
workflow plans and writes nothing outside its results/, logs/ and benchmarks/ folders."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SLOW = pytest.mark.skipif(not os.environ.get("FACEGEO_SLOW"),
                          reason="slow: set FACEGEO_SLOW=1")

#: Values that would climb out of results/ (or name odd folders) if put in a path as they are.
HOSTILE = ["../../../../escaped", "../../../../../../../../escaped-too", "/etc/abs", "..",
           ".", "a/b\\c", "N\x00L", "Neutral", "neutral", ".hidden", "-rf", "x" * 90]
#: Where the run's files may go (besides Snakemake's own .snakemake/).
RUN_FOLDERS = ("results", "logs", "benchmarks")


def _snakemake(workdir: Path, *args, timeout=300):
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(workdir), *args]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=workdir,
                          env=env)


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _yaml_list(values) -> str:
    import json

    return "[" + ", ".join(json.dumps(v) for v in values) + "]"


def _planned(text: str) -> list[str]:
    """Every output, log and benchmark path of a dry run's job list."""
    paths = []
    for line in text.splitlines():
        key, _, rest = line.strip().partition(": ")
        if key in ("output", "log", "benchmark"):
            paths += [p.strip() for p in rest.split(", ") if p.strip()]
    return paths


def _inside(work: Path, path: str) -> bool:
    full = Path(os.path.normpath(work / path))
    return any(full.is_relative_to(work / folder) for folder in RUN_FOLDERS)


def test_a_sweep_of_hostile_values_plans_every_file_below_the_run_folders(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    cfg = work / "hostile.yaml"
    cfg.write_text("dataset: {subjects: 3, expressions: [neutral, smile], n_vertices: 2000}\n"
                   "metric: {train: null}\n"
                   "sweep: {parameters: {recognition: {gallery_expression: "
                   + _yaml_list(HOSTILE) + "}}}\n")
    before = _tree(tmp_path)
    r = _snakemake(work, "-n", "--configfile", str(cfg))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    planned = _planned(r.stdout + r.stderr)
    assert len(planned) > 100
    outside = [p for p in planned if not _inside(work, p)]
    assert not outside, outside[:10]
    # one folder per value, distinct also where a file system ignores case
    runs = {p.split("/")[2] for p in planned if p.startswith("results/sweep/recognition__")}
    assert len(runs) == len(HOSTILE) and len({r.lower() for r in runs}) == len(HOSTILE)
    assert all("\0" not in r and ".." not in r for r in runs)
    # the dry run itself wrote nothing but Snakemake's own records
    new = {p for p in _tree(tmp_path) - before if not p.startswith("work/.snakemake")}
    assert new == set(), sorted(new)[:10]


@SLOW
def test_a_run_over_hostile_labels_writes_only_below_the_run_folders(tmp_path):
    """A full run (a folder data set whose expression labels are hostile, swept as the
    gallery expression): every file it writes lies below results/, logs/ or benchmarks/."""
    from facegeo.data.manifest import write_manifest
    from facegeo.data.synthetic import generate_synth

    work = tmp_path / "work"
    data = tmp_path / "data"
    rows = generate_synth(data, 3, ("neutral", "smile"), seed=5, n_vertices=3000,
                          show_progress=False)
    labels = {"neutral": "../../../../escaped", "smile": "a/b\\c"}
    write_manifest(data / "manifest.csv", [
        {**{k: r[k] for k in ("scan_id", "subject", "path")},
         "expression": labels[r["expression"]]} for r in rows])
    work.mkdir()
    cfg = work / "hostile.yaml"
    cfg.write_text(f"dataset: {{kind: folder, manifest: {data / 'manifest.csv'}}}\n"
                   "curves: {levels: 4, points: 24, max_level: 60.0}\n"
                   "geodesic: {T: 6, max_iter: 20}\n"
                   "baseline: {max_points: 300, block_size: 8}\n"
                   "figures: {path_steps: 2}\nmetric: {train: null}\n"
                   "sweep: {parameters: {recognition: {gallery_expression: "
                   + _yaml_list(list(labels.values())) + "}}}\n")
    before = _tree(tmp_path)
    r = _snakemake(work, "--cores", "2", "--configfile", str(cfg), timeout=1800)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-5000:]
    new = sorted(p for p in _tree(tmp_path) - before if not p.startswith("work/.snakemake"))
    assert new and all(p.split("/")[1] in RUN_FOLDERS for p in new), \
        [p for p in new if p.split("/")[1] not in RUN_FOLDERS][:10]
    assert not (tmp_path / "escaped").exists()
    table = (work / "results" / "sweep" / "table.csv").read_text()
    assert "../../../../escaped" in table and "a/b\\c" in table  # the readable values


@pytest.mark.parametrize("override, key", [
    ("recognition: {far_target: .nan}", "recognition.far_target"),
    ("distance: {weights: {velocity: .inf}}", "distance.weights.velocity"),
    ("curves: {levels: 1000000000}", "curves.levels"),
])
def test_values_no_bound_stopped_stop_the_run_before_anything_runs(tmp_path, override, key):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(override + "\n")
    r = _snakemake(tmp_path, "-n", "--configfile", str(cfg))
    assert r.returncode != 0
    out = r.stdout + r.stderr
    # named by facegeo's check (section.key) or by Snakemake's schema validation
    assert key in out or "".join(f"['{k}']" for k in key.split(".")) in out, out[-2000:]
    assert not (tmp_path / "results").exists()
