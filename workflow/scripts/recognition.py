"""recognition: rank-1 / CMC and EER / ROC / VR at the target FAR, per distance.

Methods: every matrix store in the inputs (paper, fitted when there is a fitted metric, icp),
fusion (fitted + icp, each z-normalised on training impostor pairs: the statistics recorded
in the metric file) when both are there, and karcher (identification against Karcher means,
under the fitted metric when there is one). Rates are over the accepted scans; failure to
acquire and the rates with rejected scans counted as misses follow (rates_with_rejections).
"""

import json
from pathlib import Path

import pandas as pd
from _helpers import log_to, step, write_csv, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.recognition import (evaluate, fuse, identification_against_means,  # noqa: E402
                                 rank1_by_expression, rates_with_rejections)
from facegeo.store import read_matrices  # noqa: E402

scans = pd.read_csv(smk.input.scans, dtype=str, keep_default_na=False)
all_scans = pd.read_csv(smk.input.all_scans, dtype=str, keep_default_na=False)
accepted_ids = scans["scan_id"].tolist()
gallery = smk.params.gallery_expression
far = float(smk.params.far_target)
summary, cmcs, rocs, ranks = {}, [], [], []
totals = {}


def add(method, matrix, mscans, extra=None):
    summary[method], cmc, roc, rank = evaluate(matrix, mscans, gallery, far)
    summary[method].update(extra or {})
    # rates above: over accepted scans; below: failure to acquire, rejected as misses
    summary[method].update(rates_with_rejections(summary[method], rank, all_scans,
                                                 accepted_ids, gallery, roc, far))
    cmcs.append(cmc.assign(method=method))
    rocs.append(roc.assign(method=method))
    ranks.append(rank.assign(method=method))


for key, path in smk.input.items():
    if not key.startswith("matrix_"):
        continue
    method = key[len("matrix_"):]
    with step("recognition", f"method {method}"):
        matrices, mscans, _ = read_matrices(path)
        if mscans["scan_id"].tolist() != scans["scan_id"].tolist():
            raise ValueError(f"{path}: scan order differs from {smk.input.scans}")
        totals[method] = matrices["total"]
        add(method, matrices["total"], mscans)
metric_doc = (json.loads(Path(smk.input.metric).read_text())
              if "metric" in smk.input.keys() else None)
if metric_doc is not None:
    summary["fitted"]["metric"] = {"file": str(smk.input.metric),
                                   "training": metric_doc.get("training"),
                                   "lambda": metric_doc.get("lambda")}
    fit_stats = metric_doc.get("impostor_stats")
    icp_stats = metric_doc.get("icp_impostor_stats")
    if fit_stats and icp_stats and "icp" in totals:
        with step("recognition", "method fusion"):
            fused = fuse([totals["fitted"], totals["icp"]],
                         [(fit_stats["mean"], fit_stats["std"]),
                          (icp_stats["mean"], icp_stats["std"])])
            add("fusion", fused, scans, {
                "protocol": "fitted + icp, each z-normalised by the mean and standard "
                            "deviation of its distances over training impostor pairs",
                "normalisation": {"fitted": {k: fit_stats[k] for k in ("mean", "std",
                                                                        "n_pairs")},
                                  "icp": {k: icp_stats[k] for k in ("mean", "std",
                                                                     "n_pairs")}}})
    else:
        print("fusion not reported: the metric file has no training impostor statistics "
              "for both scores (icp_impostor_stats is written by the workflow's fit)")
if "karcher" in smk.input.keys():
    with step("recognition", "method karcher"):
        table = pd.read_csv(smk.input.karcher, dtype={"scan_id": str, "subject": str})
        subjects = [c for c in table.columns if c not in ("scan_id", "subject")]
        out = identification_against_means(table[subjects].to_numpy(), table["subject"],
                                           subjects, probe_ids=table["scan_id"])
    summary["karcher"] = {
        "rank1": out["rank1"],
        "rank1_by_expression": rank1_by_expression(out["ranks"], scans),
        "n_gallery": out["n_gallery"], "n_probes": out["n_probes"],
        "metric": "fitted" if metric_doc is not None else "paper",
        "protocol": "every scan against every subject's Karcher mean; its own subject's mean "
                    "computed without it",
        **rates_with_rejections(out, out["ranks"], all_scans, accepted_ids, None)}
    cmcs.append(out["cmc"].assign(method="karcher"))
    ranks.append(out["ranks"].assign(method="karcher"))
write_csv(smk.output.cmc, pd.concat(cmcs)[["method", "rank", "rate"]])
write_csv(smk.output.roc, pd.concat(rocs)[["method", "threshold", "far", "vr"]])
write_csv(smk.output.ranks, pd.concat(ranks)[["method", "scan_id", "subject", "rank"]])
from facegeo.provenance import with_provenance  # noqa: E402

write_json(smk.output.summary, with_provenance(summary, dict(smk.params.config), all_scans))
for method, s in summary.items():
    print(method, s)
