"""radial_metric_fit: the training scans' radial faces (from the frames of
metric_train_frames) and the per-angle weights fitted on them, with the impostor statistics
of the equal-weight and fitted radial distances (facegeo.eval.radial_metric) ->
results/metric/radial_fitted.json and results/metric/train/radial_faces.zarr."""

import json
from pathlib import Path

from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.radial_metric import fit_radial_metric_file, write_radial_metric  # noqa: E402
from facegeo.io.store import write_radial_faces  # noqa: E402
from facegeo.workflow.jobs import frame_paths, train_root, train_statuses  # noqa: E402
from facegeo.workflow.radial import radial_faces_of, radial_options  # noqa: E402

root = train_root(smk.wildcards.rr)
table = read_table(smk.input.scans, all_text=True)
level = float(json.loads(Path(smk.input.max_level).read_text())["max_level"])
options = radial_options(dict(smk.params.radial), level)
framed, skipped = train_statuses(smk.input.batches)
rows = {str(r["scan_id"]): r for r in table.to_dict("records") if str(r["scan_id"]) in framed}
attrs = {s: {"scan_id": s, "subject": str(r["subject"]), "expression": str(r["expression"])}
         for s, r in rows.items()}
with step("radial curves", f"{len(rows)} training scans"):
    faces = radial_faces_of({s: frame_paths(root, s)["canonical_mesh"] for s in rows}, attrs,
                            options)
cfg = dict(smk.params.metric)
with step("radial fit", f"{len(faces)} training faces"):
    pairs = smk.params.radial["train_pairs"]
    doc = fit_radial_metric_file(faces, [f.attrs["subject"] for f in faces],
                                 n_folds=int(cfg["folds"]), seed=int(cfg["seed"]),
                                 max_pairs=None if pairs is None else int(pairs))
doc["training"].update(dataset=dict(smk.params.train), skipped=skipped,
                       store=str(smk.output.store), options=options)
write_radial_faces(smk.output.store, faces)
write_radial_metric(smk.output.metric, doc)
print(f"fitted on {len(faces)} training faces, lambda {doc['lambda']:g}; impostor stats "
      f"{doc['impostor_stats']}")
