"""Nose tips of a whole generated data set against its true landmarks.

Reads a workflow run's `results/` (a `facegeo synth` or `facegeo morph` data set: its
`data/generated/truth.csv` holds each scan's true nose tip in scan coordinates), detects the
nose tip on every pre-processed scan (`results/preprocessed/<scan>.ply`; with `--raw`, on the
generated scans, pre-processed here with the default options, as for a training set whose
pre-processed meshes are not kept) and prints how many are within 5 mm of the truth, how
many are refused (ambiguous), the error quantiles, and the scans where the nose-bridge test
(`NOSE_BRIDGE_CHECK_RATIO`) ran.

    python bench/nose_tips.py results                               # the evaluated scans
    python bench/nose_tips.py results/metric/train --raw            # the training scans
    python bench/nose_tips.py results --markdown                    # the table of docs/benchmarks.md

About 0.2 s a scan (1 s with `--raw`); nothing is timed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from _markdown import provenance, table as md_table
from facegeo.core.errors import FacegeoError, LandmarkError
from facegeo.data.manifest import read_truth
from facegeo.io.meshes import read_mesh
from facegeo.mesh.landmarks import find_nose_tip
from facegeo.mesh.preprocess import PreprocessOptions, preprocess

WITHIN = 5.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="a run's results folder (or its metric/train)")
    ap.add_argument("--raw", action="store_true",
                    help="pre-process the generated scans here instead of reading preprocessed/")
    ap.add_argument("--csv", type=Path, help="write every scan's error here")
    ap.add_argument("--markdown", action="store_true",
                    help="print the tables as markdown, after the command, the commit and the "
                    "core count")
    args = ap.parse_args(argv)
    generated = args.results / ("generated" if args.raw else "data/generated")
    truth = read_truth(generated / "truth.csv")
    rows = []
    for scan_id in truth.index:
        try:
            if args.raw:
                mesh, _ = preprocess(read_mesh(generated / "scans" / f"{scan_id}.ply"),
                                     PreprocessOptions())
            else:
                mesh = read_mesh(args.results / "preprocessed" / f"{scan_id}.ply")
            tip = find_nose_tip(mesh, details=True)
        except LandmarkError as exc:
            rows.append({"scan_id": scan_id, "error_mm": np.nan, "note": str(exc)})
            continue
        except FacegeoError as exc:
            rows.append({"scan_id": scan_id, "error_mm": np.nan, "note": f"not read: {exc}"})
            continue
        err = float(np.linalg.norm(tip.point - truth.loc[scan_id].to_numpy(dtype=float)))
        note = ("" if tip.bridge_turning is None else
                "bridge test: straighter side turns {:.0f} / {:.0f} deg (nose / runner-up)"
                .format(*np.degrees(tip.bridge_turning)))
        rows.append({"scan_id": scan_id, "error_mm": err, "note": note})
    table = pd.DataFrame(rows)
    err = table["error_mm"]
    flagged = table[(table["note"] != "") | ~(err <= WITHIN)]
    if args.markdown:
        print(provenance() + "\n")
        bridge = int(table["note"].str.startswith("bridge test").sum())
        print(md_table(["scans", f"within {WITHIN:g} mm", "farther", "refused",
                        "error median / 95th pct / max (mm)", "bridge test ran"],
                       [[len(table), int((err <= WITHIN).sum()), int((err > WITHIN).sum()),
                         int(err.isna().sum()), f"{err.median():.2f} / {err.quantile(0.95):.2f}"
                         f" / {err.max():.2f}", bridge]], align="rrrrrr"))
        if len(flagged):
            print()
            print(md_table(["scan", "error (mm)", "note"],
                           [[r.scan_id, f"{r.error_mm:.2f}", r.note]
                            for r in flagged.itertuples()], align="lrl"))
    else:
        print(f"{len(table)} scans: {int((err <= WITHIN).sum())} within {WITHIN:g} mm of the "
              f"landmark, {int((err > WITHIN).sum())} farther, {int(err.isna().sum())} refused; "
              f"error median / 95th pct / max {err.median():.2f} / {err.quantile(0.95):.2f} / "
              f"{err.max():.2f} mm")
        if len(flagged):
            print(flagged.to_string(index=False))
    if args.csv:
        table.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
