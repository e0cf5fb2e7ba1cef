"""recognition: rank-1 / CMC and EER / ROC / VR at the target FAR, per distance.

Methods: every matrix store in the inputs (paper, fitted when there is a fitted metric, icp;
radial and radial_fitted with config radial.enabled), fusion (fitted + icp under the metric
file's fusion rule) when both are there, fusion_radial and fusion_all (with the fitted radial
weights: facegeo.eval.recognition.radial_fusions), and karcher
(identification against Karcher means, under the fitted metric when there is one); see
facegeo.eval.recognition.summarise. The radial methods also say what became of the curves
(missing by reason, restored, valid: facegeo.workflow.radial.curve_counts). Rates are over the accepted scans; failure to acquire and the
rates with rejected scans counted as misses follow. The matrices are read from their stores a
band of chunk rows at a time (fusion too): no matrix is held whole.
"""

import json
from pathlib import Path

from _helpers import log_to, read_table, step, write_csv, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.provenance import with_provenance  # noqa: E402
from facegeo.eval.recognition import radial_fusions, summarise  # noqa: E402
from facegeo.io.store import MATRIX_CHUNK, open_matrix, read_radial_faces  # noqa: E402
from facegeo.workflow.radial import curve_counts  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
all_scans = read_table(smk.input.all_scans, all_text=True)
matrices = {}
for key, path in smk.input.items():
    if key.startswith("matrix_"):
        # the total only (not the parts), opened: read a band of chunk rows at a time
        total, mscans = open_matrix(path, "total")
        matrices[key[len("matrix_"):]] = (total, mscans, str(path))
metric = str(smk.input.metric) if "metric" in smk.input.keys() else None
metric_doc = json.loads(Path(metric).read_text()) if metric else None
radial_doc = (json.loads(Path(smk.input.radial_metric).read_text())
              if "radial_metric" in smk.input.keys() else None)
karcher = (read_table(smk.input.karcher)
           if "karcher" in smk.input.keys() else None)
with step("recognition", f"methods {', '.join(matrices)}"):
    summary, cmc, roc, ranks = summarise(
        matrices, scans, all_scans, gallery_expression=smk.params.gallery_expression,
        far_target=float(smk.params.far_target),
        metric_doc=metric_doc, fusions=radial_fusions(metric_doc, radial_doc),
        metric_file=metric, karcher=karcher, karcher_source=str(smk.input.get("karcher")),
        rows_per_chunk=MATRIX_CHUNK)
if "radial_faces" in smk.input.keys():
    counts = curve_counts(read_radial_faces(smk.input.radial_faces))
    for method in ("radial", "radial_fitted"):
        if method in summary:
            summary[method]["curves"] = counts
    print(f"radial curves: {counts}")
if metric and "fusion" not in summary:
    print("fusion not reported: no icp matrix, or the metric file has no fusion rule "
          "(written by the workflow's fit)")
write_csv(smk.output.cmc, cmc)
write_csv(smk.output.roc, roc)
write_csv(smk.output.ranks, ranks)
write_json(smk.output.summary, with_provenance(summary, dict(smk.params.config), all_scans))
for method, s in summary.items():
    print(method, s)
