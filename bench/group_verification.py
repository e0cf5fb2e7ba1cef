"""Verification per probe group of a finished run: EER and VR over the pairs that involve a
scan of the group (for example an open mouth), for every method of its summary.

summary.json gives rank-1 per group (``by_mouth``, ``by_yaw``); this adds the verification
side from the run's matrix stores and metric files: each method's matrix (fusions rebuilt
as `facegeo.eval.recognition.summarise` builds them), restricted to the pairs with at least
one scan whose ``--column`` (default ``mouth``) is ``--value`` (default ``open``).

Usage::

    python bench/group_verification.py RUN/results --markdown
    python bench/group_verification.py RUN/results --column yaw_bin --value 20-30
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from _markdown import provenance, table as md_table

STORES = {"paper": "distances", "fitted": "distances_fitted", "icp": "baseline",
          "elastic": "distances_elastic", "radial": "distances_radial",
          "radial_fitted": "distances_radial_fitted"}


def matrices(results: Path) -> dict[str, np.ndarray]:
    """Every method's (n, n) matrix a run has, fusions included."""
    from facegeo.eval import recognition as rec
    from facegeo.io.store import read_matrices

    out = {m: read_matrices(results / f"{s}.zarr")[0]["total"] for m, s in STORES.items()
           if (results / f"{s}.zarr").exists()}
    metric = results / "metric" / "fitted.json"
    doc = json.loads(metric.read_text()) if metric.exists() else None
    radial = results / "metric" / "radial_fitted.json"
    rdoc = json.loads(radial.read_text()) if radial.exists() else None
    fusions = rec.radial_fusions(doc, rdoc)
    rule = rec.fusion_rule(doc)
    if rule is not None:
        fusions.insert(0, {"name": "fusion", "methods": ["fitted", "icp"],
                           "stats": rule["stats"], "weights": rule["weights"]})
    for f in fusions:
        if all(m in out for m in f["methods"]):
            out[f["name"]] = rec.fuse([out[m] for m in f["methods"]], f["stats"], f["weights"])
    return out


def group_rates(d: np.ndarray, subjects: np.ndarray, member: np.ndarray,
                far_target: float) -> dict[str, float]:
    """EER and VR at `far_target` over the pairs with at least one member of the group."""
    from facegeo.eval.recognition import _verification

    i, j = np.triu_indices(len(subjects), k=1)
    sel = member[i] | member[j]
    scores, genuine = d[i, j][sel], (subjects[i] == subjects[j])[sel]
    v = _verification(scores[genuine], [scores[~genuine]], far_target)
    return {"eer": v["eer"], "vr": v["vr_at_far"], "genuine": int(genuine.sum()),
            "impostor": int((~genuine).sum())}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="a finished run's results/ folder")
    ap.add_argument("--column", default="mouth", help="scan-table column of the group")
    ap.add_argument("--value", default="open", help="the group's value in that column")
    ap.add_argument("--far", type=float, default=0.001, help="FAR of the VR")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args(argv)
    from facegeo.io.tables import read_table

    scans = read_table(args.results / "data" / "accepted.csv", all_text=True)
    if args.column not in scans.columns:
        sys.exit(f"{args.results}: the scan table has no column {args.column!r}")
    member = (scans[args.column].astype(str) == args.value).to_numpy()
    subjects = scans["subject"].astype(str).to_numpy()
    rows = []
    for method, d in matrices(args.results).items():
        r = group_rates(np.asarray(d, dtype=np.float64), subjects, member, args.far)
        rows.append([method, f"{r['eer']:.3f}", f"{r['vr']:.3f}", r["genuine"], r["impostor"]])
    header = ["method", f"EER ({args.column} {args.value})", f"VR at FAR {args.far:g}",
              "genuine pairs", "impostor pairs"]
    if args.markdown:
        print(provenance(argv))
        print(md_table(header, rows))
    else:
        for row in [header] + rows:
            print("  ".join(str(c) for c in row))


if __name__ == "__main__":
    main()
