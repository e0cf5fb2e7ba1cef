"""The ICP baseline at several iteration caps per stage, on the canonical meshes of one run.

Reads a finished workflow run's folder (``results/data/accepted.csv`` and
``results/canonical/<scan>.ply``: the meshes the baseline's blocks read), computes the
all-pairs baseline matrix (`facegeo.eval.icp.block_distances`, the workflow's own code) once
for each ``max_iterations`` given, and prints for each: CPU per pair; rank-1 (one neutral
gallery scan per subject), EER and VR at 0.1% FAR, as the recognition rule computes them;
and how its pair distances differ from those at the largest cap (median and largest relative
change, how many pairs came out higher and how many lower).

A stage that does not meet open3d's convergence test runs to the cap: at the 2.5 mm stage
the correspondences of a pair of different faces often cycle between a few sets, so the
distance at the cap is one phase of the cycle, and a larger cap is not a better alignment.
Lower is a tighter alignment (the distance is the symmetric mean closest-point distance
after ICP).

    python bench/icp_iterations.py RUN [--iterations 30 20 15 10] [--markdown]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from _markdown import provenance, table
from facegeo.eval import icp
from facegeo.eval.recognition import identification, verification
from facegeo.io.meshes import read_mesh
from facegeo.io.tables import read_table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the folder Snakemake ran in")
    ap.add_argument("--iterations", type=int, nargs="+", default=[30, 20, 15, 10],
                    help="max_iterations per ICP stage to compare (the largest is the reference)")
    ap.add_argument("--markdown", action="store_true",
                    help="print the table as markdown, after the command, the commit and the "
                    "core count")
    args = ap.parse_args(argv)
    results = args.run / "results"
    scans = read_table(results / "data" / "accepted.csv", all_text=True)
    ids = scans["scan_id"].tolist()
    meshes = [read_mesh(results / "canonical" / f"{s}.ply") for s in ids]
    n_pairs = len(ids) * (len(ids) - 1) // 2
    caps = sorted(set(args.iterations), reverse=True)
    matrices, cpu = {}, {}
    for cap in caps:
        params = icp.BaselineParams(max_iterations=cap)
        t0 = time.process_time()
        prepared = [icp.prepare(m, params) for m in meshes]
        matrices[cap] = icp.block_distances(prepared, prepared, params, ids, ids)
        cpu[cap] = time.process_time() - t0
    upper = np.triu_indices(len(ids), 1)
    ref = matrices[caps[0]][upper]
    rows = []
    for cap in caps:
        d = matrices[cap]
        rel = (d[upper] - ref) / ref
        ident = identification(d, scans, "neutral")
        ver = verification(d, scans, 0.001)
        rows.append([cap, f"{cpu[cap] / n_pairs * 1e3:.0f}", f"{ident['rank1']:.3f}",
                     f"{ver['eer']:.3f}", f"{ver['vr_at_far']:.3f}",
                     f"{np.median(np.abs(rel)):.1e}", f"{np.abs(rel).max():.3f}",
                     int((rel > 1e-12).sum()), int((rel < -1e-12).sum())])
    if args.markdown:
        print(provenance(argv) + "\n")
    print(f"{len(ids)} scans, {n_pairs} pairs; changes against max_iterations {caps[0]}.\n")
    headers = ["max_iterations", "CPU ms / pair", "rank-1", "EER", "VR@0.1%FAR",
               "median relative change", "largest", "pairs higher", "pairs lower"]
    print(table(headers, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
