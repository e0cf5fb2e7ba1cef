"""A folder of posed ICT-FaceKit scans with holes that may touch the rim, run to the curves.

The target: on posed, noisy ICT scans with 2 random holes each, some touching the outer rim
at one vertex (a pinched rim), the workflow rejects no scan, stops no run, reports every
scan's valid levels, and with ``max_level: 80`` no scan loses a level to a hole that could
be filled (the exit status is 0 only then). Steps, in a fresh folder::

    facegeo morph --model <ict> --out <dir>/data --subjects S --expressions <six> --seed 0 \\
        --holes 2 --rim-touching 0.5 --quiet
    python -m snakemake results/levels.csv results/rejected.csv \\
        results/canonical/max_level.json --directory <dir> --cores 2 \\
        --configfile <dir>/config.yaml          # dataset: folder; curves.max_level: 80

Reported: scans, rejected (by step), scans with a pinched rim (``pinched_vertices > 0`` in
the pre-processing summary) and holes filled, valid levels per scan (min / median / max),
raw scans whose rim loop has a hole merged into it (what a whole-loop fill leaves open),
scans with missing levels and why (the ``missing_reason`` of ``results/levels.csv``: a hole
means a level lost to an unfilled hole), and the wall time.

Usage::

    python bench/robustness.py --subjects 6             # 36 scans, about 15 min on 2 cores
    python bench/robustness.py --subjects 30            # 180 scans
    python bench/robustness.py --subjects 10 --markdown # the table of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _markdown import provenance, table

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT.parent / "shared" / "data" / "ict-facekit" / "ict_face_region.npz"
EXPRESSIONS = "neutral,smile,frown,angry,squint,scared"


def _holes_merged_into_the_rim(paths) -> int:
    """Raw scans (cleaned, main component) whose largest-perimeter boundary loop runs through
    a vertex twice: a hole touching the rim, which a fill that takes whole loops (before
    loops were cut into simple cycles) leaves open as part of the rim."""
    import numpy as np

    from facegeo.io.meshes import read_mesh
    from facegeo.mesh.preprocess import _clean, _main_component
    from facegeo.mesh.topology import boundary_loops, loop_length

    count = 0
    for path in paths:
        m = read_mesh(path)
        V, F, _ = _clean(m.vertices, m.triangles.astype(np.int64), str(path))
        V, F, _, _ = _main_component(V, F)
        loops = boundary_loops(F, len(V))
        if loops:
            rim = max(loops, key=lambda lp: loop_length(V, lp))
            count += int(len(np.unique(rim)) < len(rim))
    return count


def main(argv=None) -> int:
    import pandas as pd

    from facegeo.io.tables import read_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=6)
    ap.add_argument("--rim-touching", type=float, default=0.5)
    ap.add_argument("--holes", type=int, default=2)
    ap.add_argument("--model", default=os.environ.get("FACEGEO_ICT_MODEL", str(DEFAULT_MODEL)))
    ap.add_argument("--max-level", type=float, default=80.0)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--keep", help="run in this folder (kept) instead of a temporary one")
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument("--markdown", action="store_true",
                    help="print the tables as markdown, after the command, the commit and the "
                    "core count")
    args = ap.parse_args(argv)

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="facegeo-robust-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    subprocess.run([sys.executable, "-m", "facegeo", "morph", "--model", args.model,
                    "--out", str(work / "data"), "--subjects", str(args.subjects),
                    "--expressions", EXPRESSIONS, "--seed", "0", "--holes", str(args.holes),
                    "--rim-touching", str(args.rim_touching), "--quiet"], check=True)
    t_data = time.time() - t0
    (work / "config.yaml").write_text(
        f"dataset: {{kind: folder, manifest: {work / 'data' / 'manifest.csv'}}}\n"
        f"curves: {{max_level: {args.max_level}}}\n")
    t1 = time.time()
    r = subprocess.run([sys.executable, "-m", "snakemake", "results/levels.csv",
                        "results/rejected.csv", "results/canonical/max_level.json",
                        "--snakefile", str(ROOT / "Snakefile"), "--directory", str(work),
                        "--configfile", str(work / "config.yaml"), "--cores", str(args.cores),
                        "--quiet", "rules"], capture_output=True, text=True)
    t_run = time.time() - t1
    if r.returncode != 0:
        print(r.stdout[-3000:], r.stderr[-5000:])
        print(f"run STOPPED (exit {r.returncode}); folder {work}")
        return 1
    res = work / "results"
    rejected = read_table(res / "rejected.csv")
    levels = read_table(res / "levels.csv")
    pre = [json.loads(p.read_text()) for p in sorted((res / "preprocessed").glob("*.json"))]
    pre = [p for p in pre if "facegeo_rejected" not in p]
    pinched = sum(1 for p in pre if p.get("pinched_vertices", 0) > 0)
    missing = levels[levels["valid_levels"] < levels["n_levels"]]
    merged = _holes_merged_into_the_rim(sorted((work / "data" / "scans").glob("*.ply")))
    by_hole = missing[missing["missing_reason"].str.contains("hole")]
    out = {
        "scans": int(len(levels) + len(rejected)),
        "rejected": int(len(rejected)),
        "rejected_by_step": rejected["step"].value_counts().to_dict(),
        "stopped": 0,
        "scans_with_pinched_rim": pinched,
        "pinched_vertices_total": int(sum(p.get("pinched_vertices", 0) for p in pre)),
        "scans_with_a_hole_merged_into_the_rim_loop": merged,
        "holes_filled_median": float(pd.Series([p["holes_filled"] for p in pre]).median()),
        "valid_levels_min": int(levels["valid_levels"].min()),
        "valid_levels_median": float(levels["valid_levels"].median()),
        "valid_levels_max": int(levels["valid_levels"].max()),
        "n_levels": int(levels["n_levels"].max()),
        "scans_missing_levels": int(len(missing)),
        "scans_missing_levels_to_a_hole": int(len(by_hole)),
        "max_level_mm": json.loads((res / "canonical" / "max_level.json").read_text())[
            "max_level"],
        "data_s": round(t_data, 1), "workflow_s": round(t_run, 1), "folder": str(work),
    }
    if args.markdown:
        print(provenance() + "\n")
        print(table(["measure", "value"],
                    [[k.replace("_", " "), v] for k, v in out.items() if k != "folder"]))
    else:
        for key, value in out.items():
            print(f"{key:32s} {value}")
    if len(missing):
        print(missing.to_string(index=False))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    ok = out["rejected"] == 0 and out["scans_missing_levels_to_a_hole"] == 0
    print("target met" if ok else "target NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
