"""The ICP baseline's crop radius and trim, chosen on a run's training identities.

Reads the canonical meshes of a run's training set (`RESULTS/metric/train/canonical/`, with
its `scans.csv`; or of the evaluated set with `--evaluated`: `RESULTS/canonical/` and
`RESULTS/data/scans.csv`), and for each setting of `--grid` (``crop:trim`` pairs, ``none`` for
no crop) computes the pairwise ICP distance (`facegeo.eval.icp.pair_distance`) of every
probe (a scan of an expression in `--probes`) to every subject's neutral scan, and prints
rank-1 and the CPU seconds. Choose on the training set; read the evaluated set only to
report.

    python bench/baseline_crop.py results --grid none:0,70:0.1,70:0.2,70:0.3 --markdown
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from _markdown import provenance, table as md_table


def _settings(text: str) -> list[tuple[float | None, float]]:
    out = []
    for item in text.split(","):
        crop, trim = item.split(":")
        out.append((None if crop == "none" else float(crop), float(trim)))
    return out


def main(argv=None) -> None:
    from facegeo.eval import icp
    from facegeo.io.meshes import read_mesh

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="a run's results folder")
    ap.add_argument("--evaluated", action="store_true",
                    help="the evaluated scans instead of the training set")
    ap.add_argument("--probes", default="open,shout,smile,surprise",
                    help="probe expressions, comma-separated (gallery: neutral)")
    ap.add_argument("--grid", default="none:0,90:0.1,70:0.1,60:0.1,70:0.2,60:0.2,70:0.3",
                    help="crop_radius:trim settings, comma-separated")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args(argv)
    root = args.results if args.evaluated else args.results / "metric" / "train"
    scans = pd.read_csv(root / ("data/scans.csv" if args.evaluated else "scans.csv"),
                        dtype=str)
    scans = scans[[(root / "canonical" / f"{s}.ply").is_file() for s in scans.scan_id]]
    gallery = scans[scans.expression == "neutral"]
    probes = scans[scans.expression.isin(args.probes.split(","))]
    meshes = {s: read_mesh(root / "canonical" / f"{s}.ply")
              for s in pd.concat([gallery, probes]).scan_id}
    rows = []
    for crop, trim in _settings(args.grid):
        params = icp.BaselineParams(crop_radius=crop, trim=trim)
        t0 = time.process_time()
        prepared = {s: icp.prepare(m, params) for s, m in meshes.items()}
        d = np.array([[icp.pair_distance(prepared[p], prepared[g], params)
                       for g in gallery.scan_id] for p in probes.scan_id])
        hit = gallery.subject.to_numpy()[d.argmin(axis=1)] == probes.subject.to_numpy()
        rows.append(["none" if crop is None else f"{crop:g}", f"{trim:g}",
                     f"{hit.mean():.3f}", f"{time.process_time() - t0:.0f}"])
    title = (f"{'evaluated' if args.evaluated else 'training'} scans of {root}: "
             f"{len(probes)} probes ({args.probes}) against {len(gallery)} neutral scans")
    header = ["crop_radius (mm)", "trim", "rank-1", "CPU (s)"]
    if args.markdown:
        print(provenance(argv))
        print()
        print(title + ".")
        print()
        print(md_table(header, rows, "rrrr"))
    else:
        print(title)
        for r in rows:
            print("  " + " | ".join(f"{h}: {v}" for h, v in zip(header, r)))


if __name__ == "__main__":
    main()
