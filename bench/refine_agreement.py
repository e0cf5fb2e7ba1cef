"""Exact against refined distances on a finished run's faces (``distance.mode: refine``).

A run in mode refine holds, for the paper's and the fitted metric, the lower bound of every
pair and exact geodesic distances only at the pairs its recognition decisions could turn on
(facegeo.eval.refine). This computes the exact matrix of every pair of the run's faces
(`facegeo.geometry.face_space.pair_distances`, the workflow's exact computation, under the
run's weights or metric file and geodesic parameters) and compares, per metric and for the
fusion of the fitted distance with the run's ICP matrix (the metric file's fusion rule):

- rank-1 and the probes whose rank-1 decision (first match right or wrong) differs;
- the CMC (largest difference over the ranks), EER and VR at the run's target FAR;
- the pairs refined, and at them the largest difference between the refined and the exact
  distance; at the others the largest excess of the bound over the exact distance (a lower
  bound never exceeds it).

RUN is the folder the run was made in (with ``results/``); ``--configfile`` takes the config
files of the run, as Snakemake did (the repository's ``config/config.yaml`` first).

    python bench/refine_agreement.py RUN --configfile config/morphable60.yaml refine.yaml \\
        [--workers 2] [--markdown]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from _markdown import provenance, table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from facegeo.eval.metric_learning import read_metric  # noqa: E402
from facegeo.eval.recognition import evaluate, fuse, fusion_rule  # noqa: E402
from facegeo.geometry.curve_space import GeodesicParams  # noqa: E402
from facegeo.geometry.face_space import pair_distances  # noqa: E402
from facegeo.io.store import open_matrix, read_faces  # noqa: E402
from facegeo.workflow import config as fc  # noqa: E402


def _config(files: list[str]) -> dict:
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text()) or {}
    for f in files:
        cfg = fc.merge(cfg, yaml.safe_load(Path(f).read_text()) or {})
    return fc.validate(cfg)


def _exact(faces, metric, params, workers: int) -> tuple[np.ndarray, float]:
    n = len(faces)
    i, j = np.triu_indices(n, k=1)
    t0 = time.perf_counter()
    total = pair_distances(faces, np.stack([i, j], axis=1), metric, params=params,
                           workers=workers, show_progress=False).total
    d = np.zeros((n, n))
    d[i, j] = total
    d[j, i] = total
    return d, time.perf_counter() - t0


def _rates(d, scans, gallery, far):
    s, cmc, _, ranks = evaluate(d, scans, gallery, far)
    return s, cmc["rate"].to_numpy(), ranks["rank"].to_numpy() == 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--configfile", nargs="*", default=[])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    res = args.run / "results"
    cfg = _config(args.configfile)
    far = float(cfg["recognition"]["far_target"])
    gallery = str(cfg["recognition"]["gallery_expression"])
    params = GeodesicParams.from_mapping({k: v for k, v in cfg["geodesic"].items()
                                          if v is not None})
    w = cfg["distance"]["weights"]
    metrics = {"paper": ("distances.zarr", (float(w["start"]), float(w["velocity"]),
                                            float(w["length"])))}
    fitted_file = res / "metric" / "fitted.json"
    if fitted_file.exists() and (res / "distances_fitted.zarr").exists():
        metrics["fitted"] = ("distances_fitted.zarr", read_metric(fitted_file)[0])
    rows, notes = [], []
    exact, refined = {}, {}
    scans = None
    for name, (store, metric) in metrics.items():
        lazy, mscans = open_matrix(res / store, "total")
        refined[name] = lazy[...]
        scans = mscans if scans is None else scans
        ids = mscans["scan_id"].astype(str).tolist()
        faces = read_faces(res / "faces.zarr", ids)
        exact[name], secs = _exact(faces, metric, params, args.workers)
        pairs = pd.read_csv(res / store.replace(".zarr", "") / "refine" / "refined.csv")
        notes.append(f"{name}: exact matrix of {len(ids)} faces ({len(ids) * (len(ids) - 1) // 2:,} "
                     f"pairs) in {secs:.0f} s wall with {args.workers} workers; "
                     f"{len(pairs):,} pairs refined in the run")
    icp = res / "baseline.zarr"
    if "fitted" in metrics and icp.exists():
        rule = fusion_rule(read_metric(fitted_file)[2])
        if rule is not None:
            b = open_matrix(icp, "total")[0][...]
            exact["fusion"] = fuse([exact["fitted"], b], rule["stats"], rule["weights"])
            refined["fusion"] = fuse([refined["fitted"], b], rule["stats"], rule["weights"])
    n = len(scans)
    iu = np.triu_indices(n, k=1)
    for name in exact:
        se, ce, he = _rates(exact[name], scans, gallery, far)
        sr, cr, hr = _rates(refined[name], scans, gallery, far)
        vr = f"vr_at_far_{far:g}"
        diff = refined[name][iu] - exact[name][iu]
        same = np.isclose(refined[name][iu], exact[name][iu], rtol=1e-9, atol=1e-9)
        rows.append([name, f"{se['rank1']:.6f}", f"{sr['rank1']:.6f}", str(int((he != hr).sum())),
                     f"{np.abs(ce - cr).max():.6f}", f"{se['eer']:.6f}", f"{sr['eer']:.6f}",
                     f"{se[vr]:.6f}", f"{sr[vr]:.6f}", f"{int(same.sum()):,}",
                     f"{max(0.0, float(diff.max())):.2e}"])
    if args.markdown:
        print(provenance(argv) + "\n")
    print(table(["matrix", "rank-1 exact", "rank-1 refined", "rank-1 decisions differing",
                 "CMC max diff", "EER exact", "EER refined", "VR exact", "VR refined",
                 "pairs equal to exact", "refined above exact (max)"], rows,
                align="lrrrrrrrrrr"))
    print()
    for line in notes:
        print(f"- {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
