"""All-pairs face distances at scale: lower bounds for every pair, exact distances only where
recognition decides (``distance.mode: refine``; facegeo.geometry.bounds, facegeo.eval.refine).

Faces are made cheaply at the curves level: a few synthetic scans (facegeo.data.synthetic)
through the whole pipeline (K = 20 levels, N = 100 samples, L = 80 mm: the default config's
curves), then for each subject a copy of one of them moved by a smooth perturbation (the
subject), and for each of its scans a smaller one (the expression); a perturbation moves every
velocity sample along a field smooth in ``s`` and ``lambda`` and projects the curve back onto C,
moves the start points smoothly and scales the lengths smoothly. Five scans per subject, the
first called neutral (the gallery).

Metric (``--metric``): ``scaled`` (default), every weight 1 and each part divided by its root
mean square over random pairs, so that the three parts weigh alike, as a fitted metric's
scales make them (under the paper's equal weights the start points and lengths, in mm,
dominate the velocity part, in radians, and the bound is nearly the distance); or ``paper``.

For each size n (default 500, 1000, 2000, 4000 faces) it measures:

- the bound stage, both bounds: CPU and wall time, and peak memory (the largest traced numpy
  allocation, ``tracemalloc``), of the chord bound (matrix products) and of the angle bound
  (compiled loop) for all ``n (n - 1) / 2`` pairs;
- the refinement's pairs: with ``--refine-up-to`` or fewer faces, the refinement is run with
  the exact distances (facegeo.geometry.face_space.pair_distances) and its pairs are counted
  and timed; above it, the workflow's plan (the refinement with the exact distance guessed as
  ``bound * 1.01``, facegeo.workflow.refinement.plan_pairs) is counted instead, and the
  refinement's time is extrapolated from the exact distances' CPU time per pair measured on a
  sample of the planned pairs (``--sample`` pairs; marked "extrapolated");
- the growth exponent (least-squares slope of log time against log n);
- the exact matrix of the first ``--exact`` faces (one of the sizes' face sets cut to its
  first subjects): rank-1 decisions, EER and VR at FAR 0.001 from the exact and from the
  refined matrix, and the number of probes whose rank-1 decision differs.

Usage::

    python bench/scale_refine.py                           # 500 1000 2000 4000
    python bench/scale_refine.py --sizes 200 400 --exact 100   # a quicker check
    python bench/scale_refine.py --markdown                # the tables of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

from _markdown import provenance, table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EXPRESSIONS = ["neutral", "e1", "e2", "e3", "e4"]


def base_faces(count: int, seed: int, n_vertices: int):
    """`count` synthetic neutral scans through the pipeline (the default config's curves)."""
    from facegeo.curves.pipeline import CurveOptions, default_min_levels, scan_to_face
    from facegeo.data.synthetic import synth_scan

    options = CurveOptions(n_levels=20, n_samples=100, max_level=80.0,
                           min_levels=default_min_levels(20))
    out = []
    for k in range(1, count + 1):
        scan, _ = synth_scan(seed, k, "neutral", n_vertices=n_vertices)
        out.append(scan_to_face(scan.mesh, curve_options=options).face)
    return out


def perturb(vel, start, length, rng, amp_v, amp_p, amp_l):
    """Smooth perturbations of F faces' curves, kept on C: vel (F, K, N, 3), start (F, K, 3),
    length (F, K) -> the perturbed arrays."""
    from facegeo.geometry import curve_space as cs

    f, k, n = vel.shape[:3]
    s = 2 * np.pi * np.arange(n) / n
    lam = np.linspace(0.0, 1.0, k)
    modes = 3
    basis_s = np.concatenate([np.cos(np.outer(np.arange(1, modes + 1), s)),
                              np.sin(np.outer(np.arange(1, modes + 1), s))])       # (2m, N)
    basis_l = np.stack([np.ones(k), lam, lam ** 2])                                 # (3, K)
    coef = rng.normal(size=(f, 3, 2 * modes, 3)) / math.sqrt(6 * modes)
    field = np.einsum("aljc,lk,jn->aknc", coef, basis_l, basis_s)                 # (F, K, N, 3)
    field = cs.project_pointwise(vel, field)
    moved = cs.project_to_curves(cs.sphere_exp(vel, amp_v * field))
    dp = np.einsum("alc,lk->akc", rng.normal(size=(f, 3, 3)), basis_l) * amp_p
    dl = 1.0 + amp_l * np.einsum("al,lk->ak", rng.normal(size=(f, 3)), basis_l) / 3
    return moved, start + dp, length * dl


def make_faces(n_faces: int, bases, seed: int):
    """`n_faces` faces (a multiple of 5: subjects x EXPRESSIONS) and their scan table."""
    from facegeo.geometry.face import Face

    rng = np.random.default_rng(seed)
    n_sub = n_faces // len(EXPRESSIONS)
    b = [bases[i % len(bases)] for i in range(n_sub)]
    vel = np.stack([f.velocity for f in b])
    start = np.stack([f.start for f in b])
    length = np.stack([f.length for f in b])
    vel, start, length = perturb(vel, start, length, rng, 0.10, 1.8, 0.025)      # subjects
    rep = np.repeat(np.arange(n_sub), len(EXPRESSIONS))
    vel, start, length = perturb(vel[rep], start[rep], length[rep], rng, 0.065, 1.2, 0.016)
    levels = bases[0].levels
    faces = [Face(levels=levels, start=start[i], velocity=vel[i], length=length[i])
             for i in range(len(rep))]
    scans = pd.DataFrame({"scan_id": [f"s{r:04d}_{e}" for r in range(n_sub)
                                      for e in EXPRESSIONS],
                          "subject": [f"s{r:04d}" for r in rep],
                          "expression": EXPRESSIONS * n_sub})
    return faces, scans


def timed(fn):
    """fn() with its CPU and wall seconds and the peak traced allocation (MB)."""
    tracemalloc.start()
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return out, cpu, wall, peak


def fit_exponent(sizes, values) -> float:
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(values, float))
    return float(np.polyfit(x, y, 1)[0]) if len(sizes) > 1 else float("nan")


def bench_metric(faces, kind: str, seed: int):
    """The paper's metric, or ``scaled``: each part divided by its root mean square over 200
    random pairs, so that the three parts weigh alike (as a fitted metric's scales make
    them; under the paper's weights the start points and lengths, in mm, dominate)."""
    from facegeo.geometry import bounds as bd
    from facegeo.geometry import face_space as fs

    k = faces[0].n_levels
    paper = fs.FaceMetric.paper(k)
    if kind == "paper":
        return paper
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(faces), size=min(len(faces), 21), replace=False)
    parts = bd.angle_bound_parts(bd._faces_inputs([faces[i] for i in idx], paper, None))
    off = ~np.eye(len(idx), dtype=bool)
    scale = [float(np.sqrt(np.mean(parts[p][off] ** 2))) for p in ("start", "velocity",
                                                                  "length")]
    return fs.FaceMetric(weights=(1.0, 1.0, 1.0), level=np.ones((3, k)), scale=scale,
                         name="scaled")


def run_size(n: int, bases, args) -> dict:
    from facegeo.eval.refine import refine_distances
    from facegeo.geometry import bounds as bd
    from facegeo.geometry import face_space as fs
    from facegeo.geometry.curve_space import GeodesicParams
    from facegeo.workflow.refinement import plan_pairs, verification_totals

    faces, scans = make_faces(n, bases, args.seed)
    params = GeodesicParams()
    metric = bench_metric(faces, args.metric, args.seed)
    inp = bd._faces_inputs(faces, metric, params)
    bd.angle_bounds(inp, [0, 1], [0, 1])                       # compile outside the timing
    chord, c_cpu, c_wall, c_mem = timed(lambda: bd.chord_bounds(inp))
    angle, a_cpu, a_wall, a_mem = timed(lambda: bd.angle_bounds(inp, workers=args.workers))
    off = ~np.eye(n, dtype=bool)
    row = {"n": n, "pairs": n * (n - 1) // 2,
           "chord_cpu_s": c_cpu, "chord_wall_s": c_wall, "chord_peak_mb": c_mem,
           "angle_cpu_s": a_cpu, "angle_wall_s": a_wall, "angle_peak_mb": a_mem,
           "chord_gap_median_pct": float(100 * np.median(1 - chord[off] / angle[off])),
           "angle_chord_max_rel": float(np.max(chord[off] / angle[off]))}
    if n <= args.refine_up_to:
        cpu_exact = [0.0]

        def exact(pairs):
            t = time.process_time()
            out = fs.pair_distances(faces, pairs, weights=metric, params=params,
                                    workers=args.workers, show_progress=False).total
            cpu_exact[0] += time.process_time() - t
            return out

        res, r_cpu, r_wall, _ = timed(lambda: refine_distances(
            angle, exact, scans, far_target=0.001, totals=verification_totals(scans)))
        counts = res.counts()
        planned = plan_pairs(angle, scans, scans, gallery_expression="neutral",
                             far_target=0.001)
        row.update({"refined": counts["refined"], "identification": counts["identification"],
                    "verification": counts["verification"], "planned": int(len(planned)),
                    "refine_cpu_s": r_cpu, "refine_wall_s": r_wall,
                    "exact_cpu_s": cpu_exact[0], "ratio": res.ratio, "rounds": res.rounds,
                    "extrapolated": False,
                    "exact_cpu_per_pair_ms": 1e3 * cpu_exact[0] / max(counts["refined"], 1)})
        row["_refined"] = res
    else:
        planned, p_cpu, _, _ = timed(lambda: plan_pairs(angle, scans, scans,
                                                         gallery_expression="neutral",
                                                         far_target=0.001))
        rng = np.random.default_rng(args.seed)
        sample = planned[rng.choice(len(planned), size=min(args.sample, len(planned)),
                                    replace=False)]
        t = time.process_time()
        fs.pair_distances(faces, sample, weights=metric, params=params, show_progress=False)
        per_pair = (time.process_time() - t) / len(sample)
        row.update({"refined": int(len(planned)), "planned": int(len(planned)),
                    "identification": None, "verification": None,
                    "refine_cpu_s": per_pair * len(planned) + p_cpu, "refine_wall_s": None,
                    "exact_cpu_s": per_pair * len(planned), "ratio": None, "rounds": None,
                    "extrapolated": True, "exact_cpu_per_pair_ms": 1e3 * per_pair})
    row["exact_all_pairs_cpu_s"] = row["exact_cpu_per_pair_ms"] * 1e-3 * row["pairs"]
    row["_faces"], row["_scans"], row["_metric"] = faces, scans, metric
    return row


def agreement(faces, scans, metric, n_exact: int, args) -> dict:
    """Exact against refined on the first `n_exact` faces."""
    from facegeo.eval import recognition as rec
    from facegeo.eval.refine import refine_distances
    from facegeo.geometry import bounds as bd
    from facegeo.geometry import face_space as fs
    from facegeo.geometry.curve_space import GeodesicParams
    from facegeo.workflow.refinement import verification_totals

    faces, scans = faces[:n_exact], scans.iloc[:n_exact].reset_index(drop=True)
    params = GeodesicParams()
    ex, e_cpu, _, _ = timed(lambda: fs.pairwise_distances(faces, weights=metric,
                                                           params=params,
                                                           workers=args.workers,
                                                           show_progress=False).total)
    bound = bd.lower_bounds(faces, weights=metric, params=params, workers=args.workers)

    def exact(pairs):
        return ex[pairs[:, 0], pairs[:, 1]]

    res = refine_distances(bound, exact, scans, far_target=0.001,
                           totals=verification_totals(scans))
    out = {"n": n_exact, "pairs": n_exact * (n_exact - 1) // 2, "exact_cpu_s": e_cpu,
           "n_refined": res.counts()["refined"], "ratio_max_all_pairs":
           float((ex[~np.eye(n_exact, dtype=bool)] / bound[~np.eye(n_exact, dtype=bool)]).max())}
    for name, d in (("exact", ex), ("refined", res.distances), ("bound", bound)):
        s, _, _, ranks = rec.evaluate(d, scans, "neutral", 0.001)
        out[name] = {"rank1": s["rank1"], "eer": s["eer"], "vr": s["vr_at_far_0.001"],
                     "hits": (ranks["rank"].to_numpy() == 1)}
    out["rank1_decisions_differ"] = int((out["exact"]["hits"] != out["refined"]["hits"]).sum())
    out["rank1_decisions_differ_bound"] = int((out["exact"]["hits"]
                                               != out["bound"]["hits"]).sum())
    for name in ("exact", "refined", "bound"):
        out[name].pop("hits")
    return out


def fmt(x, digits=1):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:,.{digits}f}"
    return f"{x:,}"


def print_tables(rows, agree, markdown: bool) -> None:
    sizes = [r["n"] for r in rows]
    header = ["quantity", *[f"n = {n}" for n in sizes], "exponent"]

    def line(name, key, digits=1):
        vals = [r[key] for r in rows]
        exp = (fit_exponent(sizes, vals) if all(isinstance(v, (int, float)) and v for v in vals)
               else float("nan"))
        return [name, *[fmt(v, digits) for v in vals],
                "-" if math.isnan(exp) else f"{exp:.2f}"]

    body = [line("pairs", "pairs"),
            line("chord bound: CPU s", "chord_cpu_s", 2),
            line("chord bound: wall s", "chord_wall_s", 2),
            line("chord bound: peak MB", "chord_peak_mb", 0),
            line("angle bound: CPU s", "angle_cpu_s", 2),
            line("angle bound: wall s", "angle_wall_s", 2),
            line("angle bound: peak MB", "angle_peak_mb", 0),
            line("chord bound below angle bound, median %", "chord_gap_median_pct", 4),
            line("pairs refined (planned where extrapolated)", "refined"),
            line("pairs planned", "planned"),
            line("exact CPU ms per pair", "exact_cpu_per_pair_ms", 1),
            line("refinement CPU s", "refine_cpu_s", 0),
            line("all pairs exact, CPU s (per-pair cost x pairs)", "exact_all_pairs_cpu_s", 0)]
    body.append(["refinement time", *["extrapolated" if r["extrapolated"] else "measured"
                                      for r in rows], "-"])
    body.append(["fraction of pairs refined",
                 *[f"{r['refined'] / r['pairs']:.4%}" for r in rows], "-"])
    if markdown:
        print(provenance())
        print()
        print(table(header, body))
    else:
        for b in [header, *body]:
            print("  ".join(f"{c:>14}" for c in b))
    if agree:
        print()
        head = ["matrix", "rank-1", "EER", "VR at FAR 0.001", "rank-1 decisions differing"]
        rows2 = [[name, f"{agree[name]['rank1']:.6f}", f"{agree[name]['eer']:.6f}",
                  f"{agree[name]['vr']:.6f}",
                  "-" if name == "exact" else str(agree["rank1_decisions_differ"
                                                       + ("" if name == "refined" else
                                                          "_bound")])]
                 for name in ("exact", "refined", "bound")]
        caption = (f"Exact against refined on n = {agree['n']} faces ({agree['pairs']:,} pairs, "
                   f"exact matrix {agree['exact_cpu_s']:.0f} CPU s; {agree['n_refined']:,} pairs "
                   f"refined; largest exact / angle bound over all pairs "
                   f"{agree['ratio_max_all_pairs']:.6f}).")
        print(caption)
        print()
        print(table(head, rows2) if markdown else "\n".join("  ".join(map(str, r))
                                                           for r in [head, *rows2]))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 4000])
    parser.add_argument("--exact", type=int, default=200,
                        help="faces of the exact-against-refined check (0: none)")
    parser.add_argument("--refine-up-to", type=int, default=1000,
                        help="run the refinement with exact distances up to this size")
    parser.add_argument("--sample", type=int, default=300,
                        help="planned pairs timed exactly where the refinement is extrapolated")
    parser.add_argument("--bases", type=int, default=4, help="scans through the pipeline")
    parser.add_argument("--vertices", type=int, default=8000, help="of those scans")
    parser.add_argument("--metric", choices=["scaled", "paper"], default="scaled")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--markdown", action="store_true",
                        help="print the tables as markdown, after the command, the commit and "
                             "the core count")
    args = parser.parse_args(argv)
    if any(n % len(EXPRESSIONS) for n in [*args.sizes, args.exact]):
        parser.error(f"sizes and --exact must be multiples of {len(EXPRESSIONS)}")
    bases = base_faces(args.bases, args.seed, args.vertices)
    rows = []
    for n in args.sizes:
        rows.append(run_size(n, bases, args))
        print(f"n = {n}: done", file=sys.stderr, flush=True)
    agree = None
    if args.exact:
        src = max(rows, key=lambda r: r["n"]) if max(args.sizes) >= args.exact else None
        faces, scans = ((src["_faces"], src["_scans"]) if src is not None
                        else make_faces(args.exact, bases, args.seed))
        metric = (src["_metric"] if src is not None
                  else bench_metric(faces, args.metric, args.seed))
        agree = agreement(faces, scans, metric, args.exact, args)
    print_tables(rows, agree, args.markdown)
    print(f"\npeak RSS {__import__('resource').getrusage(0).ru_maxrss / 1024:.0f} MB",
          file=sys.stderr)
    if args.json:
        clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
        args.json.write_text(json.dumps({"sizes": clean, "agreement": agree}, indent=2))


if __name__ == "__main__":
    os.environ.setdefault("TQDM_DISABLE", "1")
    main()
