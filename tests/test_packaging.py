"""The project as others use it: the workflow from any folder, the schema as package data, the
benchmarks' markdown output. (Building and installing the wheel is .ci/package's job.)"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_workflow_plans_from_another_folder(tmp_path):
    """`--snakefile` and `--directory` are enough: run from a third folder, Snakemake plans
    the whole smoke run into --directory and writes nothing into the folder it runs in."""
    elsewhere, run = tmp_path / "elsewhere", tmp_path / "run"
    elsewhere.mkdir()
    run.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "SNAKEMAKE_PROFILE"}
    r = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--quiet", "rules",
                        "--snakefile", str(ROOT / "Snakefile"), "--directory", str(run),
                        "--configfile", str(ROOT / "config" / "smoke.yaml")],
                       cwd=elsewhere, capture_output=True, text=True, timeout=120, env=env)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    for rule in ("data", "metric_train_data", "gather_faces", "recognition", "report"):
        assert re.search(rf"\b{rule}\b", out), f"rule {rule} not planned:\n{out}"
    assert list(elsewhere.iterdir()) == []
    assert (run / ".snakemake").is_dir()


def test_config_schema_is_package_data():
    """The schema ships in the package (importlib.resources), the workflow's copy is a link to
    it, and pyproject.toml puts it into the wheel."""
    from facegeo.workflow import config

    schema = resources.files("facegeo.workflow").joinpath("config.schema.yaml")
    assert schema.is_file()
    assert Path(str(schema)).resolve() == (ROOT / "workflow" / "schemas"
                                           / "config.schema.yaml").resolve()
    assert "dataset" in config.load_schema()["properties"]
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "config.schema.yaml" in project["tool"]["setuptools"]["package-data"][
        "facegeo.workflow"]
    assert project["project"]["license"] == "MIT" and (ROOT / "LICENSE").is_file()
    assert set(project["project"]["optional-dependencies"]) >= {"test", "docs", "build"}


@pytest.mark.slow
def test_bench_markdown_names_command_commit_and_cores(tmp_path):
    """`--markdown` output (here bench/nose_tips.py on one generated scan): the provenance line,
    then a markdown table of what was measured: the synthetic scan's nose tip is found within
    5 mm of the truth."""
    from facegeo.data.synthetic import generate_synth

    generate_synth(tmp_path / "generated", 1, ["neutral"], seed=3, n_vertices=6000,
                   show_progress=False)
    env = {k: v for k, v in os.environ.items()}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "nose_tips.py"), str(tmp_path),
                        "--raw", "--markdown"], capture_output=True, text=True, timeout=300,
                       env=env, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert re.fullmatch(r"Command: `python bench/nose_tips\.py \S+ --raw --markdown`; commit "
                        r"`(?:[0-9a-f]{7,}(?: with uncommitted changes)?|unknown)`; "
                        rf"{os.cpu_count()} cores\.", lines[0]), lines[0]
    header = next(i for i, line in enumerate(lines) if line.startswith("| scans |"))
    assert lines[header + 1].startswith("|---")
    cells = [c.strip() for c in lines[header + 2].strip("|").split("|")]
    assert cells[:4] == ["1", "1", "0", "0"], lines[header + 2]   # scans, within 5 mm, ...


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "bench").glob("*.py")
                                          if not p.name.startswith("_")))
def test_every_bench_script_has_markdown(script):
    """Every bench prints its tables as markdown under the provenance line (the command, the
    commit, the cores: `_markdown.provenance`, of sys.argv or of the arguments it was given)."""
    text = (ROOT / "bench" / script).read_text()
    # the flag itself, or the scale benches' shared arguments (`_markdown.sizes_parser`)
    assert '"--markdown"' in text or "sizes_parser(__doc__" in text, script
    assert '"--markdown"' in (ROOT / "bench" / "_markdown.py").read_text()
    assert re.search(r"\bprovenance\((argv)?\)", text), script
