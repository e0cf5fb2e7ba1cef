"""recognition: rank-1 / CMC and EER / ROC / VR at the target FAR, per distance."""

import pandas as pd
from _helpers import log_to, step, write_csv, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.recognition import (evaluate, identification_against_means,  # noqa: E402
                                 rates_with_rejections)
from facegeo.store import read_matrices  # noqa: E402

scans = pd.read_csv(smk.input.scans, dtype=str, keep_default_na=False)
all_scans = pd.read_csv(smk.input.all_scans, dtype=str, keep_default_na=False)
accepted_ids = scans["scan_id"].tolist()
gallery = smk.params.gallery_expression
far = float(smk.params.far_target)
summary, cmcs, rocs, ranks = {}, [], [], []
for key, path in smk.input.items():
    if not key.startswith("matrix_"):
        continue
    method = key[len("matrix_"):]
    with step("recognition", f"method {method}"):
        matrices, mscans, _ = read_matrices(path)
        if mscans["scan_id"].tolist() != scans["scan_id"].tolist():
            raise ValueError(f"{path}: scan order differs from {smk.input.scans}")
        summary[method], cmc, roc, rank = evaluate(matrices["total"], mscans, gallery, far)
        # rates above: over accepted scans; below: failure to acquire, rejected as misses
        summary[method].update(rates_with_rejections(summary[method], rank, all_scans,
                                                     accepted_ids, gallery, roc, far))
    cmcs.append(cmc.assign(method=method))
    rocs.append(roc.assign(method=method))
    ranks.append(rank.assign(method=method))
if "karcher" in smk.input.keys():
    with step("recognition", "method karcher"):
        table = pd.read_csv(smk.input.karcher, dtype={"scan_id": str, "subject": str})
        subjects = [c for c in table.columns if c not in ("scan_id", "subject")]
        out = identification_against_means(table[subjects].to_numpy(), table["subject"],
                                           subjects, probe_ids=table["scan_id"])
    summary["karcher"] = {
        "rank1": out["rank1"], "n_gallery": out["n_gallery"], "n_probes": out["n_probes"],
        "protocol": "every scan against every subject's Karcher mean; its own subject's mean "
                    "computed without it",
        **rates_with_rejections(out, out["ranks"], all_scans, accepted_ids, None)}
    cmcs.append(out["cmc"].assign(method="karcher"))
    ranks.append(out["ranks"].assign(method="karcher"))
write_csv(smk.output.cmc, pd.concat(cmcs)[["method", "rank", "rate"]])
write_csv(smk.output.roc, pd.concat(rocs)[["method", "threshold", "far", "vr"]])
write_csv(smk.output.ranks, pd.concat(ranks)[["method", "scan_id", "subject", "rank"]])
from facegeo.provenance import with_provenance  # noqa: E402

write_json(smk.output.summary, with_provenance(summary, smk.config, all_scans))
for method, s in summary.items():
    print(method, s)
