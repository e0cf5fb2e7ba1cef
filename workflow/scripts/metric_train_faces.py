"""metric_train_faces: the training scans' curves at the evaluated set's K, N and L (its
max_level), from the frames of metric_train_frames (facegeo.workflow.jobs.curves_batch) ->
one stacked faces store and a summary (the scans processed, and why the others were left
out)."""

import json
from pathlib import Path

from _helpers import log_to, read_table, write_faces, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_face  # noqa: E402
from facegeo.workflow.jobs import curve_path, curves_batch, train_root, train_statuses  # noqa: E402

root = train_root(smk.wildcards.rr)
table = read_table(smk.input.scans, all_text=True)
level = float(json.loads(Path(smk.input.max_level).read_text())["max_level"])
cfg = dict(smk.params.curves)
framed, skipped = train_statuses(smk.input.batches)
rows = [row for row in table.to_dict("records") if str(row["scan_id"]) in framed]
statuses = curves_batch(rows, root, root, max_level=level, curves=cfg, on_scan_error="reject")
skipped.update({s["scan_id"]: f"{s['step']}: {s['reason']}" for s in statuses
                if s["status"] != "ok"})
faces = [read_face(curve_path(root, s["scan_id"])) for s in statuses if s["status"] == "ok"]
if len({f.attrs["subject"] for f in faces}) < 2:
    raise SystemExit(f"metric.train: fewer than 2 training subjects could be processed "
                     f"({len(faces)} of {len(table)} scans; failures: {skipped})")
write_faces(smk.output.store, faces)
write_json(smk.output.summary, {
    "n_scans": len(table), "processed": [f.attrs["scan_id"] for f in faces],
    "skipped": skipped, "max_level": level, "levels": int(cfg["levels"]),
    "points": int(cfg["points"])})
print(f"{len(faces)} of {len(table)} training scans processed at L = {level:.2f} mm; "
      f"skipped: {sorted(skipped) or 'none'}")
