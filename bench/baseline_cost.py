"""The rigid baseline of one finished workflow run: its mode, its rates and what its jobs cost.

Reads the run's folder (where Snakemake ran: ``results/`` and ``benchmarks/``): the baseline
store ``results/baseline.zarr`` (its options, so the mode, and its matrix), from which the
``icp`` method's rates are computed as the recognition rule does (`facegeo.eval.recognition`:
rank-1 with one neutral gallery scan per subject, EER and VR at 0.1% FAR over all pairs), the
``fusion`` rates of ``results/recognition/summary.json`` when the run got that far, and the
benchmark files of the baseline's jobs (Snakemake ``benchmark:`` TSVs: wall seconds and CPU seconds, summed
per rule):

- mode ``pairwise``: ``baseline_block`` (the ICP blocks);
- mode ``registered``: ``baseline_reference``, ``baseline_register``, ``baseline_pairs``;
- both: ``baseline_gather`` (the matrix store and CSV) and ``metric_train_icp`` (the
  baseline on the fusion's training pairs).

Snakemake samples a job's processes every few seconds, so a job of a few seconds is
undercounted; the sums are of whole jobs, start-up (imports, reading the meshes) included.
Run it after each run, before the next one in the same folder replaces what they share.

It takes a run up to ``results/baseline.zarr`` (``snakemake results/baseline.zarr ...``).

    python bench/baseline_cost.py RUN [--markdown]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from _markdown import provenance, table
from facegeo.eval.recognition import identification, verification
from facegeo.io.store import read_matrices
from facegeo.viz.report import read_benchmarks

#: Benchmark path patterns of the baseline's rules (workflow/rules/baseline.smk, metric.smk).
PATTERNS = {
    "baseline_block": "benchmarks/{ir}/baseline/{row}_{col}.tsv",
    "baseline_reference": "benchmarks/{ir}/baseline/reference.tsv",
    "baseline_register": "benchmarks/{ir}/baseline/register/{batch}.tsv",
    "baseline_pairs": "benchmarks/{ir}/baseline/pairs.tsv",
    "baseline_gather": "benchmarks/{rr}/baseline_gather.tsv",
    "metric_train_icp": "benchmarks/{rr}/metric/train_icp.tsv",
}
RULES = {"pairwise": ("baseline_block",),
         "registered": ("baseline_reference", "baseline_register", "baseline_pairs")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the folder Snakemake ran in")
    ap.add_argument("--markdown", action="store_true",
                    help="print the tables as markdown, after the command, the commit and the "
                    "core count")
    args = ap.parse_args(argv)
    results = args.run / "results"
    matrices, scans, attrs = read_matrices(results / "baseline.zarr")
    mode = attrs["parameters"].get("mode", "pairwise")
    summary_path = results / "recognition" / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    bench = read_benchmarks(args.run / "benchmarks", PATTERNS, root=args.run)
    if bench is None:
        raise SystemExit(f"{args.run / 'benchmarks'}: no benchmark files")
    if args.markdown:
        print(provenance() + "\n")
    n = len(scans)
    print(f"Baseline mode {mode}: {n} accepted scans, {n * (n - 1) // 2:,} pairs\n")
    ident = identification(matrices["total"], scans)
    ver = verification(matrices["total"], scans, 0.001)
    rows = [["icp (from baseline.zarr)", f"{ident['rank1']:.3f}", f"{ver['eer']:.4f}",
             f"{ver['vr_at_far']:.3f}"]]
    for method in ("icp", "fusion"):
        if method in summary:
            r = summary[method]
            rows.append([f"{method} (summary.json)", f"{r['rank1']:.3f}", f"{r['eer']:.4f}",
                         f"{r['vr_at_far_0.001']:.3f}"])
    print(table(["method", "rank-1", "EER", "VR at 0.1% FAR"], rows))
    print()
    rows, cpu, wall = [], 0.0, 0.0
    for rule in (*RULES[mode], "baseline_gather", "metric_train_icp"):
        jobs = bench[bench["rule"] == rule]
        if jobs.empty:
            continue
        rows.append([f"`{rule}`", len(jobs), f"{jobs['s'].sum():.1f}",
                     f"{jobs['cpu_time'].sum():.1f}"])
        if rule in RULES[mode]:
            cpu += float(jobs["cpu_time"].sum())
            wall += float(jobs["s"].sum())
    rows.append([f"the {n * (n - 1) // 2:,} test pairs ({' + '.join(RULES[mode])})", "",
                 f"{wall:.1f}", f"{cpu:.1f}"])
    print(table(["rule", "jobs", "wall s", "CPU s"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
