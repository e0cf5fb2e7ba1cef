"""radial_train_faces: the training scans' radial faces, from the frames of
metric_train_frames (unrestored under radial.restore pca: the model is fitted on them) ->
results/metric/train/radial_faces.zarr."""

import json
from pathlib import Path

from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import write_radial_faces  # noqa: E402
from facegeo.workflow.jobs import frame_paths, train_root, train_statuses  # noqa: E402
from facegeo.workflow.radial import radial_faces_of, radial_options  # noqa: E402

root = train_root(smk.wildcards.rr)
table = read_table(smk.input.scans, all_text=True)
level = float(json.loads(Path(smk.input.max_level).read_text())["max_level"])
options = radial_options(dict(smk.params.radial), level)
framed, _ = train_statuses(smk.input.batches)
rows = {str(r["scan_id"]): r for r in table.to_dict("records") if str(r["scan_id"]) in framed}
attrs = {s: {"scan_id": s, "subject": str(r["subject"]), "expression": str(r["expression"])}
         for s, r in rows.items()}
with step("radial curves", f"{len(rows)} training scans"):
    faces = radial_faces_of({s: frame_paths(root, s)["canonical_mesh"] for s in rows}, attrs,
                            options)
write_radial_faces(smk.output.store, faces)
print(f"{len(faces)} training faces; {sum(f.n_curves - f.n_valid for f in faces)} curves "
      f"missing in all")
