"""The size of the workflow's DAG and the time Snakemake takes to build it, against the number
of scans.

For each size n, a dry run of the whole workflow (``rule all``) in a fresh temporary
directory::

    python -m snakemake -n --snakefile <repo>/Snakefile --directory <tmp> \\
        --configfile <tmp>/config.yaml --quiet rules

on the default config with ``dataset: {kind: synthetic, subjects: S, expressions: [the six
of config/config.yaml]}`` (n = 6 S: 498, 1,002 and 4,002 scans for 500, 1,000 and 4,000),
or on a given config file (``--config config/smoke.yaml``). The two checkpoints a fresh run
waits for (``data``: the scan table; ``accepted``: the accepted scans) are written
beforehand as the workflow writes them (every scan accepted; the scan files empty: a dry run
reads none), so that Snakemake builds the DAG of every job, as it does once they have run.
Measured: the jobs by rule and in all, the dry run's wall time and the CPU time (user +
system) of the Snakemake process.

Usage::

    python bench/dag_size.py                           # 500 1000 4000 scans
    python bench/dag_size.py --scans 4000 --config config/smoke.yaml
    python bench/dag_size.py --markdown                # the table of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _markdown import provenance, table

REPO = Path(__file__).resolve().parents[1]
#: The expressions of the generated sizes (config/config.yaml's six).
EXPRESSIONS = ["neutral", "smile", "frown", "angry", "squint", "scared"]


def fake_checkpoints(workdir: Path, dataset: dict) -> int:
    """Write the outputs of the ``data`` and ``accepted`` checkpoints of a plain run of the
    synthetic `dataset` below ``workdir/results``, every scan accepted, and the per-scan
    files that jobs after the checkpoints name as inputs (empty); return n."""
    from facegeo.data.synthetic import subject_ids

    data = workdir / "results" / "data"
    scans = data / "generated" / "scans"
    scans.mkdir(parents=True)
    rows = []
    for sid in subject_ids(dataset["subjects"]):
        for e in dataset["expressions"]:
            path = scans / f"{sid}_{e}.ply"
            path.touch()
            # the per-scan files that figure and report jobs name as plain inputs (they
            # exist once the accepted checkpoint has run)
            for part in ("preprocessed/{}.ply", "canonical/{}.ply", "canonical/{}.npz",
                         "curves/{}.zarr"):
                scan_file = workdir / "results" / part.format(f"{sid}_{e}")
                scan_file.parent.mkdir(parents=True, exist_ok=True)
                scan_file.touch()
            rows.append({"scan_id": f"{sid}_{e}", "subject": sid, "expression": e,
                         "path": str(path)})
    for name in ("scans.csv", "accepted.csv"):
        with open(data / name, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    (workdir / "results" / "rejected.csv").write_text("scan_id,step,reason\n")
    (workdir / "results" / "levels.csv").write_text(
        "scan_id,n_levels,valid_levels,max_level_mm,valid_up_to_mm,missing_reason\n")
    return len(rows)


def job_counts(text: str) -> dict[str, int]:
    """The ``Job stats`` table of Snakemake's dry-run output: rule -> jobs (``total`` too)."""
    out: dict[str, int] = {}
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Job stats:")
    except StopIteration:
        raise RuntimeError("no job stats in the dry run's output:\n" + text[-3000:]) from None
    for line in lines[start + 3:]:
        match = re.fullmatch(r"\s*(\S+)\s+(\d+)\s*", line)
        if not match:
            break
        out[match.group(1)] = int(match.group(2))
    return out


def dry_run(n: int | None, config: Path | None, workdir: Path) -> dict:
    """One dry run: n scans of the default config (or `config`'s data set)."""
    cfg = yaml.safe_load(config.read_text()) if config is not None else {}
    default = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    dataset = {**default["dataset"], **(cfg.get("dataset") or {})}
    if n is not None:
        dataset.update(subjects=max(2, round(n / len(EXPRESSIONS))), expressions=EXPRESSIONS)
    if dataset["kind"] != "synthetic":
        raise SystemExit("dag_size: only synthetic data sets are written beforehand")
    cfg["dataset"] = dataset
    (workdir / "config.yaml").write_text(yaml.safe_dump(cfg))
    scans = fake_checkpoints(workdir, dataset)
    cmd = [sys.executable, "-m", "snakemake", "-n", "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(workdir), "--configfile", str(workdir / "config.yaml"),
           "--quiet", "rules"]
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"dry run of {scans} scans failed:\n{proc.stdout[-2000:]}"
                           f"{proc.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    counts = job_counts(proc.stdout + proc.stderr)
    return {"scans": scans, "jobs": counts, "wall_s": wall, "cpu_s": cpu}


def print_table(results: list[dict], markdown: bool) -> None:
    rules = sorted({r for res in results for r in res["jobs"] if r != "total"},
                   key=lambda r: (-max(res["jobs"].get(r, 0) for res in results), r))
    header = ["n scans", "total jobs", "dry run (s)", "Snakemake CPU (s)", "jobs by rule"]
    rows = []
    for res in results:
        by_rule = ", ".join(f"{r} {res['jobs'][r]}" for r in rules
                            if res["jobs"].get(r, 0) > 1)
        rows.append([f"{res['scans']:,}", f"{res['jobs']['total']:,}",
                     f"{res['wall_s']:.1f}", f"{res['cpu_s']:.1f}",
                     by_rule + "; every other rule 1"])
    if markdown:
        print(provenance())
        print()
    print(table(header, rows, "lrrrl"))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, nargs="*", default=None,
                        help="sizes of the generated data sets (default 500 1000 4000; none "
                             "with --config: its own data set)")
    parser.add_argument("--config", type=Path, default=None,
                        help="a config file merged over config/config.yaml (default: none)")
    parser.add_argument("--markdown", action="store_true",
                        help="print the table as markdown, after the command and the commit")
    args = parser.parse_args(argv)
    sizes = args.scans if args.scans is not None else ([] if args.config else [500, 1000, 4000])
    results = []
    for n in sizes or [None]:
        with tempfile.TemporaryDirectory(prefix="facegeo-dag-") as tmp:
            results.append(dry_run(n, args.config, Path(tmp)))
        print(f"{results[-1]['scans']} scans: {results[-1]['jobs']['total']} jobs, "
              f"{results[-1]['wall_s']:.1f} s", file=sys.stderr)
    print_table(results, args.markdown)


if __name__ == "__main__":
    main()
