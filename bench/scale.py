"""Wall time and peak memory of the default pipeline against the number of scans.

For each size n the default config runs on facegeo's synthetic data set with n scans, up to
``results/recognition/summary.json`` (frames: pre-processing and frame; curves, gather,
geodesic distances, ICP baseline, Karcher means, recognition; not the figures and report), in
a fresh temporary directory::

    python -m snakemake results/recognition/summary.json --snakefile <repo>/Snakefile \\
        --directory <tmp> --configfile <tmp>/config.yaml --cores 2 --quiet rules

Sizes: n = subjects x 5 expressions (neutral, smile, frown, angry, squint: the paper's six
without "scared", so that 20, 40 and 80 scans are exact: 4, 8 and 16 subjects); every other
parameter is the default config's. Measured:

- wall time of the whole Snakemake run (s);
- per stage (rule, or rule group such as all ``baseline_block`` jobs), from the
  ``benchmarks/`` TSVs Snakemake writes: the sum of ``s`` (job wall time) and of
  ``cpu_time`` over its jobs, and the largest ``max_rss`` (MB);
- peak memory: the largest ``max_rss`` of any job, and the peak RSS of any process of the run
  (Snakemake itself included) from ``wait4`` (MB);
- the growth exponent: the least-squares slope of log(time) against log(n), for the whole run
  and per stage (per-scan stages ~1; pairwise stages, the distances and the baseline, ~2).

Other work on the machine inflates wall times (job ``s`` more than ``cpu_time``); the load
average before and after each run is printed (not with ``--markdown``, whose tables go to
docs/benchmarks.md with the command, the commit and the core count).

Usage::

    python bench/scale.py                   # 20 40 80 scans (about 30 min on 2 cores)
    python bench/scale.py --sizes 20 40     # a quicker check
    python bench/scale.py --json scale.json # also write the numbers
    python bench/scale.py --markdown        # the tables of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _markdown import provenance

ROOT = Path(__file__).resolve().parents[1]
EXPRESSIONS = ["neutral", "smile", "frown", "angry", "squint"]
TARGET = "results/recognition/summary.json"

# benchmark TSV (relative to benchmarks/) -> stage: a folder is one rule's jobs
STAGE_NAMES = {"baseline": "baseline (ICP)", "distances": "distances (geodesic)",
               "means": "means (Karcher)", "karcher": "karcher_distances"}
STAGE_ORDER = ["data", "frames", "max_level", "curves", "accepted", "gather_faces",
               "distances (geodesic)", "distance_gather", "baseline (ICP)", "baseline_gather",
               "means (Karcher)", "karcher_distances", "recognition"]


def fit_exponent(sizes, values) -> float:
    """Least-squares slope of log(values) against log(sizes)."""
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(values, float))
    return float(np.polyfit(x, y, 1)[0])


def read_benchmarks(folder: Path) -> dict[str, dict[str, float]]:
    """Per stage: jobs, sum of s, sum of cpu_time, largest max_rss (MB)."""
    stages: dict[str, dict[str, float]] = {}
    for tsv in sorted(folder.rglob("*.tsv")):
        rel = tsv.relative_to(folder)
        parts = rel.parts[1:] if rel.parts[0] == "results" else rel.parts  # benchmarks/{root}/
        key = parts[0] if len(parts) > 1 else tsv.stem
        key = STAGE_NAMES.get(key, key)
        with open(tsv, newline="") as fh:
            for row in csv.DictReader(fh, delimiter="\t"):
                st = stages.setdefault(key, {"jobs": 0, "s": 0.0, "cpu": 0.0, "max_rss": 0.0})
                st["jobs"] += 1
                st["s"] += float(row["s"])
                cpu = row.get("cpu_time", "NA")
                st["cpu"] += float(cpu) if cpu not in ("", "NA", "-") else 0.0
                rss = row.get("max_rss", "NA")
                if rss not in ("", "NA", "-"):
                    st["max_rss"] = max(st["max_rss"], float(rss))
    return stages


def run_size(n: int, workdir: Path, cores: int, timeout: float) -> dict:
    subjects = n // len(EXPRESSIONS)
    workdir.mkdir(parents=True)
    config = workdir / "config.yaml"
    config.write_text("dataset:\n  kind: synthetic\n"
                      f"  subjects: {subjects}\n"
                      f"  expressions: [{', '.join(EXPRESSIONS)}]\n  seed: 0\n")
    # the target goes before the options: --quiet and --configfile take several values
    cmd = [sys.executable, "-m", "snakemake", TARGET, "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(workdir), "--configfile", str(config), "--cores", str(cores),
           "--quiet", "rules"]
    load_before = os.getloadavg()
    start = time.perf_counter()
    log = open(workdir / "snakemake.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    deadline = start + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.perf_counter() > deadline:
            proc.kill()
            pid, status, usage = os.wait4(proc.pid, 0)
            break
        time.sleep(0.2)
    wall = time.perf_counter() - start
    log.close()
    rc = os.waitstatus_to_exitcode(status)
    if rc != 0 or not (workdir / TARGET).is_file():
        tail = (workdir / "snakemake.log").read_text().splitlines()[-30:]
        raise SystemExit(f"scale: the run with {n} scans failed (exit {rc}) in {workdir}:\n"
                         + "\n".join(tail))
    stages = read_benchmarks(workdir / "benchmarks")
    summary = json.loads((workdir / TARGET).read_text())
    return {
        "n": n, "subjects": subjects, "expressions": len(EXPRESSIONS), "wall_s": wall,
        "job_s": sum(s["s"] for s in stages.values()),
        "job_cpu_s": sum(s["cpu"] for s in stages.values()),
        "peak_job_rss_mb": max(s["max_rss"] for s in stages.values()),
        "peak_job": max(stages, key=lambda k: stages[k]["max_rss"]),
        # ru_maxrss from wait4: largest RSS of Snakemake or any process it waited for (KiB)
        "peak_process_rss_mb": usage.ru_maxrss / 1024.0,
        "load_before": load_before, "load_after": os.getloadavg(),
        "stages": stages,
        "rank1": {m: v.get("rank1") for m, v in summary.items() if isinstance(v, dict)},
    }


def print_tables(results: list[dict], markdown: bool = False) -> None:
    sizes = [r["n"] for r in results]
    many = len(results) >= 2

    def exponent(values):
        if not many or any(v <= 0 for v in values):
            return "-"
        return f"{fit_exponent(sizes, values):.2f}"

    head = "| " + " | ".join(["quantity"] + [f"n = {n}" for n in sizes] + ["exponent"]) + " |"
    rule = "|" + "---|" * (len(sizes) + 2)
    if markdown:
        print("\n" + provenance())
    print("\nWhole run (default pipeline up to results/recognition/summary.json, "
          "--cores 2):\n")
    print(head)
    print(rule)
    rows = [("subjects x expressions", [f"{r['subjects']} x {r['expressions']}" for r in results], None),
            ("wall time, s", [f"{r['wall_s']:.0f}" for r in results], [r["wall_s"] for r in results]),
            ("sum of job time, s", [f"{r['job_s']:.0f}" for r in results], [r["job_s"] for r in results]),
            ("sum of job CPU time, s", [f"{r['job_cpu_s']:.0f}" for r in results],
             [r["job_cpu_s"] for r in results]),
            ("peak job max_rss, MB", [f"{r['peak_job_rss_mb']:.0f} ({r['peak_job']})" for r in results],
             [r["peak_job_rss_mb"] for r in results]),
            ("peak process RSS, MB", [f"{r['peak_process_rss_mb']:.0f}" for r in results],
             [r["peak_process_rss_mb"] for r in results]),
            ("load average before / after",
             [f"{r['load_before'][0]:.1f} / {r['load_after'][0]:.1f}" for r in results], None)]
    if markdown:
        rows = rows[:-1]
    for name, cells, values in rows:
        print("| " + " | ".join([name] + cells + [exponent(values) if values else ""]) + " |")

    names = [s for s in STAGE_ORDER if any(s in r["stages"] for r in results)]
    names += sorted({s for r in results for s in r["stages"]} - set(names))
    print("\nPer stage: sum of job wall time s (CPU time s) over its jobs; exponent of the "
          "CPU time:\n")
    print("| " + " | ".join(["stage"] + [f"n = {n}" for n in sizes] + ["exponent", "max_rss MB"]) + " |")
    print("|" + "---|" * (len(sizes) + 3))
    for name in names:
        got = [r["stages"].get(name, {"jobs": 0, "s": 0.0, "cpu": 0.0, "max_rss": 0.0}) for r in results]
        cells = [f"{g['s']:.1f} ({g['cpu']:.1f})" for g in got]
        cpu = [g["cpu"] for g in got]
        rss = max(g["max_rss"] for g in got)
        print("| " + " | ".join([name] + cells + [exponent(cpu), f"{rss:.0f}"]) + " |")
    print("\nRank-1 rates: " + "; ".join(
        f"n = {r['n']}: " + ", ".join(f"{m} {v:.3f}" for m, v in r["rank1"].items() if v is not None)
        for r in results))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 40, 80],
                        help=f"numbers of scans (multiples of {len(EXPRESSIONS)})")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=3600.0, help="per run, s")
    parser.add_argument("--keep", action="store_true", help="keep the run directories")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--markdown", action="store_true",
                        help="print the tables as markdown, after the command, the commit and the "
                        "core count")
    args = parser.parse_args(argv)
    for n in args.sizes:
        if n < 2 * len(EXPRESSIONS) or n % len(EXPRESSIONS):
            parser.error(f"--sizes: {n} is not a multiple of {len(EXPRESSIONS)} "
                         f"with at least 2 subjects")
    base = Path(tempfile.mkdtemp(prefix="facegeo-scale-"))
    results = []
    try:
        for n in args.sizes:
            print(f"n = {n}: running in {base / f'n{n}'} ...", flush=True)
            r = run_size(n, base / f"n{n}", args.cores, args.timeout)
            print(f"n = {n}: {r['wall_s']:.0f} s wall, peak job max_rss "
                  f"{r['peak_job_rss_mb']:.0f} MB ({r['peak_job']})", flush=True)
            results.append(r)
            if args.json:
                tmp = args.json.with_name(args.json.name + ".tmp")
                tmp.write_text(json.dumps(results, indent=1))
                tmp.replace(args.json)
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    print_tables(results, args.markdown)


if __name__ == "__main__":
    main()
