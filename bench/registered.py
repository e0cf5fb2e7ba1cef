"""Cost of the registered baseline against pairwise ICP, and both extrapolated to n scans.

Input: a folder of scans in their canonical frames, one PLY each (a run's
``results/canonical``, the meshes both baselines read). On them, each timed by CPU seconds
(``time.process_time``; one open3d thread, one BLAS thread through threadpoolctl):

- **reference**: `facegeo.eval.registered.build_reference` with the default parameters (the
  mean shape of up to 200 scans, 2 refinement rounds);
- **registration**: `facegeo.eval.registered.register` of every scan to it (median and total;
  the mesh read is timed apart, as each job reads its meshes once in either mode);
- **vector distance**: `facegeo.eval.registered.pair_matrix` over every scan, and over
  `--scale` vectors drawn with replacement (seed `--seed`) from the registered scans' depth
  grids, the size the extrapolation is for: the product's cost depends only on the sizes;
- **pairwise ICP**: `facegeo.eval.icp.pair_distance` (canonical init, the workflow's
  default) on `--pairs` pairs spread over the scans, every mesh prepared once, untimed, as the
  workflow's blocks do.

Then both totals at the folder's n and at `--scale` scans: registered = reference (its cost
scaled by the number of scans it is made of, at most 200) + n registrations at the median
cost + the all-pairs product at that n (measured); pairwise = n (n - 1) / 2 pairs at the
median cost a pair. The recognition rates of both modes come from the workflow runs
(docs/results.md).

    python bench/registered.py results/canonical [--pairs 60 --scale 4000] [--markdown]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from _markdown import provenance, table
from facegeo.eval.icp import BaselineParams, pair_distance, prepare
from facegeo.eval.registered import RegisteredParams, build_reference, pair_matrix, register
from facegeo.io.meshes import read_mesh


def cpu(fn, *args, **kwargs):
    """(result, CPU seconds) of one call."""
    t = time.process_time()
    out = fn(*args, **kwargs)
    return out, time.process_time() - t


def hours(seconds: float) -> str:
    return f"{seconds / 3600:.2f} h" if seconds >= 3600 else f"{seconds:.0f} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", type=Path, help="folder of canonical-frame PLY meshes")
    ap.add_argument("--pairs", type=int, default=60, help="pairs timed with pairwise ICP")
    ap.add_argument("--scale", type=int, default=4000, help="scans to extrapolate to")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", action="store_true",
                    help="print the tables as markdown, after the command, the commit and the "
                    "core count")
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    paths = sorted(args.meshes.glob("*.ply"))
    if len(paths) < 3:
        ap.error(f"{args.meshes}: needs at least 3 .ply meshes, found {len(paths)}")
    reads, meshes = [], {}
    for p in paths:
        meshes[p.stem], dt = cpu(read_mesh, p)
        reads.append(dt)
    icp_params, params = BaselineParams(), RegisteredParams()
    with threadpool_limits(1):
        reference, t_ref = cpu(build_reference, meshes, params, icp_params)
        regs, t_reg = {}, []
        for scan, mesh in meshes.items():
            regs[scan], dt = cpu(register, mesh, reference, icp_params, params, scan)
            t_reg.append(dt)
        z = np.array([r.z for r in regs.values()])
        valid = np.array([r.valid for r in regs.values()])
        n = len(z)
        _, t_pairs = cpu(pair_matrix, z, valid, reference.z)
        pick = np.random.default_rng(args.seed).integers(0, n, args.scale)
        _, t_scale = cpu(pair_matrix, z[pick], valid[pick], reference.z)
    # pairwise ICP on pairs spread over the scans: scan k with scan k + n // 2 + j
    ids = list(meshes)
    pairs = [(k % n, (k + n // 2 + k // n) % n) for k in range(args.pairs)]
    pairs = [(i, j) for i, j in pairs if i != j]
    prepared = {s: prepare(meshes[s], icp_params) for s in {ids[k] for p in pairs for k in p}}
    t_icp = [cpu(pair_distance, prepared[ids[i]], prepared[ids[j]], icp_params)[1]
             for i, j in pairs]

    per_reg, per_icp = statistics.median(t_reg), statistics.median(t_icp)
    n_pairs, s_pairs = n * (n - 1) // 2, args.scale * (args.scale - 1) // 2
    cov = valid.mean(axis=1)
    if args.markdown:
        print(provenance() + "\n")
    print(f"{n} scans in their canonical frames ({int(statistics.median(m.n_vertices for m in meshes.values()))} "
          f"vertices, median); reference: {reference.source} of {len(reference.scans)} scans, "
          f"{reference.n_cells} cells of {reference.spacing:g} mm within {reference.radius:g} mm, "
          f"change of the mean per round {', '.join(f'{h:.3f}' for h in reference.history)} mm; "
          f"coverage of the registered scans min / median {cov.min():.3f} / "
          f"{np.median(cov):.3f}\n")
    print(table(["step", "CPU s"], [
        ["read one mesh (median; either mode)", f"{statistics.median(reads):.4f}"],
        ["reference surface (once)", f"{t_ref:.2f}"],
        ["registration of one scan (median)", f"{per_reg:.4f}"],
        [f"registration of all {n} scans", f"{sum(t_reg):.2f}"],
        [f"vector distances, all {n_pairs:,} pairs", f"{t_pairs:.3f}"],
        ["vector distance per pair", f"{t_pairs / n_pairs:.2e}"],
        [f"vector distances, all {s_pairs:,} pairs of {args.scale:,} vectors",
         f"{t_scale:.2f}"],
        [f"vector distance per pair at {args.scale:,}", f"{t_scale / s_pairs:.2e}"],
        [f"pairwise ICP per pair (median of {len(t_icp)})", f"{per_icp:.4f}"],
    ]))
    print()
    rows = []
    limit = params.reference_scans
    for size, t_all in ((n, t_pairs), (args.scale, t_scale)):
        m = size * (size - 1) // 2
        # the mean is made of at most `limit` scans: its cost grows with them up to there
        registered = t_ref * min(size, limit) / min(n, limit) + size * per_reg + t_all
        pairwise = m * per_icp
        rows.append([f"{size:,}", f"{m:,}", hours(registered), hours(pairwise),
                     f"{pairwise / registered:.0f}"])
    print(table(["scans", "pairs", "registered, CPU", "pairwise ICP, CPU", "ratio"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
